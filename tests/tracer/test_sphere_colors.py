"""Per-sphere base colours (Spheres.color): the GPU against the float64 reference, brute force and BVH,
the large spheres included; the scene file's field; the program without them is today's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tracer import Camera, Change, Material, PointLight, RenderSettings, Renderer, Scene, SceneError, Spheres, SunLight, \
    scene_from_dict, scene_to_dict, with_settings
from tracer.program import shader_source, specialise, split_spheres
from tracer.reference import render_reference

from .metrics import relative_error
from .test_fuzz import FUZZ_BOUND, random_scene


def colored(scene: Scene, seed: int) -> Scene:
    """``scene`` with a random base colour on every sphere."""
    colors = np.random.default_rng(seed).uniform(0.0, 1.0, size=(len(scene.spheres), 3))
    return replace(scene, spheres=replace(scene.spheres, color=colors)).validate()


def cloud(count: int, seed: int) -> tuple[Scene, RenderSettings]:
    """``count`` random spheres of two materials (one glossy, one a mirror) under a sun and a sized point
    light, on a ground sphere large enough to be kept out of the table."""
    rng = np.random.default_rng(seed)
    centers = np.concatenate([rng.uniform(-1.0, 1.0, size=(count, 3)), [[0.0, 0.0, -1e4 - 1.0]]])
    spheres = Spheres(centers, np.concatenate([rng.uniform(0.05, 0.2, count), [1e4]]),
                      rng.integers(0, 2, count + 1), color=rng.uniform(0.0, 1.0, size=(count + 1, 3)))
    materials = [Material("glossy", ks=0.5, roughness=0.4), Material("mirror", kd=0.5, ks=0.3, kr=0.4)]
    lights = [SunLight(np.array([0.3, 0.5, -1.0]), strength=3.0),
              PointLight(np.array([2.0, -3.0, 4.0]), strength=40.0, radius=0.3)]
    camera = Camera(np.array([0.5, -4.0, 1.5]), np.array([-0.1, 1.0, -0.35]))
    settings = RenderSettings(width=32, height=24, spp=2, max_depth=3, shadow_samples=2)
    return Scene(camera, spheres, materials, lights).validate(), settings


@pytest.mark.parametrize("accel", ["none", "bvh"])
def test_cloud_matches_the_reference(renderer, accel):
    scene, settings = cloud(40, seed=3)
    settings = with_settings(settings, accel=accel)
    assert split_spheres(scene).large.tolist() == [40]   # the ground's colour comes through the large path
    gpu = renderer.render(scene, settings)
    reference = render_reference(scene, settings)
    error = relative_error(gpu.image, reference.image)
    assert np.median(error) <= 1e-4
    assert (error > 1e-3).mean() <= 0.01
    plain = render_reference(replace(scene, spheres=replace(scene.spheres, color=None)).validate(), settings)
    assert (relative_error(plain.image, reference.image) > 0.05).mean() > 0.3   # the colours show


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("accel", ["none", "bvh"])
def test_random_scenes_match_the_reference(compute_renderer, seed, accel):
    scene, settings = random_scene(seed)
    scene, settings = colored(scene, seed), with_settings(settings, accel=accel)
    error = relative_error(compute_renderer.render(scene, settings).image, render_reference(scene, settings).image)
    assert np.median(error) <= FUZZ_BOUND["median"] and (error > 1e-2).mean() <= FUZZ_BOUND["over_1e-2"]


def test_albedo_pass_takes_the_sphere_colors(compute_renderer):
    scene, settings = cloud(12, seed=5)
    settings = with_settings(settings, passes=("albedo",))
    gpu, reference = compute_renderer.render(scene, settings), render_reference(scene, settings)
    assert (relative_error(gpu.passes["albedo"], reference.passes["albedo"]) > 1e-3).mean() <= 0.01


def test_material_colors_per_sphere_render_as_without(compute_renderer):
    """Each sphere's own colour equal to its material's: the image of the scene without them, bit for bit,
    from the program with them."""
    scene, settings = cloud(20, seed=7)
    without = replace(scene, spheres=replace(scene.spheres, color=None)).validate()
    same = replace(scene, spheres=replace(scene.spheres, color=np.array(
        [scene.materials[m].color for m in scene.spheres.materials]))).validate()
    for accel in ("none", "bvh"):
        s = with_settings(settings, accel=accel)
        np.testing.assert_array_equal(compute_renderer.render(same, s).image,
                                      compute_renderer.render(without, s).image)


def test_only_scenes_with_colors_compile_their_code():
    scene, settings = cloud(4, seed=1)
    spec = specialise(scene, settings, "compute", split_spheres(scene))
    without = replace(scene, spheres=replace(scene.spheres, color=None)).validate()
    plain = specialise(without, settings, "compute", split_spheres(without))
    assert spec.sphere_colors and not plain.sphere_colors and spec.key() != plain.key()
    assert "#define HAS_SPHERE_COLORS 1" in shader_source(spec)
    assert "#define HAS_SPHERE_COLORS 0" in shader_source(plain)
    with Renderer("compute") as renderer, renderer.current():   # the compiler keeps only what is used
        assert "u_sphere_colors" in renderer.program_for(spec)[0]
        assert "u_sphere_colors" not in renderer.program_for(plain)[0]


def test_a_color_edit_sends_only_the_sphere_attributes(compute_renderer):
    scene, settings = cloud(30, seed=2)
    settings = with_settings(settings, accel="bvh")
    recolored = replace(scene, spheres=replace(scene.spheres, color=scene.spheres.color[:, ::-1].copy()))
    with compute_renderer.session() as session:
        session.update(scene, settings)
        assert session.update(recolored.validate(), settings, Change.SPHERES) >= {"sphere colors"}
        session.step(1e9)
        np.testing.assert_array_equal(session.image, compute_renderer.render(recolored, settings).image)


def test_scene_files_carry_the_colors():
    scene, settings = cloud(5, seed=4)
    data = scene_to_dict(scene, settings)
    assert all(len(record["color"]) == 3 for record in data["spheres"])
    assert scene_from_dict(data)[0].spheres == scene.spheres
    del data["spheres"][1]["color"]   # a sphere without one takes its material's
    loaded = scene_from_dict(data)[0].spheres
    np.testing.assert_array_equal(loaded.color[1], scene.materials[scene.spheres.materials[1]].color)
    assert "color" not in scene_to_dict(replace(scene, spheres=replace(scene.spheres, color=None)))["spheres"][0]


@pytest.mark.parametrize("color, message", [
    (np.zeros((2, 3)), "6 spheres need 6 RGB colours"),
    (np.full((6, 3), -0.5), r"spheres\[0\].color: .* not a colour"),
    (np.full((6, 3), np.nan), r"spheres\[0\].color"),
    ([["red"] * 3] * 6, "colours must be numbers"),
])
def test_bad_colors_are_reported(color, message):
    scene, _ = cloud(5, seed=4)
    with pytest.raises(SceneError, match=message):
        replace(scene, spheres=replace(scene.spheres, color=color)).validate()
