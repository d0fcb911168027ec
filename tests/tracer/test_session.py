"""Render sessions: the scene stays on the GPU, updates send only what changed, and samples added pass
by pass give the one-shot render's image bit for bit."""

import copy

import numpy as np
import pytest

from tracer import RenderError, load_scene, with_settings

SMALL = dict(width=40, height=30, tile_size=16)


def load(scenes_dir, name, **overrides):
    scene, settings = load_scene(scenes_dir / f"{name}.json")
    return scene, with_settings(settings, **{**SMALL, **overrides})


@pytest.mark.parametrize("name, overrides", [("whitted", {}), ("area_light", {"shadow_samples": 2}),
                                             ("depth_of_field", {}), ("glass_tir", {"accel": "bvh"})])
def test_samples_added_pass_by_pass_equal_the_one_shot_render(renderer, scenes_dir, name, overrides):
    scene, settings = load(scenes_dir, name, spp=7, **overrides)
    one_shot = renderer.render(scene, settings)
    with renderer.session() as session:
        session.update(scene, settings)
        calls = []
        while not session.converged:   # no budget: one tile per call, one sample per pass
            calls.append(session.advance(0.0))
        tiles = len(range(0, settings.width, 16)) * len(range(0, settings.height, 16))
        assert len(calls) == 7 * tiles
        assert [c.stats["samples"] for c in calls[tiles - 1::tiles]] == list(range(1, 8))
        assert np.isnan(calls[0].image).any() and not np.isnan(calls[tiles - 1].image).any()
        np.testing.assert_array_equal(calls[-1].image, one_shot.image)
        assert calls[-1].stats["rays"] == one_shot.stats["rays"]
        session.update(scene, with_settings(settings, spp=7))  # the same inputs: the samples stay
        assert session.samples == 7
        assert session.advance(1e6).stats["samples"] == 7      # nothing left to add


def test_a_large_budget_adds_the_samples_in_growing_passes(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", spp=11)
    with compute_renderer.session() as session:
        session.update(scene, settings)
        batches = []
        frame = session._frame
        begin = frame.begin_pass
        frame.begin_pass = lambda first, samples, *rest, **kw: (batches.append(samples), begin(first, samples, *rest, **kw))
        result = session.advance(1e6)
    assert result.stats["samples"] == 11 and sum(batches) == 11
    assert batches[:3] == [1, 2, 4]   # cheap tiles: each pass doubles the batch
    np.testing.assert_array_equal(result.image, compute_renderer.render(scene, settings).image)


def test_a_pass_left_unfinished_resumes_after_another_session_used_the_program(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", spp=3)
    other_scene, other_settings = load(scenes_dir, "whitted", spp=5, width=24)
    with compute_renderer.session() as session, compute_renderer.session() as other:
        session.update(scene, settings)
        other.update(other_scene, other_settings)
        while not session.converged:
            session.advance(0.0)      # one tile, then the other session renders in between
            other.advance(0.0)
        image = session.advance(0.0).image
    np.testing.assert_array_equal(image, compute_renderer.render(scene, settings).image)


def test_updates_send_only_what_changed(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", spp=2)
    with compute_renderer.session() as session:
        first = session.update(scene, settings)
        assert {"program", "spheres", "sphere materials", "materials", "lights", "frame"} <= first
        session.advance(1e6)
        assert session.update(scene, settings) == set() and session.samples == 2

        moved_camera = copy.deepcopy(scene)
        moved_camera.camera.position = moved_camera.camera.position + [0.1, 0.0, 0.0]
        assert session.update(moved_camera, settings) == set()     # uniforms only ...
        assert session.samples == 0                                 # ... but the samples start over
        np.testing.assert_array_equal(session.advance(1e6).image,
                                      compute_renderer.render(moved_camera, settings).image)

        misty = copy.deepcopy(moved_camera)   # a uniform that once was set but not digested
        misty.world.mist_start += 1.0
        session.advance(1e6)
        assert session.update(misty, settings) == set() and session.samples == 0

        edited = copy.deepcopy(moved_camera)
        edited.materials[0].color = np.array([0.9, 0.1, 0.1])
        assert session.update(edited, settings) == {"materials"}

        moved_sphere = copy.deepcopy(edited)
        moved_sphere.spheres.centers[1] += [0.0, 0.0, 0.25]
        assert session.update(moved_sphere, settings) == {"spheres"}

        relit = copy.deepcopy(moved_sphere)
        relit.lights[0].strength *= 2.0
        assert session.update(relit, settings) == {"lights"}
        np.testing.assert_array_equal(session.advance(1e6).image, compute_renderer.render(relit, settings).image)
    assert session.uploads["materials"] == 2 and session.uploads["program"] == 1


def test_a_changed_specialisation_recompiles_and_rebuilds_the_frame(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", spp=1)
    with compute_renderer.session() as session:
        session.update(scene, settings)
        sent = session.update(scene, with_settings(settings, accel="bvh"))
        assert {"program", "frame", "BVH nodes"} <= sent
        back = session.update(scene, settings)
        assert "BVH nodes" not in session._textures and "program" in back
        np.testing.assert_array_equal(session.advance(1e6).image, compute_renderer.render(scene, settings).image)


@pytest.mark.parametrize("overrides", [{}, {"adaptive_spp": 5, "adaptive_threshold": 0.02}])
def test_one_shot_renders_in_calls_of_bounded_samples_and_cancels_between_them(compute_renderer, scenes_dir,
                                                                               monkeypatch, overrides):
    import tracer.session
    scene, settings = load(scenes_dir, "whitted", spp=6, **overrides)
    expected = compute_renderer.render(scene, settings)
    monkeypatch.setattr(tracer.session, "CALL_BUDGET_MS", 0.0)   # every call a single sample
    asked = []
    with compute_renderer.session() as session:
        session.update(scene, settings)
        result = session.render(should_cancel=lambda: asked.append(1) and False)
        tiles = len(session._frame.tiles)
        assert all(samples == 1 for _, samples, _ in session.calls)
        assert len(session.calls) >= tiles * settings.spp and len(asked) == len(session.calls)
        np.testing.assert_array_equal(result.image, expected.image)   # the same sums, in any split
        assert result.stats["rays"] == expected.stats["rays"]
        stop_after = tiles * settings.spp // 2 + 1                       # in the middle of a tile
        cancelled = session.render(should_cancel=lambda: len(session.calls) >= stop_after)
    assert cancelled.cancelled and len(session.calls) == stop_after


def test_a_frame_wider_than_a_texture_renders_in_tile_sized_targets(renderer, scenes_dir):
    """20,000 px is wider than GL_MAX_TEXTURE_SIZE (16,384 on llvmpipe): the one-shot render allocates
    per tile, and its right end equals a crop rendered in one texture bit for bit."""
    scene, settings = load(scenes_dir, "whitted", width=20000, height=6, tile_size=64, spp=2)
    wide = renderer.render(scene, settings)
    assert not np.isnan(wide.image).any() and wide.image[..., 3].min() == 1.0
    crop = renderer.render(scene, with_settings(settings, region=(19936, 0, 64, 6)))
    np.testing.assert_array_equal(crop.image, wide.image[:, 19936:])
    with renderer.session() as session:
        session.update(scene, settings)
        assert session._frame.per_tile
        with pytest.raises(RenderError, match="progressive refinement needs the 20000x6 region in one texture"):
            session.step(10.0)
        with pytest.raises(RenderError, match="adaptive samples need the 20000x6 region in one texture"):
            session.update(scene, with_settings(settings, adaptive_spp=2))
