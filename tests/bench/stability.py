"""Benchmark: where float32 ray-tracing methods fail, measured in the GLSL the tracer runs.

* Ray-sphere intersection (issue 4, item 1): the seed's geometric method, the textbook quadratic and
  the tracer's robust form (shaders/geometry.glsl), all run by shaders/stability_intersection.glsl on
  the same float32 rays, against exact roots of the same float32 inputs. Swept over distance/radius
  1..1e7 and radius 1e-4..1e6, with rays across the sphere and rays within 1e-7..1e-1 of its silhouette.
* Shadow-ray origins (item 2): a fixed epsilon, a scale-relative epsilon, re-projection onto the
  sphere, the integer-ULP offset of Ray Tracing Gems ch. 6 and the tracer's error-bounded offset, run by
  shaders/stability_offsets.glsl on a ball resting on a ground sphere, over scene scales 1e-3..1e5 and
  sun elevations down to grazing. Counts acne (a lit point shadowed by its own sphere) and leaks (a
  point in the ball's contact shadow that comes out lit), judged in float64, and refracted rays started
  inside a sphere that hit their own entry point.
* Ground spheres (issue 14, item 1): a ball of radius 1 on a ground sphere of radius 1e3..1e9, rendered
  with the ground in the sphere table (the table's intersection, centre and radius in float32) and as a
  large sphere in its local frame (what the tracer does now, shaders/surfaces.glsl), each against the
  float64 reference with the test scenes' metric.
* Fuzz (item 4): the random scenes of tests/tracer/test_fuzz.py over FUZZ_SURVEY_SEEDS seeds, GPU
  against the float64 reference: the numbers behind the fuzz test's bound.

Writes tests/bench/results/stability_intersection.{png,json}, stability_offsets.{png,json},
stability_ground.{png,json} and fuzz.json. The tests in tests/tracer/test_stability.py and
test_fuzz.py call the same measurements and hold the tracer to them.
"""

from __future__ import annotations

import json
import math
from contextlib import contextmanager
from fractions import Fraction
from functools import lru_cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SHADERS = ROOT / "shaders"
RESULTS = Path(__file__).parent / "results"

INTERSECTION_METHODS = ["geometric", "quadratic", "tracer"]
DISTANCE_RATIOS = [10.0 ** (e / 2) for e in range(15)]      # distance / radius, 1 .. 1e7
RADII = [10.0 ** e for e in range(-4, 7)]                    # 1e-4 .. 1e6
RAYS_ACROSS = 32      # per (ratio, radius): impact parameter uniform over the disk, up to 0.95 r
RAYS_SILHOUETTE = 32  # per (ratio, radius): impact parameter r (1 +/- delta), delta in 1e-7..1e-1

OFFSET_METHODS = ["fixed_epsilon", "relative_epsilon", "reprojection", "ulp_offset", "error_bounded"]
TRACER_OFFSET = "error_bounded"  # what shaders/geometry.glsl's offset_origin implements
# Not a method: origins pushed 2.5 ball radii along n, through the ball, so contact shadows must leak;
# the tests use it to show that leaks are counted.
CONTROL_METHOD = "control_push_through"
SCALES = [10.0 ** e for e in range(-3, 6)]                   # scene scale 1e-3 .. 1e5
SUN_ELEVATIONS_DEG = [45.0, 5.0, 0.5, 0.05]
GROUND_RATIO = 1000.0   # ground sphere radius / ball radius, as in the test scenes
BALL_SAMPLES = 192      # per (scale, elevation): points on the ball, n.l log-uniform down to 1e-6
GROUND_SAMPLES = 384    # per (scale, elevation): ground points 1e-3..30 ball radii from the contact
MARGIN = 1e-3           # float64 verdicts need the shadow ray to clear (or cut) a sphere by this fraction


# ---- running a test shader ---------------------------------------------------------------------------

@lru_cache(maxsize=1)
def _context():
    import moderngl
    return moderngl.create_standalone_context(backend="egl", require=430)


@lru_cache(maxsize=None)
def _shader(name: str, defines: str = ""):
    ctx = _context()
    source = "#version 430\n" + defines + (SHADERS / "geometry.glsl").read_text() + (SHADERS / name).read_text()
    with ctx:
        return ctx.compute_shader(source)


def run_test_shader(name: str, records: np.ndarray, outputs_per_record: int, uniforms: dict | None = None,
                    defines: str = "") -> np.ndarray:
    """Run a stability_*.glsl compute shader over float32 `records` (n, k, 4); returns
    (n, outputs_per_record, 4) float32. The output buffer is filled with NaN before the run."""
    ctx = _context()
    records = np.ascontiguousarray(records, dtype=np.float32)
    n = len(records)
    shader = _shader(name, defines)  # before the `with`: nested `with ctx:` leaves no context current
    with ctx:
        queries = ctx.buffer(records.tobytes())
        results = ctx.buffer(np.full((n, outputs_per_record, 4), np.nan, dtype=np.float32).tobytes())
        try:
            queries.bind_to_storage_buffer(0)
            results.bind_to_storage_buffer(1)
            shader["u_count"].value = n
            for key, value in (uniforms or {}).items():
                shader[key].write(np.ascontiguousarray(value, dtype=np.float32).tobytes())
            shader.run((n + 63) // 64)
            ctx.finish()
            out = np.frombuffer(results.read(), dtype=np.float32).reshape(n, outputs_per_record, 4).copy()
        finally:
            queries.release()
            results.release()
    return out


# ---- 1. ray-sphere intersection ------------------------------------------------------------------------

def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perpendicular(u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random unit vectors perpendicular to the rows of u."""
    return _unit(np.cross(u, rng.normal(size=u.shape)))


def intersection_queries(seed: int = 4) -> dict:
    """Float32 rays for every (distance ratio, radius): `records` (n, 3, 4) = origin, direction,
    sphere; per ray its ratio, radius and kind (0 across the sphere, 1 near the silhouette)."""
    rng = np.random.default_rng(seed)
    records, ratio_of, radius_of, kind_of = [], [], [], []
    for ratio in DISTANCE_RATIOS:
        for radius in RADII:
            count = RAYS_ACROSS + RAYS_SILHOUETTE
            center = radius * rng.uniform(-1.0, 1.0, size=(count, 3))
            u = _unit(rng.normal(size=(count, 3)))           # from the centre toward the origin
            w = _perpendicular(u, rng)
            distance = ratio * radius
            across = radius * 0.95 * np.sqrt(rng.uniform(size=RAYS_ACROSS))
            delta = 10.0 ** rng.uniform(-7.0, -1.0, size=RAYS_SILHOUETTE) * rng.choice([-1.0, 1.0], RAYS_SILHOUETTE)
            impact = np.concatenate([across, radius * (1.0 + delta)])
            sin_a = np.minimum(impact / distance, 1.0)         # ratio 1: the origin is on the sphere
            direction = -np.sqrt(1.0 - sin_a ** 2)[:, None] * u + sin_a[:, None] * w
            origin = center + distance * u
            keep = impact < distance                            # a ray from the sphere cannot pass outside it
            block = np.zeros((count, 3, 4))
            block[:, 0, :3], block[:, 1, :3] = origin, _unit(direction)
            block[:, 2, :3], block[:, 2, 3] = center, radius
            records.append(block[keep])
            ratio_of += [ratio] * int(keep.sum())
            radius_of += [radius] * int(keep.sum())
            kind_of.append(np.array([0] * RAYS_ACROSS + [1] * RAYS_SILHOUETTE)[keep])
    return {"records": np.concatenate(records).astype(np.float32), "ratio": np.array(ratio_of),
            "radius": np.array(radius_of), "kind": np.concatenate(kind_of)}


def _sqrt_fraction(x: Fraction) -> float:
    """sqrt of a non-negative Fraction, correctly rounded to float64's precision (about)."""
    return math.sqrt(float(x)) if x > 0 else 0.0


def exact_roots(records: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hit decision and both roots of |o + t d - c|^2 = r^2 for the float32 inputs taken as exact.
    The discriminant and c are exact rationals (its sign is the exact hit decision); the roots come from
    the cancellation-free forms q = -(b + sign(b) sqrt(disc)), t = q / a and c / q, each a few float64
    roundings from exact."""
    n = len(records)
    hit = np.zeros(n, dtype=bool)
    t_near = np.zeros(n)
    t_far = np.zeros(n)
    values = records.astype(np.float64)
    for i in range(n):
        o = [Fraction(float(x)) for x in values[i, 0, :3]]
        d = [Fraction(float(x)) for x in values[i, 1, :3]]
        c = [Fraction(float(x)) for x in values[i, 2, :3]]
        r = Fraction(float(values[i, 2, 3]))
        f = [o[k] - c[k] for k in range(3)]
        a = sum(x * x for x in d)
        b = sum(f[k] * d[k] for k in range(3))
        cc = sum(x * x for x in f) - r * r
        disc = b * b - a * cc
        hit[i] = disc >= 0
        if not hit[i]:
            continue
        root = _sqrt_fraction(disc)
        bf = float(b)
        q = -(bf + math.copysign(root, bf)) if bf != 0 else -root
        if q == 0.0:
            continue
        t1, t0 = q / float(a), float(cc) / q
        t_near[i], t_far[i] = min(t0, t1), max(t0, t1)
    return hit, t_near, t_far


def measure_intersection(seed: int = 4) -> dict:
    """Every method's relative error of t and hit/miss errors, per distance ratio (and radius)."""
    q = intersection_queries(seed)
    gpu = run_test_shader("stability_intersection.glsl", q["records"], len(INTERSECTION_METHODS))
    if np.isnan(gpu).any():
        raise RuntimeError("the intersection shader left results unwritten (NaN poison survived)")
    hit, t_near, t_far = exact_roots(q["records"])
    radius = q["radius"]
    # |t - t*| / max(|t*|, r): relative error of t; the radius floor only matters at ratio 1, where the
    # origin lies on the sphere and the near root is ~0.
    scale_near = np.maximum(np.abs(t_near), radius)
    scale_far = np.maximum(np.abs(t_far), radius)
    per_method = {}
    for m, name in enumerate(INTERSECTION_METHODS):
        g_hit = gpu[:, m, 0] > 0.5
        err = np.maximum(np.abs(gpu[:, m, 1] - t_near) / scale_near, np.abs(gpu[:, m, 2] - t_far) / scale_far)
        in_radii = np.maximum(np.abs(gpu[:, m, 1] - t_near), np.abs(gpu[:, m, 2] - t_far)) / radius
        rows = []
        for ratio in DISTANCE_RATIOS:
            cell = q["ratio"] == ratio
            across = cell & (q["kind"] == 0)
            silhouette = cell & (q["kind"] == 1)
            both = across & hit & g_hit   # relative error where method and truth agree on a hit
            rows.append({
                "distance_over_radius": ratio,
                "rays_across": int(across.sum()), "rays_silhouette": int(silhouette.sum()),
                "max_relative_error_t": float(err[both].max()) if both.any() else None,
                "median_relative_error_t": float(np.median(err[both])) if both.any() else None,
                "max_error_t_in_radii": float(in_radii[both].max()) if both.any() else None,
                "missed_across": int((across & hit & ~g_hit).sum()),
                "decision_error_rate_across": float((g_hit[across] != hit[across]).mean()),
                "decision_error_rate_silhouette": float((g_hit[silhouette] != hit[silhouette]).mean()),
                "max_relative_error_t_per_radius": {
                    f"{r:g}": (float(err[both & (radius == r)].max()) if (both & (radius == r)).any() else None)
                    for r in RADII},
            })
        per_method[name] = rows
    return {"methods": per_method, "distance_ratios": DISTANCE_RATIOS, "radii": RADII, "seed": seed,
            "rays": int(len(hit)),
            "metric": "relative error of t = max over both roots of |t - t*| / max(|t*|, r), over rays "
                      "across the sphere (impact parameter <= 0.95 r) that both the method and the exact "
                      "answer hit; decision error = method's hit/miss differs from the exact sign of the "
                      "discriminant; silhouette rays have impact parameter r(1 +/- delta), delta 1e-7..1e-1",
            "truth": "exact rational discriminant of the float32 inputs; roots by cancellation-free float64 "
                     "forms from the exact b, c and discriminant"}


def _row(result: dict, method: str, ratio: float) -> dict:
    return next(r for r in result["methods"][method] if r["distance_over_radius"] == ratio)


def summarise_intersection(result: dict) -> dict:
    """The headline numbers at distance/radius 1e6 and 1e7."""
    summary = {}
    for ratio in (1e6, 1e7):
        key = f"{ratio:.0e}".replace("+0", "")
        summary[key] = {m: {k: _row(result, m, ratio)[k] for k in
                            ("max_relative_error_t", "max_error_t_in_radii", "decision_error_rate_across",
                             "decision_error_rate_silhouette")} for m in INTERSECTION_METHODS}
    tracer = _row(result, "tracer", 1e6)["max_relative_error_t"]
    geometric = _row(result, "geometric", 1e6)["max_relative_error_t"]
    summary["geometric_over_tracer_error_at_1e6"] = geometric / tracer if tracer else None
    g, t = _row(result, "geometric", 1e6), _row(result, "tracer", 1e6)
    summary["statement"] = (
        f"At distance/radius 1e6 the tracer's robust form keeps the relative error of t at "
        f"{t['max_relative_error_t']:.2g} (max over all radii) and misses no ray through the sphere's disk; "
        f"the seed's geometric method reaches {g['max_relative_error_t']:.2g}, "
        f"{summary['geometric_over_tracer_error_at_1e6']:.0f} times more, its hit points up to "
        f"{g['max_error_t_in_radii']:.0f} radii off, and it decides hit/miss wrongly for "
        f"{100 * g['decision_error_rate_across']:.0f}% of the rays through the disk and "
        f"{100 * g['decision_error_rate_silhouette']:.0f}% of those near the silhouette "
        f"(tracer: {100 * t['decision_error_rate_across']:.0f}% and {100 * t['decision_error_rate_silhouette']:.0f}%).")
    return summary


def intersection_chart(result: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_d) = plt.subplots(1, 2, figsize=(11, 4.2))
    colors = {"geometric": "tab:red", "quadratic": "tab:orange", "tracer": "tab:blue"}
    for name in INTERSECTION_METHODS:
        rows = result["methods"][name]
        x = [r["distance_over_radius"] for r in rows]
        worst = [r["max_relative_error_t"] or np.nan for r in rows]
        median = [r["median_relative_error_t"] or np.nan for r in rows]
        ax_t.loglog(x, np.maximum(worst, 1e-9), "-o", ms=3, color=colors[name], label=f"{name} (max)")
        ax_t.loglog(x, np.maximum(median, 1e-9), ":", color=colors[name], label=f"{name} (median)")
        ax_d.semilogx(x, [100 * r["decision_error_rate_silhouette"] for r in rows], "-o", ms=3,
                      color=colors[name], label=f"{name}: near silhouette")
        ax_d.semilogx(x, [100 * r["decision_error_rate_across"] for r in rows], "--", color=colors[name],
                      label=f"{name}: across the sphere")
    ax_t.axhline(1e-5, color="grey", lw=0.8, ls="--")
    ax_t.text(1.2, 1.3e-5, "1e-5 bound", color="grey", fontsize=8)
    ax_t.set(xlabel="distance / radius", ylabel="relative error of t (floored at 1e-9)",
             title="Ray-sphere t, float32 GLSL vs exact")
    ax_d.set(xlabel="distance / radius", ylabel="hit/miss decisions wrong (%)",
             title="Hit/miss decision errors")
    ax_t.legend(fontsize=7)
    ax_d.legend(fontsize=7)
    fig.suptitle(f"llvmpipe float32, radius 1e-4..1e6 pooled, {result['rays']} rays", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- 2. shadow-ray origins ------------------------------------------------------------------------------

def contact_scene(scale: float) -> np.ndarray:
    """A ball of radius `scale` resting on a ground sphere GROUND_RATIO times larger, touching at
    (0.31, -0.17, 0) * scale (off the world origin, so no coordinate is exactly zero). Rows: centre, radius."""
    shift = np.array([0.31, -0.17, 0.0]) * scale
    return np.array([[*(shift + [0.0, 0.0, -GROUND_RATIO * scale]), GROUND_RATIO * scale],
                     [*(shift + [0.0, 0.0, scale]), scale]])


def _hemisphere(n: np.ndarray, rng: np.random.Generator, min_cos: float) -> np.ndarray:
    """Random unit vectors v with v.n >= min_cos, cos log-uniform (grazing views well represented)."""
    t = _perpendicular(n, rng)
    b = np.cross(n, t)
    cos = 10.0 ** rng.uniform(math.log10(min_cos), 0.0, size=len(n))
    sin = np.sqrt(1.0 - cos ** 2)
    phi = rng.uniform(0.0, 2.0 * math.pi, size=len(n))
    return cos[:, None] * n + sin[:, None] * (np.cos(phi)[:, None] * t + np.sin(phi)[:, None] * b)


def _nearest64(o: np.ndarray, d: np.ndarray, spheres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float64 nearest hit (robust form) of rays (o, d) against the scene's spheres."""
    best = np.full(len(o), np.inf)
    index = np.full(len(o), -1)
    for k, (cx, cy, cz, r) in enumerate(spheres):
        f = o - [cx, cy, cz]
        b = np.einsum("ij,ij->i", f, d)
        perp = f - b[:, None] * d
        disc = r * r - np.einsum("ij,ij->i", perp, perp)
        c = np.einsum("ij,ij->i", f, f) - r * r
        q = -b - np.where(b >= 0, 1.0, -1.0) * np.sqrt(np.maximum(disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.where(q != 0, c / q, 0.0)
        near, far = np.minimum(t0, q), np.maximum(t0, q)
        t = np.where(near > 0, near, far)
        closer = (disc >= 0) & (t > 0) & (t < best)
        best[closer], index[closer] = t[closer], k
    return best, index


def _shadow_verdict64(p: np.ndarray, l: np.ndarray, sphere: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float64 verdict on a sun ray from p (on another sphere) against `sphere`: (surely blocked,
    surely clear), each by MARGIN of the radius; points in between are left out of the counts."""
    f = p - sphere[:3]
    r = sphere[3]
    b = np.einsum("ij,ij->i", f, l)
    miss = np.sqrt(np.maximum(np.einsum("ij,ij->i", f, f) - b * b, 0.0))   # closest approach to the centre
    ahead = -b                                                          # the centre's distance along l
    blocked = (miss < r * (1 - MARGIN)) & (ahead + np.sqrt(np.maximum(r * r - miss ** 2, 0.0)) > MARGIN * r)
    clear = (miss > r * (1 + MARGIN)) | (ahead + r < -MARGIN * r)
    return blocked, clear


def _surface_points(scale: float, sun: np.ndarray, spheres: np.ndarray, rng) -> tuple:
    """4 x BALL_SAMPLES points on the ball, then 4 x GROUND_SAMPLES on the ground: the points, their
    normals, the sphere each is on (1: the ball, 0: the ground), and the contact point."""
    ground, ball = spheres
    # Ball points: normal at angle arccos(mu) from the sun, mu log-uniform (the terminator is grazing).
    mu = 10.0 ** rng.uniform(-6.0, 0.0, size=4 * BALL_SAMPLES)
    around = _perpendicular(np.broadcast_to(sun, (len(mu), 3)), rng)
    n_ball = mu[:, None] * sun + np.sqrt(1 - mu ** 2)[:, None] * around
    p_ball = ball[:3] + ball[3] * n_ball
    # Ground points: a ring of radius rho around the contact, projected onto the ground sphere.
    rho = scale * 10.0 ** rng.uniform(-3.0, math.log10(30.0), size=4 * GROUND_SAMPLES)
    phi = rng.uniform(0.0, 2.0 * math.pi, size=len(rho))
    contact = ball[:3] - [0.0, 0.0, scale]
    radial = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    n_ground = _unit(contact + rho[:, None] * radial - ground[:3])
    p_ground = ground[:3] + ground[3] * n_ground
    on = np.concatenate([np.ones(len(p_ball), int), np.zeros(len(p_ground), int)])
    return np.concatenate([p_ball, p_ground]), np.concatenate([n_ball, n_ground]), on, contact


def offset_samples(scale: float, elevation_deg: float, seed: int) -> dict:
    """Float32 camera rays (origin, direction, sun direction) at points on the ball (n.l log-uniform in
    1e-6..1) and on the ground around the contact (distance 1e-3..30 ball radii, log-uniform), viewed
    from 0.5..5 ball radii at incidences down to cos = 0.01; with their float64 ground truth."""
    rng = np.random.default_rng(seed)
    spheres = contact_scene(scale)
    e = math.radians(elevation_deg)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    sun = np.array([math.cos(e) * math.cos(azimuth), math.cos(e) * math.sin(azimuth), math.sin(e)])
    points, normals, on, contact = _surface_points(scale, sun, spheres, rng)
    view = _hemisphere(normals, rng, 0.01)
    distance = scale * rng.uniform(0.5, 5.0, size=len(points))
    origin = (points + distance[:, None] * view).astype(np.float32)
    direction = _unit(points - origin.astype(np.float64)).astype(np.float32)
    o64, d64 = origin.astype(np.float64), direction.astype(np.float64)
    t, index = _nearest64(o64, d64, spheres)
    keep = index == on                      # the camera sees the intended sphere first
    inside = np.zeros(len(o64), dtype=bool)
    for s in spheres:                       # and does not start inside one
        inside |= np.linalg.norm(o64 - s[:3], axis=1) < s[3]
    keep &= ~inside
    chosen = np.concatenate([np.flatnonzero(keep & (on == 1))[:BALL_SAMPLES],
                             np.flatnonzero(keep & (on == 0))[:GROUND_SAMPLES]])
    o64, d64, t, on = o64[chosen], d64[chosen], t[chosen], on[chosen]
    center = spheres[on, :3]
    n64 = _unit(o64 + t[:, None] * d64 - center)
    p64 = center + spheres[on, 3][:, None] * n64
    sun32 = np.broadcast_to(sun.astype(np.float32), (len(chosen), 3))
    lit_side = n64 @ sun.astype(np.float32).astype(np.float64) > 0.0
    other = spheres[1 - on]
    blocked = np.zeros(len(chosen), dtype=bool)
    clear = np.zeros(len(chosen), dtype=bool)
    for which in (0, 1):
        rows = on == which
        b, c = _shadow_verdict64(p64[rows], sun32[rows].astype(np.float64), other[rows][0])
        blocked[rows], clear[rows] = b, c
    # Length of the refracted ray's path through its sphere (IOR 1.5), where it should hit: -2 (f, d_t).
    cos_i = -np.einsum("ij,ij->i", d64, n64)
    cos_t = np.sqrt(1.0 - (1.0 - cos_i ** 2) / 1.5 ** 2)
    refracted = d64 / 1.5 + (cos_i / 1.5 - cos_t)[:, None] * n64
    chord = -2.0 * np.einsum("ij,ij->i", p64 - center, _unit(refracted))
    records = np.zeros((len(chosen), 3, 4), dtype=np.float32)
    records[:, 0, :3], records[:, 1, :3], records[:, 2, :3] = origin[chosen], direction[chosen], sun32
    return {"records": records, "spheres": spheres.astype(np.float32), "on": on, "lit_side": lit_side,
            "blocked": blocked, "clear": clear, "chord": chord, "rho": np.linalg.norm((p64 - contact)[:, :2], axis=1) / scale}


def offsets_row(scale: float, elevation: float, seed: int) -> dict:
    """The counts of measure_offsets for one scale and sun elevation, every method."""
    s = offset_samples(scale, elevation, seed)
    methods = len(OFFSET_METHODS) + 1
    both = run_test_shader("stability_offsets.glsl", s["records"], 2 * methods,
                           {"u_spheres": s["spheres"], "u_control_offset": np.float32(2.5 * scale)},
                           "#define N_SCENE_SPHERES 2\n")
    gpu, inner = both[:, :methods], both[:, methods:, 0]
    if np.isnan(gpu).any():
        raise RuntimeError("the offsets shader left results unwritten (NaN poison survived)")
    same_hit = gpu[:, 0, 0] == s["on"]      # float32 and float64 agree on the sphere seen
    gate = (gpu[:, 0, 1] > 0.5) & same_hit
    lit = gate & s["lit_side"]
    contact = gate & s["blocked"]
    row = {"scale": scale, "sun_elevation_deg": elevation, "samples": int(same_hit.sum()),
           "lit_samples": int(lit.sum()), "contact_shadow_samples": int(contact.sum()),
           "lit_ground_samples": int((gate & s["clear"] & (s["on"] == 0)).sum())}
    for m, name in enumerate(OFFSET_METHODS + [CONTROL_METHOD]):
        self_blocked = gpu[:, m, 2] > 0.5
        other_blocked = gpu[:, m, 3] > 0.5
        row[name] = {"acne": int((lit & self_blocked).sum()),
                     "leaks": int((contact & ~self_blocked & ~other_blocked).sum()),
                     "false_shadow": int((gate & s["clear"] & other_blocked).sum()),
                     # the refracted ray hits its own entry (well short of the far side) or nothing
                     "refraction_self_hits": int((same_hit & (inner[:, m] >= 0)
                                                  & (inner[:, m] < 0.5 * s["chord"])).sum()),
                     "refraction_lost": int((same_hit & (inner[:, m] < 0)).sum())}
    return row


def measure_offsets(scales=SCALES, elevations=SUN_ELEVATIONS_DEG, seed: int = 6) -> dict:
    """Acne and leak counts per method, scale and sun elevation.

    acne: the tracer's gate says the point faces the sun (and float64 agrees), yet the shadow ray hits
    the sphere it starts on (a convex sphere never shadows its own lit side). leak: float64 says the
    ball surely blocks the sun (a ground point in its contact shadow), yet nothing blocks the shadow ray.
    false_shadow (reported, not required): float64 says surely clear, the shadow ray is blocked by the
    other sphere (an origin pushed into the ball near the contact). refraction_self_hits / _lost
    (reported): the refracted ray, started inside by the method, hits its own entry point (t under half
    the float64 path through the sphere) or finds no hit at all."""
    rows = [offsets_row(scale, elevation, seed * 1000 + si * 10 + ei)
            for si, scale in enumerate(scales) for ei, elevation in enumerate(elevations)]
    totals = {name: {kind: {f"{scale:g}": sum(r[name][kind] for r in rows if r["scale"] == scale)
                            for scale in scales} for kind in ("acne", "leaks", "false_shadow", "refraction_self_hits",
                                                "refraction_lost")}
              for name in OFFSET_METHODS + [CONTROL_METHOD]}
    return {"rows": rows, "totals_per_scale": totals, "scales": list(scales), "sun_elevations_deg": list(elevations),
            "methods": {
                "fixed_epsilon": "origin at o + t d, shadow hits accepted beyond t_min = 1e-4 scene units",
                "relative_epsilon": "origin at o + t d, t_min = 5e-4 * t_hit of the incoming ray (pbrt-v2)",
                "reprojection": "origin re-projected onto the sphere (c + r n), t_min = 0",
                "ulp_offset": "re-projected, then Ray Tracing Gems ch. 6: 256 ULPs per component along n "
                              "(1/65536 absolute where |p_i| < 1/32), t_min = 0",
                "error_bounded": "the tracer's offset_origin (shaders/geometry.glsl), t_min = 0",
                CONTROL_METHOD: "not a method: re-projected, pushed 2.5 s along n (checks that leaks are counted)"},
            "scene": f"ball of radius s on a ground sphere of radius {GROUND_RATIO:g} s, sun light; "
                     f"{BALL_SAMPLES} ball and {GROUND_SAMPLES} ground camera rays per scale and elevation",
            "seed": seed,
            "note": "Leaks are rare for closed spheres: the shadow test accepts either root beyond t_min, so a "
                    "ray that starts in the crease, or inside the ball, is still blocked by the ball's far "
                    "side; only a t_min longer than the whole chord (fixed epsilon at scale 1e-3) or an origin "
                    "pushed through the ball (the control) lets light through. The error-bounded offset "
                    "makes the lit side safe with a factor 4 to spare: a bound of 2 instead of 8 unit roundoffs "
                    "(times |centre| + radius) still gives zero acne here, 1 does not."}


def offsets_chart(result: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    markers = dict(zip(OFFSET_METHODS, "os^vD"))
    for ax, kind, title in ((axes[0], "acne", "Acne: lit points shadowed by their own sphere"),
                            (axes[1], "leaks", "Leaks: contact-shadow points that come out lit"),
                            (axes[2], "refraction_self_hits", "Refracted rays that hit their own entry")):
        for name in OFFSET_METHODS:
            counts = [result["totals_per_scale"][name][kind][f"{s:g}"] for s in result["scales"]]
            ax.plot(result["scales"], counts, "-" + markers[name], ms=4, label=name,
                    lw=2.5 if name == TRACER_OFFSET else 1.2)
        if kind == "leaks":  # the control shows what a leak count looks like when origins pass the ball
            counts = [result["totals_per_scale"][CONTROL_METHOD][kind][f"{s:g}"] for s in result["scales"]]
            ax.plot(result["scales"], counts, "--", color="grey", label="control: pushed through the ball")
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=1)
        ax.set_ylim(-0.3, 3e3)
        ax.set(xlabel="scene scale (ball radius)", title=title)
    lit = sum(r["lit_samples"] for r in result["rows"]) // len(result["scales"])
    shadow = sum(r["contact_shadow_samples"] for r in result["rows"]) // len(result["scales"])
    axes[0].set_ylabel(f"count per scale (~{lit} lit samples)")
    axes[1].set_ylabel(f"count per scale (~{shadow} contact-shadow samples)")
    axes[2].set_ylabel("count per scale (every sample refracts)")
    axes[1].legend(fontsize=8, loc="center right")
    fig.suptitle("Shadow-ray origins in float32 GLSL (llvmpipe), sun elevations "
                 + ", ".join(f"{e:g}" for e in result["sun_elevations_deg"]) + " deg pooled", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- ground spheres ------------------------------------------------------------------------------------

GROUND_RADII = [10.0 ** e for e in range(3, 10)]
GROUND_METHODS = {"table": "the ground in the sphere table: centre and radius in float32, the tracer's "
                           "robust intersection (shaders/geometry.glsl, intersect_sphere)",
                  "local_frame": "the ground as a large sphere, in the frame of its point nearest the scene "
                                 "(intersect_large_sphere, onto_large_sphere): what the tracer does"}
GROUND_SIZE = (160, 120)


def ground_scene(radius: float, width: int, height: int):
    """tests/scenes/ground_contact.json (a ball of radius 1 on the ground, a point light) with a ground
    of the given radius, its top still at z = 0."""
    from tracer import load_scene, with_settings

    scene, settings = load_scene(ROOT / "tests" / "scenes" / "ground_contact.json")
    scene.spheres.centers[0] = [0.0, 0.0, -radius]
    scene.spheres.radii[0] = radius
    return scene.validate(), with_settings(settings, width=width, height=height)


@contextmanager
def ground_method(method: str):
    """Render the block with `method`: "table" turns large spheres off."""
    from tracer import program

    ratio = program.LARGE_SPHERE_RATIO
    program.LARGE_SPHERE_RATIO = math.inf if method == "table" else ratio
    try:
        yield
    finally:
        program.LARGE_SPHERE_RATIO = ratio


def measure_ground(renderer, radii=GROUND_RADII, size=GROUND_SIZE, **overrides) -> dict:
    """Per ground radius and method: the relative error's median and max, the fraction of pixels over
    1e-3, and the error of the image's mean, against the float64 reference."""
    from tests.tracer.metrics import relative_error
    from tracer import with_settings
    from tracer.reference import render_reference

    rows = []
    for radius in radii:
        scene, settings = ground_scene(radius, *size)
        settings = with_settings(settings, **overrides)
        reference = render_reference(scene, settings).image
        row = {"radius": radius, "reference_mean": float(reference[..., :3].mean())}
        for method in GROUND_METHODS:
            with ground_method(method):
                image = renderer.render(scene, settings).image
            error = relative_error(image, reference)
            row[method] = {"median": float(np.median(error)), "over_1e-3": float((error > 1e-3).mean()),
                           "max": float(error.max()),
                           "mean_error": float(image[..., :3].mean() / row["reference_mean"] - 1.0)}
        rows.append(row)
    return {"rows": rows, "methods": GROUND_METHODS, "size": list(size), "device": renderer.device,
            "scene": "tests/scenes/ground_contact.json with the ground's radius swept, its top at z = 0",
            "metric": "per pixel, worst channel of |gpu - ref| / (|ref| + 0.01) (tests/tracer/test_render.py)"}


def ground_chart(result: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    radii = [row["radius"] for row in result["rows"]]
    for method, marker in zip(GROUND_METHODS, "os"):
        axes[0].plot(radii, [row[method]["over_1e-3"] for row in result["rows"]], "-" + marker, label=method)
        axes[1].plot(radii, [abs(row[method]["mean_error"]) + 1e-9 for row in result["rows"]], "-" + marker,
                     label=method)
    axes[0].axhline(0.01, color="grey", ls="--", lw=1, label="test bound (1%)")
    axes[0].set(xscale="log", xlabel="ground radius (ball radius 1)", ylabel="fraction of pixels, error > 1e-3",
                title="Pixels off the float64 reference")
    axes[1].set(xscale="log", yscale="log", xlabel="ground radius (ball radius 1)",
                ylabel="|mean / reference mean - 1| (+1e-9)", title="Error of the image's mean")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Ground spheres in float32 GLSL ({result['device']}), {result['size'][0]}x{result['size'][1]}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- make bench -------------------------------------------------------------------------------------------

def _device() -> str:
    ctx = _context()
    with ctx:
        return f"{ctx.info['GL_RENDERER']} ({ctx.info['GL_VERSION']})"


FUZZ_SURVEY_SEEDS = 300


def fuzz_survey(seeds: int = FUZZ_SURVEY_SEEDS) -> dict:
    """The fuzz test's random scenes (tests/tracer/test_fuzz.py) over many seeds: the numbers its bound
    was chosen from."""
    from tests.tracer.test_fuzz import FUZZ_BOUND, fuzz_errors
    from tracer import Renderer

    with Renderer("compute") as renderer:
        runs = [fuzz_errors(renderer, seed) for seed in range(seeds)]
        quantiles = {key: {f"p{q}": float(np.percentile([r[key] for r in runs], q)) for q in (50, 90, 99, 100)}
                     for key in ("median", "over_1e-2", "max", "coverage")}
        return {"seeds": seeds, "bound": FUZZ_BOUND, "all_finite": all(r["finite"] for r in runs),
                "within_bound": sum(r["median"] <= FUZZ_BOUND["median"] and r["over_1e-2"] <= FUZZ_BOUND["over_1e-2"]
                                    for r in runs),
                "quantiles_over_scenes": quantiles, "runs": runs,
                "metric": "per pixel, worst channel of |gpu - ref| / (|ref| + 0.01); per scene its median, "
                          "the fraction of pixels over 1e-2, and the max"}


def main() -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    device = _device()
    intersection = measure_intersection()
    intersection["summary"] = summarise_intersection(intersection)
    intersection["device"] = device
    (RESULTS / "stability_intersection.json").write_text(json.dumps(intersection, indent=1) + "\n")
    intersection_chart(intersection, RESULTS / "stability_intersection.png")
    print(f"{'method':10} {'d/r':>6} {'max rel err t':>14} {'err (radii)':>12} {'wrong across':>13} {'wrong silh.':>12}")
    for ratio in (1e6, 1e7):
        for name in INTERSECTION_METHODS:
            r = _row(intersection, name, ratio)
            print(f"{name:10} {ratio:6.0e} {r['max_relative_error_t']:14.2e} {r['max_error_t_in_radii']:12.3g} "
                  f"{100 * r['decision_error_rate_across']:12.1f}% {100 * r['decision_error_rate_silhouette']:11.1f}%")

    offsets = measure_offsets()
    offsets["device"] = device
    (RESULTS / "stability_offsets.json").write_text(json.dumps(offsets, indent=1) + "\n")
    offsets_chart(offsets, RESULTS / "stability_offsets.png")
    print(f"{'method':22} " + " ".join(f"{s:>8g}" for s in SCALES) + "   (acne / leaks per scale)")
    for name in OFFSET_METHODS + [CONTROL_METHOD]:
        totals = offsets["totals_per_scale"][name]
        print(f"{name:22} " + " ".join(f"{totals['acne'][f'{s:g}']:>4}/{totals['leaks'][f'{s:g}']:<3}"
                                       for s in SCALES))

    from tracer import Renderer

    with Renderer("compute") as renderer:
        ground = measure_ground(renderer)
    (RESULTS / "stability_ground.json").write_text(json.dumps(ground, indent=1) + "\n")
    ground_chart(ground, RESULTS / "stability_ground.png")
    print(f"{'ground radius':>13} " + " ".join(f"{m + ' >1e-3':>18} {'mean err':>9}" for m in GROUND_METHODS))
    for row in ground["rows"]:
        print(f"{row['radius']:13.0e} " + " ".join(f"{100 * row[m]['over_1e-3']:17.1f}% {row[m]['mean_error']:9.2e}"
                                                  for m in GROUND_METHODS))

    fuzz = fuzz_survey()
    fuzz["device"] = device
    (RESULTS / "fuzz.json").write_text(json.dumps(fuzz, indent=1) + "\n")
    q = fuzz["quantiles_over_scenes"]
    print(f"fuzz: {fuzz['seeds']} scenes, all finite: {fuzz['all_finite']}, within the bound: "
          f"{fuzz['within_bound']}; worst scene median {q['median']['p100']:.2e}, worst fraction over 1e-2 "
          f"{q['over_1e-2']['p100']:.3f}, worst pixel {q['max']['p100']:.3g}")
