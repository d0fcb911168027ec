"""Render sessions: the scene stays on the GPU, updates send only what changed, and samples added pass
by pass give the one-shot render's image bit for bit."""

import copy
from collections import Counter

import numpy as np
import pytest

from tracer import Change, RenderError, load_scene, program, with_settings
from tracer.bvh_build import build_bvh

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
        assert session.update(scene, settings, Change.NONE) == set()   # nothing changed: the samples stay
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


def test_a_budget_that_allows_joins_a_pass_s_tiles_into_fewer_calls(compute_renderer, scenes_dir):
    """After its first tile is measured, a pass renders the tiles that fit half the budget in one call:
    whole rows at once, then what is left of them; the image is the one-shot render's bit for bit."""
    scene, settings = load(scenes_dir, "whitted", spp=1, width=64, height=40, tile_size=8)
    with compute_renderer.session() as session:
        session.update(scene, settings)
        regions = []
        frame = session._frame
        render_tile = frame.render_tile
        frame.render_tile = lambda region: (regions.append(region), render_tile(region))[1]
        result = session.advance(1e6)
    assert regions[0] == (0, 0, 8, 8) and regions[1] == (8, 0, 56, 8) and regions[2] == (0, 8, 64, 32)
    assert len(regions) == 3 and result.stats["samples"] == 1
    one_shot = compute_renderer.render(scene, settings)
    np.testing.assert_array_equal(result.image, one_shot.image)
    assert result.stats["rays"] == one_shot.stats["rays"]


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


def changed_copy(scene, edit):
    edited = copy.deepcopy(scene)
    edit(edited)
    return edited


def move_camera(scene):
    scene.camera.position = scene.camera.position + [0.1, 0.0, 0.0]


def recolor(scene):
    scene.materials[0].color = np.array([0.9, 0.1, 0.1])


def move_sphere(scene):
    scene.spheres.centers[1] += [0.0, 0.0, 0.25]


def brighten(scene):
    scene.lights[0].strength *= 2.0


def add_mist(scene):
    scene.world.mist_start += 1.0


def light_by_world(scene):
    scene.world.light = np.array([0.2, 0.2, 0.3])


def make_emissive(scene):
    scene.materials[3].emission = np.array([2.0, 0.5, 0.5])


SPHERE_TABLE = {"spheres", "sphere materials"}


@pytest.mark.parametrize("accel", ["none", "bvh"])
@pytest.mark.parametrize("edit, changed, sent", [
    (move_camera, Change.CAMERA, set()),                     # uniforms only
    (add_mist, Change.WORLD, set()),
    (light_by_world, Change.WORLD, {"program", "frame"}),   # a new specialisation
    (recolor, Change.MATERIALS, {"materials"}),
    (make_emissive, Change.MATERIALS, {"materials", "program", "frame"}),   # a new specialisation
    (brighten, Change.LIGHTS, {"lights"}),
    (move_sphere, Change.TRANSFORMS, {"spheres"}),           # their materials too where a new BVH reorders them
    (move_sphere, Change.SPHERES, SPHERE_TABLE),
])
def test_an_update_sends_what_the_change_feeds_and_starts_the_samples_over(compute_renderer, scenes_dir, accel,
                                                                           edit, changed, sent):
    scene, settings = load(scenes_dir, "whitted", spp=2, accel=accel)
    bvh = {"BVH nodes"} if accel == "bvh" else set()
    edited = changed_copy(scene, edit)
    with compute_renderer.session() as session:
        assert session.update(scene, settings) == {"program", "materials", "lights", "frame"} | SPHERE_TABLE | bvh
        session.advance(1e6)
        before = session.uploads.copy()
        expected = sent | (bvh if "spheres" in sent else set())   # the BVH goes with the spheres
        if changed == Change.TRANSFORMS and texel_order(scene, settings) != texel_order(edited, settings):
            expected |= {"sphere materials"}
        assert session.update(edited, settings, changed) == expected
        assert session.uploads - before == Counter(expected)
        assert session.samples == 0 and not session.converged
        np.testing.assert_array_equal(session.advance(1e6).image, compute_renderer.render(edited, settings).image)


def texel_order(scene, settings) -> list[int]:
    """The scene sphere of each sphere-table texel: the table's, in its BVH's order when it has one."""
    split = program.split_spheres(scene)
    if program.specialise(scene, settings, "compute", split).accel != "bvh":
        return split.table.tolist()
    return split.table[build_bvh(scene.spheres.centers[split.table], scene.spheres.radii[split.table]).order].tolist()


def test_an_update_with_no_change_sends_nothing_and_keeps_the_samples(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", spp=2)
    with compute_renderer.session() as session:
        session.update(scene, settings)
        image = session.advance(1e6).image
        uploads = session.uploads.copy()
        # What it is handed is not looked at: the caller said nothing changed.
        assert session.update(changed_copy(scene, recolor), with_settings(settings, spp=9), Change.NONE) == set()
        assert session.samples == 2 and session.converged and session.uploads == uploads
        assert session.scene is scene and session.settings.spp == 2
        np.testing.assert_array_equal(session.advance(1e6).image, image)


def test_a_change_left_unreported_is_not_looked_for(compute_renderer, scenes_dir):
    """The session trusts the change it is told: materials edited behind a camera change stay as they were
    on the GPU (the camera's move shows), until a MATERIALS change sends them."""
    scene, settings = load(scenes_dir, "whitted", spp=1)
    moved = changed_copy(scene, move_camera)
    both = changed_copy(moved, recolor)
    with compute_renderer.session() as session:
        session.update(scene, settings)
        assert session.update(both, settings, Change.CAMERA) == set()
        np.testing.assert_array_equal(session.advance(1e6).image, compute_renderer.render(moved, settings).image)
        assert session.update(both, settings, Change.MATERIALS) == {"materials"}
        np.testing.assert_array_equal(session.advance(1e6).image, compute_renderer.render(both, settings).image)
    assert session.uploads["materials"] == 2 and session.uploads["program"] == 1


def test_a_large_sphere_is_sent_again_when_the_camera_moves(compute_renderer, scenes_dir):
    """A large sphere is framed at its point nearest the rest of the scene, the camera included."""
    scene, settings = load(scenes_dir, "ground_contact", spp=1)
    moved = changed_copy(scene, move_camera)
    with compute_renderer.session() as session:
        assert "large spheres" in session.update(scene, settings)
        assert session.update(moved, settings, Change.CAMERA) == {"large spheres"}
        np.testing.assert_array_equal(session.advance(1e6).image, compute_renderer.render(moved, settings).image)


def test_a_changed_specialisation_recompiles_and_rebuilds_the_frame(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", spp=1)
    with compute_renderer.session() as session:
        session.update(scene, settings)
        sent = session.update(scene, with_settings(settings, accel="bvh"), Change.SETTINGS)
        assert sent == {"program", "frame", "spheres", "sphere materials", "BVH nodes"}
        back = session.update(scene, settings, Change.SETTINGS)
        assert "BVH nodes" not in session._residency.held and "program" in back
        np.testing.assert_array_equal(session.advance(1e6).image, compute_renderer.render(scene, settings).image)


@pytest.mark.parametrize("overrides", [{}, {"adaptive_spp": 5, "adaptive_threshold": 0.02}])
def test_one_shot_renders_in_calls_of_bounded_samples_and_cancels_between_them(compute_renderer, scenes_dir,
                                                                               monkeypatch, overrides):
    import tracer.planner
    scene, settings = load(scenes_dir, "whitted", spp=6, **overrides)
    expected = compute_renderer.render(scene, settings)
    monkeypatch.setattr(tracer.planner, "CALL_BUDGET_MS", 0.0)   # every call a single sample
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


def test_render_passes_go_into_frames_of_their_own(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", spp=3)
    with_passes = with_settings(settings, passes=("normal", "albedo"))
    with compute_renderer.session() as session:
        session.update(scene, with_passes)
        frame = session._frame
        result = session.render()
        assert session._frame is frame and result.image is frame.image and set(result.passes) == {"normal", "albedo"}
        one_shot = result.image.copy()
        np.testing.assert_array_equal(one_shot, compute_renderer.render(scene, settings).image)
        assert session.samples == 0   # the image's frame goes on to progressive refinement, from the start
        while not session.converged:
            session.advance(1e6)
        np.testing.assert_array_equal(session.image, one_shot)
