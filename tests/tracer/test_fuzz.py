"""Fuzz (issue 4, item 4): seeded random scenes, rendered small on the GPU and by the float64 reference.

Scenes span many orders of magnitude (a scene scale 1e-3..1e4, sphere radii 1e-3..10 times it, ground
spheres up to 1e4 times it, positions spread over 3 decades), every material kind (diffuse, Phong/GGX
specular, plain mirror, conductor, dielectric glass with IOR 1..2.5, emission, ambient) and every light
kind (point and spot with and without a radius, sun with and without an angle, rectangle and disk
areas), perspective, orthographic and thin-lens cameras, depth 1..6 and thresholds 0..0.01.

Every run checks FUZZ_SEEDS; `pytest --fuzz-seeds N` checks N seeds instead (0, 1, ..., N-1).
Must hold for every scene: no NaN or Inf pixel, alpha in [0, 1], and the GPU within FUZZ_BOUND of the
float64 reference (see there)."""

from __future__ import annotations

import math

import numpy as np

from tracer import scene_from_dict
from tracer.reference import render_reference

from .metrics import relative_error

FUZZ_SEEDS = list(range(20))

# Metric as in test_render.py: per pixel, worst channel of |gpu - ref| / (|ref| + 0.01). Bound, for
# every scene: the median pixel within 2e-3 and at most 5% of pixels over 1e-2 (at 16x12 one pixel is
# 0.5%). Over 300 seeds (tests/bench/results/fuzz.json, `make bench`) the worst scene median was 8.8e-4
# and the worst fraction over 1e-2 was 2.1%; 90% of scenes have medians under 2e-6. What reaches the
# bound is float32 itself: a scene's data rounded to float32 (a sphere of radius 0.9 at 4500 from the
# origin moves by ulp(4500) = 5e-4 of its radius), points on a ground sphere 1e5 times larger than the
# camera's distance, and chaotic paths (a camera inside a mirror sphere with small spheres in it), where
# single pixels flip (worst pixel error 100: kept out of the bound).
FUZZ_BOUND = {"median": 2e-3, "over_1e-2": 0.05}


def pytest_generate_tests(metafunc):  # noqa: D103  (collected by pytest from this module)
    if "fuzz_seed" in metafunc.fixturenames:
        count = metafunc.config.getoption("fuzz_seeds")
        metafunc.parametrize("fuzz_seed", list(range(count)) if count else FUZZ_SEEDS)


def _log_uniform(rng, low: float, high: float) -> float:
    return float(10.0 ** rng.uniform(math.log10(low), math.log10(high)))


def _unit(rng) -> list[float]:
    v = rng.normal(size=3)
    return (v / np.linalg.norm(v)).tolist()


def _material(rng, i: int) -> dict:
    kind = ["diffuse", "phong", "mirror", "conductor", "glass", "emissive", "ambient"][i % 7]
    color = rng.uniform(0.05, 1.0, size=3).tolist()
    m = {"name": f"{kind}{i}", "color": color, "kd": float(rng.uniform(0.2, 1.0))}
    if kind == "phong":
        m.update(ks=float(rng.uniform(0.1, 1.0)), shininess=_log_uniform(rng, 2, 2000),
                 roughness=float(rng.uniform(0.0, 1.0)))
    elif kind == "mirror":
        m.update(kd=0.1, ks=0.5, kr=float(rng.uniform(0.3, 1.0)), fresnel="none")
    elif kind == "conductor":
        m.update(kd=0.0, ks=1.0, kr=1.0, fresnel="conductor", specular_color=color,
                 roughness=float(rng.uniform(0.01, 0.5)))
    elif kind == "glass":
        m.update(kd=0.0, ks=float(rng.uniform(0.0, 1.0)), kr=1.0, kt=1.0, color=rng.uniform(0.7, 1.0, 3).tolist(),
                 ior=float(rng.choice([1.0, rng.uniform(1.0, 2.5)])), roughness=float(rng.uniform(0.02, 0.3)))
    elif kind == "emissive":
        m.update(kd=0.2, emission=rng.uniform(0.0, 3.0, size=3).tolist())
    elif kind == "ambient":
        m.update(ka=float(rng.uniform(0.1, 1.0)))
    return m


def _light(rng, kind: str, scale: float, target: np.ndarray) -> dict:
    distance = scale * _log_uniform(rng, 1.0, 100.0)
    position = (target + distance * np.abs(_unit(rng)) * [1, 1, 1] * np.sign([1, -1, 1])).tolist()
    toward = (target - np.array(position)).tolist()
    # Strength in proportion to distance^2 so each light is of order 1 at the target.
    intensity = float(rng.uniform(0.5, 4.0)) * distance ** 2
    if kind == "point":
        return {"type": "point", "position": position, "strength": intensity,
                "radius": float(rng.choice([0.0, distance * rng.uniform(0.01, 0.3)]))}
    if kind == "spot":
        return {"type": "spot", "position": position, "direction": toward, "strength": intensity,
                "radius": float(rng.choice([0.0, distance * 0.05])), "spot_angle_deg": float(rng.uniform(5, 170)),
                "blend": float(rng.uniform(0.0, 1.0))}
    if kind == "sun":
        return {"type": "sun", "direction": toward, "strength": float(rng.uniform(0.5, 5.0)),
                "angle_deg": float(rng.choice([0.0, rng.uniform(0.1, 20.0)]))}
    size = (distance * rng.uniform(0.05, 1.0, size=2)).tolist()
    axis = np.cross(toward, _unit(rng))
    return {"type": "area", "position": position, "direction": toward, "axis_u": axis.tolist(), "size": size,
            "shape": str(rng.choice(["rectangle", "disk"])), "strength": float(rng.uniform(0.5, 5.0))}


def random_scene(seed: int) -> tuple:
    rng = np.random.default_rng(1_000_003 * seed + 4)
    scale = _log_uniform(rng, 1e-3, 1e4)
    materials = [_material(rng, i) for i in rng.permutation(7)[: rng.integers(3, 8)]]
    n = int(rng.integers(2, 9))
    center = scale * np.array(_unit(rng)) * _log_uniform(rng, 1e-2, 1e2)   # away from the world origin
    spheres = []
    for _ in range(n):
        offset = scale * _log_uniform(rng, 1e-1, 30.0) * np.array(_unit(rng))
        spheres.append({"center": (center + offset).tolist(), "radius": scale * _log_uniform(rng, 1e-3, 10.0),
                        "material": int(rng.integers(len(materials)))})
    if rng.uniform() < 0.6:  # a ground sphere, up to 1e4 times the scene's scale, touching the target
        ground = scale * _log_uniform(rng, 10.0, 1e4)
        spheres.append({"center": (center - [0.0, 0.0, ground]).tolist(), "radius": ground,
                        "material": int(rng.integers(len(materials)))})
    kinds = ["point", "spot", "sun", "area"]
    lights = [_light(rng, kind, scale, center) for kind in kinds if rng.uniform() < 0.6] or \
             [_light(rng, str(rng.choice(kinds)), scale, center)]
    # The camera frames one of the spheres (filling 1/10 to all of the view), from outside all of them
    # or, now and then, from wherever it lands (inside glass, inside the ground...).
    target = spheres[int(rng.integers(n))]
    fov = float(rng.uniform(10, 120))
    distance = target["radius"] / math.tan(math.radians(fov) / 2) * _log_uniform(rng, 1.0, 10.0)
    anywhere = rng.uniform() < 0.15
    for _ in range(20):
        position = np.array(target["center"]) + distance * np.array(_unit(rng))
        if anywhere or all(np.linalg.norm(position - s["center"]) > s["radius"] for s in spheres):
            break
    camera = {"position": position.tolist(), "look_at": target["center"], "fov_deg": fov}
    projection = rng.choice(["perspective", "perspective", "orthographic", "thin_lens"])
    if projection == "orthographic":
        camera.update(projection="orthographic", ortho_scale=target["radius"] * _log_uniform(rng, 2.0, 20.0))
    elif projection == "thin_lens":
        camera.update(aperture_radius=distance * 0.02, focus_distance=distance)
    data = {"camera": camera, "materials": materials, "spheres": spheres, "lights": lights,
            "world": {"background": rng.uniform(0.0, 1.0, size=3).tolist(),
                      "ambient": rng.uniform(0.0, 0.3, size=3).tolist()},
            "render": {"width": 16, "height": 12, "spp": int(rng.integers(1, 3)),
                       "max_depth": int(rng.integers(1, 7)),
                       "min_contribution": float(rng.choice([0.0, 0.001, 0.01])),
                       "shadow_samples": int(rng.integers(1, 3)), "specular": str(rng.choice(["phong", "ggx"])),
                       "pixel_filter": str(rng.choice(["box", "blackman-harris"]))}}
    return scene_from_dict(data)


def fuzz_errors(renderer, seed: int) -> dict:
    """Render one random scene both ways; the numbers the bound is checked on."""
    scene, settings = random_scene(seed)
    gpu = renderer.render(scene, settings).image
    ref = render_reference(scene, settings).image
    error = relative_error(gpu, ref)
    return {"seed": seed, "finite": bool(np.all(np.isfinite(gpu))),
            "alpha_ok": bool(np.all((gpu[..., 3] >= 0) & (gpu[..., 3] <= 1))),
            "median": float(np.median(error)), "over_1e-2": float((error > 1e-2).mean()),
            "max": float(error.max()), "coverage": float(ref[..., 3].mean()),
            "mean_radiance": float(ref[..., :3].mean()), "spheres": len(scene.spheres), "lights": len(scene.lights)}


def test_random_scene(compute_renderer, fuzz_seed):
    result = fuzz_errors(compute_renderer, fuzz_seed)
    assert result["finite"], result
    assert result["alpha_ok"], result
    assert result["median"] <= FUZZ_BOUND["median"], result
    assert result["over_1e-2"] <= FUZZ_BOUND["over_1e-2"], result


def test_fixed_seeds_cover_every_kind():
    """The seeds every run checks include every material kind, light kind and camera kind."""
    materials, lights, cameras = set(), set(), set()
    for seed in FUZZ_SEEDS:
        scene, _ = random_scene(seed)
        used = {int(i) for i in scene.spheres.materials}
        materials |= {scene.materials[i].name.rstrip("0123456789") for i in used}
        for light in scene.lights:
            sized = getattr(light, "radius", 0) > 0 or getattr(light, "angle_deg", 0) > 0
            lights.add(f"{light.type}{' sized' if sized else ''}" if light.type != "area" else f"area {light.shape}")
        cameras.add("thin_lens" if scene.camera.aperture_radius > 0 else scene.camera.projection)
    assert materials == {"diffuse", "phong", "mirror", "conductor", "glass", "emissive", "ambient"}
    assert lights == {"point", "point sized", "spot", "spot sized", "sun", "sun sized", "area rectangle",
                      "area disk"}
    assert cameras == {"perspective", "orthographic", "thin_lens"}
