"""The world's light (World.light): the GPU against the float64 reference, its exact unoccluded value, and a
program that only scenes lit by their world compile."""

import copy

import numpy as np
import pytest

from tracer import Camera, Material, RenderSettings, Renderer, Scene, SceneError, Spheres, World, load_scene, with_settings
from tracer.program import shader_source, specialise, split_spheres
from tracer.reference import render_reference
from tracer.scene_dicts import scene_from_dict, scene_to_dict

from .metrics import relative_error

SMALL = dict(width=64, height=48, spp=2, shadow_samples=3)


def world_lit(scene, light=(0.3, 0.25, 0.2)):
    lit = copy.deepcopy(scene)
    lit.world.light = np.array(light)
    return lit


@pytest.mark.parametrize("name,specular", [("whitted", "ggx"), ("whitted", "phong"), ("ground_contact", "ggx"),
                                           ("light_area_disk", "ggx"), ("metal", "ggx")])
def test_gpu_matches_float64_reference(renderer, scenes_dir, name, specular):
    scene, settings = load_scene(scenes_dir / f"{name}.json")
    scene, settings = world_lit(scene), with_settings(settings, specular=specular, **SMALL)
    gpu = renderer.render(scene, settings)
    reference = render_reference(scene, settings)
    error = relative_error(gpu.image, reference.image)
    assert np.median(error) <= 1e-4
    assert (error > 1e-3).mean() <= 0.01
    assert abs(gpu.stats["rays"] - reference.stats["rays"]) <= 1e-3 * reference.stats["rays"]
    unlit = renderer.render(load_scene(scenes_dir / f"{name}.json")[0], settings)
    assert gpu.image[..., :3].mean() > unlit.image[..., :3].mean() + 0.01   # it lights


def lone_sphere(kd=0.7, ks=0.0, shadow_casters=()):
    """A white-ish Lambertian sphere at the origin seen from -y, lit by its world only."""
    centers = [(0.0, 0.0, 0.0), *shadow_casters]
    return Scene(camera=Camera(position=np.array([0.0, -6.0, 0.0]), forward=np.array([0.0, 1.0, 0.0]), fov_deg=30),
                 spheres=Spheres(centers=np.array(centers), radii=np.array([1.0] * len(centers)),
                                 materials=np.zeros(len(centers), dtype=np.int64)),
                 materials=[Material(color=np.array([1.0, 0.8, 0.6]), kd=kd, ks=ks, kr=0.0, fresnel="none")],
                 world=World(light=np.array([0.4, 0.4, 0.4]))).validate()


def test_an_unoccluded_lambertian_sphere_gets_exactly_kd_c_l(compute_renderer):
    """Cosine-weighted samples of a uniform world: every unblocked sample is kd C L, so one sphere alone is
    uniform at kd C L whatever the sample count (the edge pixels mix it with the black background)."""
    settings = with_settings(RenderSettings(), width=32, height=32, spp=1, shadow_samples=2,
                             pixel_filter="box", filter_width=0.01, max_depth=1)
    image = compute_renderer.render(lone_sphere(), settings).image
    inside = image[..., 3] == 1.0
    assert inside.mean() > 0.3
    np.testing.assert_allclose(image[inside, :3], np.broadcast_to([0.28, 0.224, 0.168], (inside.sum(), 3)), rtol=1e-5)


def test_a_neighbour_occludes_the_world(compute_renderer):
    settings = with_settings(RenderSettings(), width=32, height=32, spp=4, shadow_samples=8, max_depth=1)
    alone = compute_renderer.render(lone_sphere(), settings).image
    beside = compute_renderer.render(lone_sphere(shadow_casters=[(2.1, -0.3, 0.0)]), settings).image
    assert beside[16, 23, 0] < 0.9 * alone[16, 23, 0]   # the side facing the neighbour


def test_only_a_world_that_lights_compiles_its_light(scenes_dir):
    scene, settings = load_scene(scenes_dir / "whitted.json")
    lit = world_lit(scene)
    specs = {light: specialise(s, settings, "compute", split_spheres(s)) for light, s in (("unlit", scene), ("lit", lit))}
    assert "#define HAS_WORLD_LIGHT 0" in shader_source(specs["unlit"])
    with Renderer("compute") as renderer, renderer.current():   # the compiler keeps only what is used
        assert "u_world_light" not in renderer.program_for(specs["unlit"])[0]
        assert "u_world_light" in renderer.program_for(specs["lit"])[0]
    # Scene files: the light written only where the world lights, read back by value.
    assert "light" not in scene_to_dict(scene)["world"]
    again, _ = scene_from_dict(scene_to_dict(lit))
    assert again.world == lit.world and again.world != scene.world


def test_a_negative_world_light_is_refused():
    with pytest.raises(SceneError, match="world.light: negative colour"):
        World(light=np.array([0.1, -0.1, 0.0])).validate()
