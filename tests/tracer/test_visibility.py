"""Blender settings the tracer models beyond the report's model: per-sphere ray visibility, holdout,
lights that cast no shadow, and the camera's clipping. Each matches the float64 reference, changes
what it should and nothing else, and costs a scene that does not use it nothing."""

import copy
import json

import numpy as np
import pytest

from tracer import scene_from_dict, with_settings
from tracer.program import specialise, split_spheres
from tracer.reference import render_reference
from tracer.scene import scene_to_dict

from .metrics import relative_error

SMALL = dict(width=64, height=48, spp=2, shadow_samples=2)
MIRROR, GLASS, RED, BLUE = 1, 2, 3, 4   # sphere indices in tests/scenes/whitted.json


@pytest.fixture(scope="module")
def whitted(scenes_dir) -> dict:
    return json.loads((scenes_dir / "whitted.json").read_text())


def variant(data: dict, spheres: dict | None = None, lights: dict | None = None, camera: dict | None = None):
    """The scene `data` with some spheres', lights' and the camera's fields changed."""
    data = copy.deepcopy(data)
    for index, fields in (spheres or {}).items():
        data["spheres"][index].update(fields)
    for index, fields in (lights or {}).items():
        data["lights"][index].update(fields)
    data["camera"].update(camera or {})
    scene, settings = scene_from_dict(data)
    return scene, with_settings(settings, **SMALL)


def assert_matches_reference(renderer, scene, settings):
    gpu = renderer.render(scene, settings)
    reference = render_reference(scene, settings)
    error = relative_error(gpu.image, reference.image)
    assert np.median(error) <= 1e-4 and (error > 1e-3).mean() <= 0.01
    assert abs(gpu.stats["rays"] - reference.stats["rays"]) <= 1e-3 * reference.stats["rays"]
    return gpu, reference


VARIANTS = {
    "mirror hidden from the camera": {MIRROR: {"hidden_from": ["camera"]}},
    "glass hidden from reflections": {GLASS: {"hidden_from": ["reflection"]}},
    "red casts no shadow": {RED: {"hidden_from": ["shadow"]}},
    "blue hidden from transmission": {BLUE: {"hidden_from": ["transmission"]}},
    "ground hidden from everything": {0: {"hidden_from": ["camera", "shadow", "reflection", "transmission"]}},
    "mirror is a holdout": {MIRROR: {"holdout": True}},
}


@pytest.mark.parametrize("name", VARIANTS)
def test_ray_visibility_and_holdout_match_the_reference(renderer, whitted, name):
    scene, settings = variant(whitted, spheres=VARIANTS[name])
    spec = specialise(scene, settings, renderer.path, split_spheres(scene))
    assert spec.visibility == ("hidden_from" in next(iter(VARIANTS[name].values())))
    assert spec.holdout == ("holdout" in next(iter(VARIANTS[name].values())))
    assert_matches_reference(renderer, scene, settings)


def test_a_sphere_hidden_from_every_ray_is_as_if_removed(compute_renderer, whitted):
    everything = ["camera", "shadow", "reflection", "transmission"]
    hidden, settings = variant(whitted, spheres={RED: {"hidden_from": everything}})
    removed_data = copy.deepcopy(whitted)
    del removed_data["spheres"][RED]
    removed, _ = scene_from_dict(removed_data)
    np.testing.assert_allclose(compute_renderer.render(hidden, settings).image,
                               compute_renderer.render(removed, settings).image, rtol=0, atol=1e-6)


def test_each_kind_of_ray_passes_only_what_it_should(compute_renderer, whitted):
    """Hiding the mirror from the camera shows what is behind it, but the mirror still shadows the
    ground and shows in the glass; hiding it from shadow rays lights its shadow, and nothing else."""
    base, settings = variant(whitted)
    image = compute_renderer.render(base, settings).image
    hidden_from = {kind: compute_renderer.render(variant(whitted, spheres={MIRROR: {"hidden_from": [kind]}})[0],
                                                 settings).image
                   for kind in ("camera", "shadow", "reflection")}
    for kind, other in hidden_from.items():
        assert not np.array_equal(other, image), kind
    # Hidden from shadow rays only: nothing darker anywhere, and the shadowed ground brighter.
    assert (hidden_from["shadow"][..., :3] >= image[..., :3] - 1e-6).all()
    assert (hidden_from["shadow"][..., :3] > image[..., :3] + 1e-3).any()


def test_a_holdout_leaves_its_pixels_transparent_and_black(compute_renderer, whitted):
    base, settings = variant(whitted)
    holdout, _ = variant(whitted, spheres={MIRROR: {"holdout": True}})
    image = compute_renderer.render(base, settings).image
    cut = compute_renderer.render(holdout, settings).image
    hidden_camera, _ = variant(whitted, spheres={MIRROR: {"hidden_from": ["camera"]}})
    behind = compute_renderer.render(hidden_camera, settings).image
    # Where the camera sees the mirror: what is behind it differs, and the holdout is (0, 0, 0, 0).
    mirror_pixels = np.abs(behind - image).max(axis=2) > 1e-3
    assert mirror_pixels.sum() > 50
    fully = mirror_pixels & (cut[..., 3] == 0.0) & (image[..., 3] == 1.0)   # no sample sees the sky
    assert fully.sum() > 0.5 * mirror_pixels.sum()
    assert np.all(cut[fully] == 0.0)
    # Elsewhere the mirror still reflects, refracts and shadows: the other pixels are the base image's.
    elsewhere = np.abs(cut - image).max(axis=2) <= 1e-6
    assert (elsewhere | mirror_pixels).mean() > 0.98


def test_lights_that_cast_no_shadow_match_the_reference(renderer, whitted):
    scene, settings = variant(whitted, lights={0: {"cast_shadow": False}})
    assert specialise(scene, settings, renderer.path, split_spheres(scene)).shadowless_words == 1
    gpu, _ = assert_matches_reference(renderer, scene, settings)
    base, _ = variant(whitted)
    with_shadows = renderer.render(base, settings)
    assert gpu.stats["rays"] < with_shadows.stats["rays"]    # no shadow rays toward that light
    assert (gpu.image[..., :3] >= with_shadows.image[..., :3] - 1e-6).all()


@pytest.mark.parametrize("clip", [{"clip_start": 8.5}, {"clip_end": 9.0}, {"clip_start": 7.0, "clip_end": 12.0}])
def test_camera_clipping_matches_the_reference(renderer, whitted, clip):
    """The camera is 8 from the scene's centre: a near plane at 8.5 cuts into the spheres in front, a far
    plane at 9 cuts the ground behind them."""
    scene, settings = variant(whitted, camera=clip)
    assert specialise(scene, settings, renderer.path, split_spheres(scene)).clipping
    gpu, _ = assert_matches_reference(renderer, scene, settings)
    base, _ = variant(whitted)
    assert not np.array_equal(gpu.image, renderer.render(base, settings).image)


def test_a_scene_without_them_compiles_none_of_them(whitted):
    scene, settings = variant(whitted)
    spec = specialise(scene, settings, "compute", split_spheres(scene))
    assert (spec.visibility, spec.holdout, spec.clipping, spec.shadowless_words) == (False, False, False, 0)


def test_the_settings_survive_a_round_trip_through_json(whitted):
    scene, _ = variant(whitted, spheres={MIRROR: {"hidden_from": ["shadow", "camera"], "holdout": True}},
                       lights={1: {"cast_shadow": False}}, camera={"clip_start": 0.5, "clip_end": 40.0})
    again, _ = scene_from_dict(json.loads(json.dumps(scene_to_dict(scene))))
    assert again.spheres.visibility_bits().tolist() == scene.spheres.visibility_bits().tolist()
    assert again.spheres.holdouts().tolist() == [False, True, False, False, False, False]
    assert [light.cast_shadow for light in again.lights] == [True, False]
    assert (again.camera.clip_start, again.camera.clip_end) == (0.5, 40.0)
    assert "hidden_from" not in scene_to_dict(scene)["spheres"][0]


@pytest.mark.parametrize("fields, message", [
    ({"hidden_from": ["glossy"]}, r"spheres\[1\].hidden_from: expected a list of camera"),
    ({"hidden_from": "camera"}, r"spheres\[1\].hidden_from"),
    ({"holdout": 1}, r"spheres\[1\].holdout: expected true or false"),
])
def test_bad_values_name_the_sphere(whitted, fields, message):
    from tracer import SceneError
    with pytest.raises(SceneError, match=message):
        variant(whitted, spheres={MIRROR: fields})


@pytest.mark.parametrize("fields", [{"holdout": True}, {"hidden_from": ["shadow", "camera"]}])
def test_large_spheres_carry_the_flags_too(renderer, scenes_dir, fields):
    data = json.loads((scenes_dir / "ground_contact.json").read_text())
    scene, settings = variant(data, spheres={0: fields})
    assert split_spheres(scene).large.tolist() == [0]
    gpu, _ = assert_matches_reference(renderer, scene, settings)
    base, _ = variant(data)
    assert not np.array_equal(gpu.image, renderer.render(base, settings).image)


def test_a_negative_light_subtracts_its_light_as_the_reference_does(renderer, whitted):
    """Cycles takes negative strengths (a negative light darkens what it lights); so do the tracer and
    its reference."""
    scene, settings = variant(whitted, lights={1: {"strength": -20.0}})
    gpu, _ = assert_matches_reference(renderer, scene, settings)
    base, _ = variant(whitted)
    assert gpu.image[..., :3].mean() < renderer.render(base, settings).image[..., :3].mean()


# ---- render passes ----------------------------------------------------------------------------------------

ALL_PASSES = ["depth", "normal", "position", "mist", "albedo", "object_index", "material_index"]


@pytest.mark.parametrize("scene_name", ["whitted", "orthographic", "ground_contact"])
def test_render_passes_match_the_reference(renderer, scenes_dir, scene_name):
    """Each pass against the float64 reference, to float32's precision (lengths in units of the scene's
    size: a point on the Whitted scene's radius-1000 ground is known to ~1e-4); edge pixels, which mix
    spheres (and the 1e10 depth of the sky), may differ in a few."""
    data = json.loads((scenes_dir / f"{scene_name}.json").read_text())
    for i, material in enumerate(data["materials"]):
        material["pass_index"] = i + 1
    for i, sphere in enumerate(data["spheres"]):
        sphere["object_index"] = 10 * (i + 1)   # a large ground's too (ground_contact)
    scene, settings = variant(data)
    settings = with_settings(settings, passes=ALL_PASSES)
    gpu = renderer.render(scene, settings)
    reference = render_reference(scene, settings)
    assert list(gpu.passes) == ALL_PASSES
    for name in ALL_PASSES:
        assert gpu.passes[name].shape == reference.passes[name].shape == (48, 64, len(reference.passes[name][0, 0]))
        floor = 1.0 if name in ("position", "depth") else 1e-2   # lengths: relative to the scene's unit size
        error = np.abs(gpu.passes[name] - reference.passes[name]) / (np.abs(reference.passes[name]) + floor)
        assert (error.max(axis=2) > 1e-3).mean() <= 0.01, name
    assert len(np.unique(gpu.passes["material_index"])) >= 2   # two materials, or one and the sky (0)
    assert {10.0, 20.0} <= set(np.unique(gpu.passes["object_index"]))


def test_passes_change_nothing_in_the_image(compute_renderer, whitted):
    scene, settings = variant(whitted)
    image = compute_renderer.render(scene, settings)
    with_passes = compute_renderer.render(scene, with_settings(settings, passes=ALL_PASSES))
    assert np.array_equal(image.image, with_passes.image) and image.passes == {}
    assert image.stats["rays"] == with_passes.stats["rays"]   # the passes' rays are not the image's


def test_esc_during_the_passes_cancels_the_render(compute_renderer, whitted):
    scene, settings = variant(whitted)
    image_done = []
    result = compute_renderer.render(scene, with_settings(settings, passes=ALL_PASSES),
                                     progress=lambda done, total, tile, rgba: image_done.append(done == total),
                                     should_cancel=lambda: any(image_done))
    assert image_done[-1] and result.cancelled and result.passes == {}
