"""The GPU tracer against the float64 reference, and the properties its settings must have."""

import copy

import numpy as np
import pytest

from tracer import RenderError, load_scene, with_settings
from tracer.program import specialise, split_spheres
from tracer.reference import render_reference

from .metrics import relative_error

SMALL = dict(width=64, height=48, spp=2, shadow_samples=2)

# Metric: e = |gpu - ref| / (|ref| + 0.01) per pixel, worst channel (RGBA). float32 against float64
# agrees to ~1e-4 in the bulk; pixels on a discontinuity (silhouette, shadow edge) may flip. Bounds:
# median e <= 1e-4, and at most 1% of pixels with e > 1e-3. The grounds far larger than their scenes
# (radius 1000 or 10,000 under objects of size 1) are intersected in a local frame (shaders/surfaces.glsl):
# in the sphere table, float32 would know their points only to ~6e-8 of the radius.
SCENE_NAMES = ["whitted", "light_point", "light_point_soft", "light_spot", "light_sun", "light_area_rectangle",
               "light_area_disk", "metal", "glass_tir", "camera_inside_glass", "ground_contact", "area_light",
               "orthographic", "depth_of_field"]


def load(scenes_dir, name, **overrides):
    scene, settings = load_scene(scenes_dir / f"{name}.json")
    return scene, with_settings(settings, **overrides)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_gpu_matches_float64_reference(renderer, scenes_dir, name):
    scene, settings = load(scenes_dir, name, **SMALL)
    gpu = renderer.render(scene, settings)
    reference = render_reference(scene, settings)
    assert gpu.image.shape == (48, 64, 4) and gpu.image.dtype == np.float32
    assert np.all(np.isfinite(gpu.image))
    error = relative_error(gpu.image, reference.image)
    assert np.median(error) <= 1e-4
    assert (error > 1e-3).mean() <= 0.01
    # The same ray tree: ray counts agree but for the few rays whose decision flips at an edge.
    assert abs(gpu.stats["rays"] - reference.stats["rays"]) <= 1e-3 * reference.stats["rays"]


def test_compute_and_fragment_paths_agree_bit_for_bit(compute_renderer, fragment_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", **SMALL)
    compute = compute_renderer.render(scene, settings)
    fragment = fragment_renderer.render(scene, settings)
    np.testing.assert_array_equal(compute.image, fragment.image)
    assert compute.stats["rays"] == fragment.stats["rays"]


def test_repeated_renders_are_identical_whatever_the_tiling(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "area_light", **SMALL)
    first = compute_renderer.render(scene, settings).image
    again = compute_renderer.render(scene, settings).image
    retiled = compute_renderer.render(scene, with_settings(settings, tile_size=16)).image
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, retiled)


def without_bounces(scene):
    flat = copy.deepcopy(scene)
    for material in flat.materials:
        material.kr = material.kt = 0.0
    return flat


def test_depth_one_has_no_reflections_or_refractions(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", **SMALL)
    depth_one = compute_renderer.render(scene, with_settings(settings, max_depth=1))
    no_mirrors = compute_renderer.render(without_bounces(scene), settings)
    np.testing.assert_array_equal(depth_one.image, no_mirrors.image)
    deep = compute_renderer.render(scene, settings)
    assert not np.array_equal(deep.image, depth_one.image)  # the mirror and glass do show something
    camera_and_shadow_rays = depth_one.stats["rays"]
    assert deep.stats["rays"] > camera_and_shadow_rays


def test_depth_changes_the_image_as_the_reference_does(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "glass_tir", **SMALL)
    rays = []
    for depth in (1, 2, 3, 5, 8):
        depth_settings = with_settings(settings, max_depth=depth)
        gpu = compute_renderer.render(scene, depth_settings)
        reference = render_reference(scene, depth_settings)
        assert (relative_error(gpu.image, reference.image) > 1e-3).mean() <= 0.01
        rays.append(gpu.stats["rays"])
    assert rays == sorted(rays) and len(set(rays)) == len(rays)


def test_threshold_zero_is_the_exhaustive_tree(compute_renderer, scenes_dir):
    """With min contribution 0 every ray of non-zero weight up to the depth limit is traced: the same
    ray count and image as the reference's exhaustive tree; raising the threshold prunes rays and
    moves the image away from it, each pruned ray by less than its threshold."""
    scene, settings = load(scenes_dir, "glass_tir", **SMALL, max_depth=8)
    exhaustive = render_reference(scene, with_settings(settings, min_contribution=0.0))
    previous_rays, previous_error = None, -1.0
    for threshold in (0.0, 0.01, 0.05, 0.2):
        gpu = compute_renderer.render(scene, with_settings(settings, min_contribution=threshold))
        error = np.abs(gpu.image[..., :3] - exhaustive.image[..., :3]).mean()
        if threshold == 0.0:
            assert abs(gpu.stats["rays"] - exhaustive.stats["rays"]) <= 1e-3 * exhaustive.stats["rays"]
            assert (relative_error(gpu.image, exhaustive.image) > 1e-3).mean() <= 0.01
        else:
            assert gpu.stats["rays"] < previous_rays
            assert error >= previous_error
        previous_rays, previous_error = gpu.stats["rays"], error


def test_specular_models_differ_and_both_match_the_reference(compute_renderer, scenes_dir):
    images = {}
    for model in ("phong", "ggx"):
        scene, settings = load(scenes_dir, "whitted", **SMALL, specular=model)
        images[model] = compute_renderer.render(scene, settings).image
        reference = render_reference(scene, settings)
        assert (relative_error(images[model], reference.image) > 1e-3).mean() <= 0.01
    assert np.abs(images["phong"] - images["ggx"]).max() > 0.01


def test_alpha_is_coverage(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", **SMALL)
    image = compute_renderer.render(scene, settings).image
    assert image[0, :, 3].max() == 0.0     # top row: sky only
    assert image[-1, :, 3].min() == 1.0    # bottom row: ground only
    assert set(np.unique(image[..., 3])) <= {0.0, 0.5, 1.0}  # 2 samples per pixel
    np.testing.assert_allclose(image[0, :, :3], np.broadcast_to(scene.world.background, (64, 3)), rtol=1e-6)


def test_region_is_a_crop_of_the_full_frame(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", **SMALL)
    full = compute_renderer.render(scene, settings).image
    crop = compute_renderer.render(scene, with_settings(settings, region=(10, 5, 30, 20))).image
    np.testing.assert_array_equal(crop, full[5:25, 10:40])


def test_progress_and_cancel(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", width=64, height=48, tile_size=16)
    calls = []
    result = compute_renderer.render(scene, settings, progress=lambda *args: calls.append(args))
    assert [c[:2] for c in calls] == [(i, 12) for i in range(1, 13)]
    for _, _, (x, y, w, h), tile in calls:
        np.testing.assert_array_equal(tile, result.image[y:y + h, x:x + w])
    assert not result.cancelled

    asked = []
    cancelled = compute_renderer.render(scene, settings, should_cancel=lambda: asked.append(1) or len(asked) > 3)
    assert cancelled.cancelled and len(asked) == 4
    np.testing.assert_array_equal(cancelled.image[:16, :48], result.image[:16, :48])  # three tiles
    assert np.all(cancelled.image[:16, 48:] == 0.0) and np.all(cancelled.image[16:] == 0.0)


def test_next_frame_reuses_the_compiled_program(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "whitted", width=32, height=24, spp=1, max_depth=4)
    compute_renderer.render(scene, settings)
    moved = copy.deepcopy(scene)
    moved.spheres.centers[1] += [0.1, 0.0, 0.2]
    moved.lights[0].position[2] += 1.0
    second = compute_renderer.render(moved, settings)
    assert second.stats["compile_ms"] == 0.0


def test_specialisation_carries_only_what_the_scene_uses(scenes_dir):
    scene, settings = load(scenes_dir, "light_point")
    spec = specialise(scene, settings, "compute", split_spheres(scene))
    assert (spec.point, spec.spot, spec.sun, spec.area) == (1, 0, 0, 0)
    assert not (spec.refraction or spec.reflection or spec.soft_point or spec.emission or spec.ambient)
    assert "#define HAS_REFRACTION 0" in spec.defines() and "#define STACK_SIZE 0" in spec.defines()
    scene, settings = load(scenes_dir, "whitted")
    spec = specialise(scene, settings, "compute", split_spheres(scene))
    assert spec.refraction and spec.reflection and "#define STACK_SIZE 4" in spec.defines()   # max_depth - 1
    assert not specialise(scene, with_settings(settings, max_depth=1), "compute", split_spheres(scene)).refraction


def test_empty_scene_is_reported(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "light_point")
    scene.spheres.centers, scene.spheres.radii = np.zeros((0, 3)), np.zeros(0)
    scene.spheres.materials = np.zeros(0, dtype=np.int64)
    with pytest.raises(RenderError, match="nothing to render"):
        compute_renderer.render(scene, settings)


def test_singular_lobe_shows_no_point_light_highlight(compute_renderer, scenes_dir):
    """As in Cycles, a GGX lobe with alpha^2 <= 2e-10 (roughness <= 0.00376) is a delta: a point light
    gives it no highlight (it used to put ~1e5 times the lobe's mean into one pixel). Just above the
    threshold the highlight is back, on the GPU and in the reference alike."""
    scene, settings = load(scenes_dir, "light_point", **SMALL, specular="ggx")
    for material in scene.materials:
        material.kd, material.ks, material.kr, material.kt = 0.0, 1.0, 0.0, 0.0
        material.fresnel = "none"
    images = {}
    for roughness in (0.0, 0.003, 0.01):
        shiny = copy.deepcopy(scene)
        for material in shiny.materials:
            material.roughness = roughness
        images[roughness] = compute_renderer.render(shiny, settings).image
        reference = render_reference(shiny, settings).image
        assert (relative_error(images[roughness], reference) > 1e-3).mean() <= 0.01
    dark = copy.deepcopy(scene)
    for material in dark.materials:
        material.ks = 0.0
    black = compute_renderer.render(dark, settings).image
    np.testing.assert_array_equal(images[0.0], black)
    np.testing.assert_array_equal(images[0.003], black)
    assert images[0.01][..., :3].max() > black[..., :3].max() + 0.1


def test_layering_takes_the_specular_layers_albedo_from_the_base():
    """Principled-like layering: the diffuse base keeps 1 - the GGX layer's directional albedo. Smooth and
    seen head-on that is F0 of the IOR; under a rough layer far less than Fresnel's F(cos_v) is taken at
    grazing angles (the old 1 - F(cos_v) darkened rough grounds far away against Cycles)."""
    from tracer.reference_bsdf import fresnel_dielectric, specular_albedo
    cos_v = np.linspace(0.02, 1.0, 50)
    for ior in (1.33, 1.5, 2.0):
        f0 = ((ior - 1) / (ior + 1)) ** 2
        smooth = specular_albedo(np.ones(1), np.zeros(1), np.full(1, ior))[0]
        assert abs(smooth - f0) < 0.01
        for roughness in (0.0, 0.3, 0.6, 1.0):
            e = specular_albedo(cos_v, np.full(50, roughness), np.full(50, ior))
            assert np.all((e >= 0.0) & (e <= 1.0)) and np.all(np.diff(e) <= 1e-12)  # falls toward normal view
        rough = specular_albedo(np.full(1, 0.05), np.full(1, 0.6), np.full(1, ior))[0]
        assert rough < 0.6 * fresnel_dielectric(np.full(1, 0.05), np.full(1, ior))[0]


def test_adaptive_sampling_adds_samples_only_where_neighbours_differ(compute_renderer, scenes_dir):
    """Unmarked pixels are the plain `spp` render bit for bit; marked ones equal a render with
    spp + adaptive_spp samples (the same sample sequence, averaged in two parts)."""
    from tracer.results import differs_from_neighbours
    scene, settings = load(scenes_dir, "whitted", width=64, height=48, spp=2, shadow_samples=1)
    base = compute_renderer.render(scene, settings)
    dense = compute_renderer.render(scene, with_settings(settings, spp=8))
    adaptive = compute_renderer.render(scene, with_settings(settings, adaptive_spp=6, adaptive_threshold=0.05))
    marked = differs_from_neighbours(base.image, 0.05)
    assert 0.02 < marked.mean() < 0.6  # edges, not everything
    np.testing.assert_array_equal(adaptive.image[~marked], base.image[~marked])
    np.testing.assert_allclose(adaptive.image[marked], dense.image[marked], rtol=1e-5, atol=1e-6)
    assert base.stats["rays"] < adaptive.stats["rays"] < dense.stats["rays"]


def test_adaptive_sampling_matches_the_reference(compute_renderer, scenes_dir):
    scene, settings = load(scenes_dir, "area_light", width=48, height=36, spp=1, shadow_samples=2,
                           adaptive_spp=3)
    gpu = compute_renderer.render(scene, settings)
    reference = render_reference(scene, settings)
    assert (relative_error(gpu.image, reference.image) > 1e-3).mean() <= 0.01
    assert abs(gpu.stats["rays"] - reference.stats["rays"]) <= 0.01 * reference.stats["rays"]


@pytest.mark.parametrize("name", ["whitted", "area_light", "glass_tir"])
def test_the_refine_pass_over_a_list_of_pixels_equals_the_masked_one(compute_renderer, fragment_renderer,
                                                                    scenes_dir, name):
    """The compute path's refine pass dispatches only the marked pixels (their list) and has no mask;
    the fragment path runs every pixel of the tile and skips the unmarked ones. Both give the same image
    bit for bit and trace the same rays."""
    scene, settings = load(scenes_dir, name, width=80, height=60, spp=2, shadow_samples=2, adaptive_spp=5,
                           tile_size=32)
    listed = compute_renderer.render(scene, settings)
    fragment = fragment_renderer.render(scene, settings)
    np.testing.assert_array_equal(listed.image, fragment.image)
    assert listed.stats["rays"] == fragment.stats["rays"]
    spec = specialise(scene, settings, "compute", split_spheres(scene))
    assert "u_refine_mask" not in compute_renderer.program_for(spec)[0]


def test_an_ior_below_one_refracts_as_the_reference_does(compute_renderer, scenes_dir):
    """A bubble (IOR 0.75: less dense than around it) bends rays away from the normal, reflects totally
    beyond its critical angle on the way in, and differs from IOR 1 (which the add-on used to clamp it to)."""
    scene, settings = load(scenes_dir, "glass_tir", **SMALL)
    images = {}
    for ior in (0.75, 1.0):
        bubble = copy.deepcopy(scene)
        for material in bubble.materials:
            if material.kt > 0:
                material.ior = ior
        gpu = compute_renderer.render(bubble.validate(), settings)
        reference = render_reference(bubble, settings)
        error = relative_error(gpu.image, reference.image)
        assert np.median(error) <= 1e-4 and (error > 1e-3).mean() <= 0.01, ior
        images[ior] = gpu.image
    assert np.abs(images[0.75] - images[1.0]).max() > 0.05
