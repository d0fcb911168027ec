"""Where float32 methods fail (issue 4): the tracer's intersection and ray offsets hold at the bounds of
the stability charts, and refraction's edge cases match the float64 reference.

The measurements are those of `make bench` (tests/bench/stability.py), run on the GLSL the tracer
includes (shaders/geometry.glsl), so a change there that loses accuracy fails here."""

import copy

import numpy as np
import pytest

from tests.bench import stability
from tracer import scene_from_dict, with_settings
from tracer.reference import render_reference

from .metrics import relative_error


# ---- 1. ray-sphere intersection ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def intersection():
    return stability.measure_intersection()


def test_exact_roots_are_exact_on_known_rays():
    records = np.zeros((3, 3, 4), dtype=np.float32)
    records[:, 1, :3] = [0.0, 0.0, 1.0]
    records[:, 2, 3] = 1.0
    records[0, 0, :3] = [0.0, 0.0, -5.0]      # through the centre: t = 4, 6
    records[1, 0, :3] = [0.6, 0.0, -5.0]      # impact 0.6: t = 5 -/+ 0.8
    records[2, 0, :3] = [1.0, 1e-3, -5.0]     # just outside the silhouette: a miss
    hit, t_near, t_far = stability.exact_roots(records)
    assert hit.tolist() == [True, True, False]
    np.testing.assert_allclose(t_near[:2], [4.0, 5.0 - 0.8], rtol=1e-7)  # 0.6 is inexact in float32
    np.testing.assert_allclose(t_far[:2], [6.0, 5.0 + 0.8], rtol=1e-7)


def test_every_query_is_answered(intersection):
    # measure_intersection raises if the NaN poison survives; every cell has rays of both kinds.
    for row in intersection["methods"]["tracer"]:
        assert row["rays_across"] > 0 and row["rays_silhouette"] > 0
        assert row["max_relative_error_t"] is not None


def test_tracer_intersection_keeps_t_within_1e5_up_to_distance_1e6(intersection):
    for row in intersection["methods"]["tracer"]:
        if row["distance_over_radius"] <= 1e6:
            assert row["max_relative_error_t"] < 1e-5, row
            assert row["missed_across"] == 0, row  # no ray through the disk is lost
            assert row["decision_error_rate_across"] == 0.0, row


def test_geometric_method_fails_where_the_tracer_holds(intersection):
    """The sweep discriminates: at distance/radius 1e6 the seed's geometric method is far off."""
    tracer = stability._row(intersection, "tracer", 1e6)
    geometric = stability._row(intersection, "geometric", 1e6)
    assert geometric["max_relative_error_t"] > 100 * tracer["max_relative_error_t"]
    assert geometric["max_relative_error_t"] > 1e-5
    assert geometric["decision_error_rate_across"] > 0.05
    assert geometric["decision_error_rate_silhouette"] > tracer["decision_error_rate_silhouette"]


# ---- 2. self-intersection ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def offsets():
    return stability.measure_offsets()


def test_tracer_offset_has_no_acne_and_no_leaks_at_any_scale(offsets):
    assert [row["scale"] for row in offsets["rows"][::len(stability.SUN_ELEVATIONS_DEG)]] == stability.SCALES
    for row in offsets["rows"]:
        assert row["lit_samples"] > 100 and row["samples"] > 500
        assert row[stability.TRACER_OFFSET]["acne"] == 0, row
        assert row[stability.TRACER_OFFSET]["leaks"] == 0, row
        assert row[stability.TRACER_OFFSET]["refraction_self_hits"] == 0, row  # glass: inward offsets too
        assert row[stability.TRACER_OFFSET]["refraction_lost"] == 0, row
    # Contact-shadow samples exist wherever the sun is not grazing.
    assert all(row["contact_shadow_samples"] > 20 for row in offsets["rows"] if row["sun_elevation_deg"] >= 5)


def test_acne_and_leaks_are_detected(offsets):
    """The counts can fail: re-projection alone gives acne and refracted rays that hit their own entry at
    every scale, and origins pushed through the ball (the control) leak at every scale."""
    totals = offsets["totals_per_scale"]
    for scale in stability.SCALES:
        assert totals["reprojection"]["acne"][f"{scale:g}"] > 0
        assert totals["reprojection"]["refraction_self_hits"][f"{scale:g}"] > 0
        assert totals[stability.CONTROL_METHOD]["leaks"][f"{scale:g}"] > 0
    assert totals["fixed_epsilon"]["acne"]["100000"] > 0  # a fixed epsilon is too small at large scales


def contact_scene(scale: float, elevation_deg: float) -> tuple:
    """A unit ball (times scale) on a ground sphere 1000 times larger, lit by a sun only: every pixel is
    either lit (> 0) or in shadow (exactly 0), so acne and leaks show as zero / non-zero flips."""
    e = np.radians(elevation_deg)
    shift = np.array([0.31, -0.17, 0.0])
    data = {
        "camera": {"position": ((shift + [0.5, -4.0, 1.5]) * scale).tolist(),
                   "look_at": ((shift + [-0.6, 0.4, 0.4]) * scale).tolist(), "fov_deg": 50},
        "materials": [{"name": "white", "color": [0.8, 0.8, 0.8], "kd": 1.0}],
        "spheres": [{"center": ((shift + [0, 0, -1000.0]) * scale).tolist(), "radius": 1000.0 * scale},
                    {"center": ((shift + [0, 0, 1.0]) * scale).tolist(), "radius": scale}],
        "lights": [{"type": "sun", "direction": [-np.cos(e) * 0.8, np.cos(e) * 0.6, -np.sin(e)], "strength": 3.0}],
        "world": {"background": [0.0, 0.0, 0.0]},
        "render": {"width": 64, "height": 48, "spp": 1, "max_depth": 1, "pixel_filter": "box"},
    }
    return scene_from_dict(data)


def _settled(mask: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood is all in `mask` (away from shadow edges and silhouettes)."""
    padded = np.pad(mask, 1, constant_values=False)
    out = np.ones_like(mask)
    for dy in range(3):
        for dx in range(3):
            out &= padded[dy:dy + mask.shape[0], dx:dx + mask.shape[1]]
    return out


@pytest.mark.parametrize("elevation_deg", [35.0, 4.0])
def test_tracer_renders_contact_scene_without_acne_or_leaks_at_every_scale(compute_renderer, elevation_deg):
    """End to end through the tracer: at scales 1e-3..1e5 no settled lit pixel of the float64 reference
    comes out dark on the GPU (acne) and no settled contact-shadow pixel comes out lit (leak)."""
    shadow_pixels = 0
    for scale in stability.SCALES:
        scene, settings = contact_scene(scale, elevation_deg)
        gpu = compute_renderer.render(scene, settings).image[..., 0].astype(np.float64)
        ref = render_reference(scene, settings).image
        covered = ref[..., 3] == 1.0
        lit = _settled(covered & (ref[..., 0] > 1e-3))
        dark = _settled(covered & (ref[..., 0] == 0.0))
        assert lit.sum() > 500
        acne = lit & (gpu < 0.5 * ref[..., 0])
        leaks = dark & (gpu != 0.0)
        assert not acne.any(), f"scale {scale:g}: {acne.sum()} acne pixels"
        assert not leaks.any(), f"scale {scale:g}: {leaks.sum()} leak pixels"
        shadow_pixels += int(dark.sum())
    assert shadow_pixels > 0  # the contact shadow is in view


# ---- 3. refraction edge cases -----------------------------------------------------------------------------------

GLASS = {"name": "glass", "color": [1.0, 1.0, 1.0], "kd": 0.0, "ks": 0.0, "kr": 1.0, "kt": 1.0, "ior": 1.5}


def glass_scene(glass: dict, glass_spheres: list, camera: dict, render: dict | None = None,
                background=(0.5, 0.6, 0.8)) -> tuple:
    """Glass spheres among diffuse spheres on a ground, lit by a sun that shines toward the camera's
    right and slightly down, so that the glass spheres' shadows fall out of view."""
    data = {
        "camera": camera,
        "materials": [{"name": "ground", "color": [0.7, 0.7, 0.7], "kd": 1.0},
                      {"name": "red", "color": [0.8, 0.2, 0.1], "kd": 1.0, "ka": 1.0},
                      {"name": "blue", "color": [0.1, 0.3, 0.9], "kd": 0.6, "ks": 0.3, "roughness": 0.3},
                      {"name": "lamp", "color": [0.0, 0.0, 0.0], "kd": 0.0, "emission": [2.0, 1.8, 1.2]},
                      glass],
        "spheres": [{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                    {"center": [-1.2, 4.0, 0.8], "radius": 0.8, "material": "red"},
                    {"center": [1.0, 5.0, 1.0], "radius": 1.0, "material": "blue"},
                    {"center": [0.0, 7.0, 2.5], "radius": 0.6, "material": "lamp"},
                    *[{"center": c, "radius": r, "material": "glass"} for c, r in glass_spheres]],
        "lights": [{"type": "sun", "direction": [1.0, -1.0, -0.1], "strength": 2.0}],
        "world": {"background": list(background), "ambient": [0.05, 0.05, 0.05]},
        "render": {"width": 64, "height": 48, "spp": 2, "max_depth": 12, "min_contribution": 0.0,
                   **(render or {})},
    }
    return scene_from_dict(data)


CAMERA = {"position": [0.0, -5.0, 1.2], "look_at": [0.0, 3.0, 1.0], "fov_deg": 50}


def without_glass(scene):
    bare = copy.deepcopy(scene)
    keep = bare.spheres.materials != 4
    bare.spheres.centers, bare.spheres.radii = bare.spheres.centers[keep], bare.spheres.radii[keep]
    bare.spheres.materials = bare.spheres.materials[keep]
    return bare


def assert_matches_reference(renderer, scene, settings, over_1e3=0.01):
    gpu = renderer.render(scene, settings)
    ref = render_reference(scene, settings)
    assert np.all(np.isfinite(gpu.image))
    error = relative_error(gpu.image, ref.image)
    assert np.median(error) <= 1e-4
    assert (error > 1e-3).mean() <= over_1e3
    assert abs(gpu.stats["rays"] - ref.stats["rays"]) <= 2e-3 * ref.stats["rays"]
    return gpu, ref


@pytest.mark.parametrize("camera_inside", [False, True])
def test_ior_one_makes_the_glass_vanish(compute_renderer, camera_inside):
    """At IOR 1 Fresnel is 0 and rays pass straight through: the image equals the image without the
    sphere (ks = kd = 0, so the glass adds no highlight; its shadow falls out of view)."""
    glass = {**GLASS, "ior": 1.0}
    spheres = [([0.0, -3.0, 1.2], 1.2)] if camera_inside else [([0.3, 1.0, 1.6], 0.8)]
    scene, settings = glass_scene(glass, spheres, CAMERA)
    with_sphere = compute_renderer.render(scene, settings)
    bare = compute_renderer.render(without_glass(scene), settings)
    assert with_sphere.stats["rays"] > bare.stats["rays"]  # the glass was traced through
    assert with_sphere.image[..., 3].sum() > bare.image[..., 3].sum()  # and covers pixels (alpha = coverage)
    # float32: each pass through the sphere moves the ray by a few ULPs of the hit point
    np.testing.assert_allclose(with_sphere.image[..., :3], bare.image[..., :3], rtol=1e-4, atol=1e-5)


def test_total_internal_reflection_traps_light_inside_a_sphere(compute_renderer):
    """Camera inside a glass sphere (IOR 1.5), near its wall: rays meeting the wall beyond the critical
    angle (sin > 1/1.5) reflect totally at every bounce (a sphere keeps the angle), so they never leave
    and see black; rays well below it escape with weight 1 - Fr^k and see the background."""
    background = np.array([0.5, 0.6, 0.8])
    data = {
        "camera": {"position": [0.0, -0.8, 0.0], "forward": [1.0, 0.0, 0.0], "fov_deg": 100},
        "materials": [GLASS],
        "spheres": [{"center": [0.0, 0.0, 0.0], "radius": 1.0, "material": "glass"}],
        "lights": [],
        "world": {"background": background.tolist()},
        "render": {"width": 48, "height": 32, "spp": 1, "max_depth": 24, "min_contribution": 0.0,
                   "pixel_filter": "box", "filter_width": 0.01},
    }
    scene, settings = scene_from_dict(data)
    gpu, _ = assert_matches_reference(compute_renderer, scene, settings)
    # sin of the incidence angle at the wall for each pixel's centre ray: |o x d| / R.
    right, up, forward = scene.camera.basis()
    hx, hy = scene.camera.half_extent(settings.width, settings.height)
    px, py = np.meshgrid(np.arange(settings.width) + 0.5, np.arange(settings.height) + 0.5)
    d = (((2 * px / settings.width - 1) * hx)[..., None] * right + ((1 - 2 * py / settings.height) * hy)[..., None] * up
         + forward)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    sin_i = np.linalg.norm(np.cross(scene.camera.position, d), axis=-1)
    trapped, escaping = sin_i > 1 / 1.5 + 0.02, sin_i < 1 / 1.5 - 0.1
    assert trapped.sum() > 50 and escaping.sum() > 50
    assert np.all(gpu.image[trapped][:, :3] == 0.0)
    np.testing.assert_allclose(gpu.image[escaping][:, :3], np.broadcast_to(background, (escaping.sum(), 3)),
                               rtol=2e-3)


def test_camera_inside_glass_sphere_matches_reference(renderer):
    scene, settings = glass_scene(GLASS, [([0.0, -4.5, 1.2], 1.0)], CAMERA)
    assert_matches_reference(renderer, scene, settings)


def test_grazing_rays_at_a_glass_silhouette(compute_renderer):
    """A crop across a glass sphere's edge at 4 samples per pixel: rays at near-90-degree incidence
    (Fresnel -> 1, refracted direction -> tangent) stay finite and match the reference."""
    scene, settings = glass_scene(GLASS, [([0.0, 0.0, 1.2], 1.2)], CAMERA,
                                  {"width": 256, "height": 192, "spp": 4})
    # Where the sphere's right edge crosses the image's middle row.
    settings = with_settings(settings, region=(150, 60, 48, 48))
    gpu, ref = assert_matches_reference(compute_renderer, scene, settings, over_1e3=0.03)
    coverage = ref.image[..., 3]
    assert 0.1 < coverage.mean() < 0.95  # the crop does straddle the edge


@pytest.mark.parametrize("distance", [2.0, 1.4], ids=["touching", "overlapping"])
def test_touching_and_overlapping_glass_spheres(renderer, distance):
    spheres = [([-distance / 2, 1.0, 1.2], 1.0), ([distance / 2, 1.0, 1.2], 1.0)]
    scene, settings = glass_scene(GLASS, spheres, CAMERA)
    assert_matches_reference(renderer, scene, settings, over_1e3=0.02)


# ---- 3. ground spheres far larger than the scene (issue 14) ----------------------------------------------

@pytest.fixture(scope="module")
def ground(compute_renderer):
    return stability.measure_ground(compute_renderer, size=(64, 48), spp=2, shadow_samples=2)


def test_a_ground_sphere_of_any_radius_matches_the_reference(ground):
    """Radius 1e3..1e9 under a ball of radius 1: within the test scenes' bounds (tests/tracer/test_render.py),
    and the image's mean within 1e-5 of the reference's."""
    assert [row["radius"] for row in ground["rows"]] == stability.GROUND_RADII
    for row in ground["rows"]:
        local = row["local_frame"]
        assert local["median"] <= 1e-4 and local["over_1e-3"] <= 0.01, row
        assert abs(local["mean_error"]) <= 1e-5, row


def test_the_sphere_table_fails_where_the_local_frame_holds(ground):
    """The sweep discriminates: with the ground in the table, float32 loses the scene from 1e4 on, and
    from 1e7 on the ground renders black."""
    table = {row["radius"]: row["table"] for row in ground["rows"]}
    assert table[1e4]["over_1e-3"] > 0.05
    assert table[1e6]["mean_error"] > 0.01           # too bright
    assert all(table[r]["mean_error"] < -0.5 for r in (1e7, 1e8, 1e9))


def test_the_fragment_path_takes_the_same_local_frame(fragment_renderer):
    ground = stability.measure_ground(fragment_renderer, radii=[1e9], size=(64, 48), spp=2, shadow_samples=2)
    local = ground["rows"][0]["local_frame"]
    assert local["median"] <= 1e-4 and local["over_1e-3"] <= 0.01
