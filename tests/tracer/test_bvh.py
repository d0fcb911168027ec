"""BVH: same nearest hits as brute force, shadow any-hit visibility, sound layout, sphereflake counts."""

import numpy as np
import pytest

from tracer import Material, PointLight, RenderSettings, Renderer, Scene, Spheres, World, Camera
from tracer.bvh import build_bvh
from tracer.sphereflake import sphereflake


def random_scene(seed: int, count: int) -> Scene:
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-4, 4, (count, 3)) * [1, 1, 0.5] + [0, 8, 0]
    radii = rng.uniform(0.05, 0.4, count) * rng.choice([0.1, 1.0, 2.0], count)
    materials = [Material(name="diffuse", color=np.array([0.8, 0.5, 0.3]), ks=0.3),
                 Material(name="mirror", kd=0.2, kr=0.8, fresnel="none"),
                 Material(name="glass", kd=0.0, ks=1.0, kr=1.0, kt=1.0, ior=1.5)]
    return Scene(Camera(position=np.zeros(3), forward=np.array([0.0, 1.0, 0.0]), fov_deg=70.0),
                 Spheres(centers, radii, rng.integers(0, 3, count)), materials,
                 [PointLight(position=np.array([3.0, 2.0, 6.0]), strength=60.0, radius=0.3)],
                 World(background=np.array([0.2, 0.3, 0.5]))).validate()


@pytest.mark.parametrize("seed, count, spp", [(1, 40, 2), (2, 300, 2), (3, 2000, 1), (3, 2000, 2)])
def test_bvh_image_equals_brute_force(seed, count, spp):
    scene = random_scene(seed, count)
    settings = RenderSettings(width=64, height=48, spp=spp, shadow_samples=2, max_depth=4)
    renderer = Renderer("compute")
    brute = renderer.render(scene, RenderSettings(**{**settings.__dict__, "accel": "none"}))
    bvh = renderer.render(scene, RenderSettings(**{**settings.__dict__, "accel": "bvh"}))
    assert bvh.stats["accel"] == "bvh" and brute.stats["accel"] == "none"
    np.testing.assert_array_equal(bvh.image, brute.image)
    assert bvh.stats["rays"] == brute.stats["rays"]


def test_shadow_any_hit_equals_nearest_hit_visibility():
    """Depth 1 with lights: each pixel's light is blocked (any-hit) exactly where brute force says."""
    scene = random_scene(4, 500)
    settings = RenderSettings(width=48, height=36, max_depth=1, shadow_samples=4)
    renderer = Renderer("fragment")
    lit = [renderer.render(scene, RenderSettings(**{**settings.__dict__, "accel": accel})).image
           for accel in ("none", "bvh")]
    np.testing.assert_array_equal(lit[0], lit[1])


def test_layout_covers_every_sphere_once_and_boxes_contain_them():
    rng = np.random.default_rng(5)
    centers = rng.normal(size=(5000, 3)) * 10.0 ** rng.uniform(-2, 2, (5000, 1))
    radii = 10.0 ** rng.uniform(-3, 0, 5000)
    bvh = build_bvh(centers, radii)
    lo, hi, count, link = bvh.lo, bvh.hi, bvh.count, bvh.link
    assert sorted(bvh.order) == list(range(5000))
    leaves = np.flatnonzero(count > 0)
    assert count[leaves].sum() == 5000
    for node in leaves:
        members = bvh.order[link[node]:link[node] + count[node]]
        assert np.all(lo[node] <= centers[members] - radii[members, None])
        assert np.all(hi[node] >= centers[members] + radii[members, None])
    interior = np.flatnonzero(count == 0)
    for child in (link[interior], link[interior] + 1):
        assert np.all(lo[child] >= lo[interior]) and np.all(hi[child] <= hi[interior])
    # The shader's records: both children of every interior node, leaves inlined.
    texels = bvh.texels().reshape(-1, 4, 4)
    assert len(texels) == len(interior)
    np.testing.assert_array_equal(texels[:, 0, :3], lo[link[interior]])
    np.testing.assert_array_equal(texels[:, 3, :3], hi[link[interior] + 1])


@pytest.mark.parametrize("level, count", [(0, 1), (1, 10), (2, 91), (4, 7381)])
def test_sphereflake_counts_and_touching_children(level, count):
    scene, settings = sphereflake(level)
    assert len(scene.spheres) == count
    assert scene.spheres.radii[0] == 0.5 and len(scene.lights) == 3
    if level >= 1:
        gaps = np.linalg.norm(scene.spheres.centers[1:10], axis=1) - (0.5 + 0.5 / 3)
        np.testing.assert_allclose(gaps, 0.0, atol=1e-12)
