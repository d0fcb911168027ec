"""Benchmark (issues 5 and 23): the tracer against Cycles CPU on the sphereflake, level 4 (7,381 spheres) or
level 6 (597,871), at equal quality, both measured in this one process and run.

    python -m tests.bench cycles_sphereflake        # level 4: results/cycles_sphereflake.json, .png
    python -m tests.bench cycles_sphereflake_6      # level 6: results/cycles_sphereflake_6.json, .png
    python -m tests.bench.cycles_sphereflake --level 6

The scene is tracer.sphereflake(level) built by blend_scenes/build.py (build(sphereflake_spec(level))) as
geometry-nodes instances of one smooth UV sphere (128 x 64), its three point lights, camera and background,
and a Principled BSDF (FLAKE_MATERIAL_NOTE says how far it matches the tracer's own material). Level 4 is the
committed blend_scenes/sphereflake.blend; level 6 is built into a temporary file and opened (no 600k-instance
.blend is committed).

* Tracer: the WHITTED_GL engine through bpy.ops.render.render (the add-on exports the evaluated scene to
  the tracer; its stats must say accel == "bvh"), the .blend's engine settings (4 samples, depth 5,
  GGX). Timed: the render operator's wall and CPU time (export included) and the tracer's own render_ms /
  cpu_ms (tracing and read-back), after a warm-up (shader compile, BVH build); medians of its runs, one
  before each Cycles render, so that load from other users of the machine falls on both alike.
* Cycles: CPU, light paths matched to Whitted transport: diffuse bounces 0, glossy (and transmission)
  bounces = max depth - 1 = 4 (the tracer's depth counts the camera ray), caustics off, no denoising, no
  adaptive sampling, fixed seed, threads AUTO (both renderers use the machine's 2 cores).
* Truth: Cycles at CONVERGED_SAMPLES of the same .blend and size, cached in
  results/cycles_sphereflake[_6]_converged.npz (delete it to re-render; it is not a timed measurement).
* Error: relative MSE, mean over pixels and RGB of (x - ref)^2 / (ref^2 + 0.01), linear radiance (as in
  speed_vs_accuracy).
* Equal quality: the Cycles sample count whose error against the converged Cycles image equals the
  tracer's error (at its engine settings) against the same image, interpolated log-log along the Cycles
  ladder; Cycles' time at equal quality is interpolated the same way. The tracer's error includes its
  bias (Whitted transport and the material mapping against Cycles' path tracing of the Principled BSDF),
  which no sample count removes: the tracer's error at 64 samples is reported as its floor.
* Rays/s: the tracer counts every ray it traces (camera, shadow, reflected, refracted): stats rays_per_s.
  Cycles reports no ray count: its rate here is camera samples x pixels / time (camera paths per second;
  each path also traces its bounces and light samples). For a like-for-like figure the tracer's camera
  samples x pixels / time is given too. Cycles' time per frame is split by a least-squares line over the
  ladder, time = setup + N x per-sample time (setup: scene sync, BVH build); "sampling" rates use the slope.
* Speed-up = Cycles' time at equal quality / the tracer's time (operator wall, CPU, and tracing only).
  The machine is shared: CPU time (this process's, all threads) is the figure least moved by others' load.

* Level 6 (trial on the 2-core machine, 256x256): the operator takes about 11 s a render, 10 s of it the
  add-on's export of the 597,871 instances, and a Cycles render about 6 s of scene sync plus 0.07 s a
  sample (1024 samples: 80 s). Both levels share CONVERGED_SAMPLES and the ladder: at level 6 Cycles'
  256 samples are 7e-4 from the truth, an eighth of the tracer's error, and every tracer point's error
  crosses the 1 .. 64 ladder. A repeat of the ladder costs about 2.3 min there, so REPEATS is 3 (about
  10 minutes in all; the renders' times are dominated by export and sync, which vary little).

Writes results/cycles_sphereflake[_6].json and .png (error against time, and the three images) and prints
the tables docs/benchmarks.md shows (tests/bench/report.py). Asserts no time.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from blend_scenes import build
from tests.bench import report, speed_vs_accuracy as sva

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
BLEND = ROOT / "blend_scenes" / "sphereflake.blend"   # level build.FLAKE_LEVEL; other levels are built
SIZE = 256                       # square frame, as the SPD scene
CONVERGED_SAMPLES = 1024
CYCLES_SAMPLES = [1, 2, 4, 8, 16, 32, 64]
TRACER_SAMPLES = [1, 4, 16, 64]  # the sweep for the chart; 4 is the engine's setting in the .blend
# Cycles ladder repeats by level (the tracer runs once before each Cycles render): level 6 fits ~20 minutes.
REPEATS = {4: 5, 6: 3}


def _timed(bpy, bu, scene) -> tuple[np.ndarray, float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return bu.read_render_result(scene), wall, cpu


def _crossing(value: float, xs: list[float], ys: list[float]) -> float | None:
    """x where the decreasing curve ys(xs) reaches `value`, interpolated log-log (None outside it)."""
    for (x0, y0), (x1, y1) in zip(zip(xs, ys), zip(xs[1:], ys[1:])):
        if y0 >= value >= y1 and y0 > y1:
            f = (np.log(value) - np.log(y0)) / (np.log(y1) - np.log(y0))
            return float(np.exp(np.log(x0) + f * (np.log(x1) - np.log(x0))))
    return None


def _log_interp(x: float, xs: list[float], ys: list[float]) -> float:
    return float(np.exp(np.interp(np.log(x), np.log(xs), np.log(ys))))


class FlakeRenders:
    """Renders of the open sphereflake.blend: the WHITTED_GL engine (checked to use the BVH on every sphere)
    and Cycles with light paths matched to Whitted transport, each with its wall and CPU time."""

    def __init__(self, bpy, bu, scene, spheres: int):
        from addon import engine
        self.bpy, self.bu, self.scene, self.engine, self.spheres = bpy, bu, scene, engine, spheres
        self.props = scene.whitted_gl
        self.max_depth = int(self.props.max_depth)

    def tracer(self, samples: int):
        self.scene.render.engine = "WHITTED_GL"
        self.props.samples = samples
        with self.engine.recorded_renders() as renders:
            image, wall, cpu = _timed(self.bpy, self.bu, self.scene)
        ((_, stats),) = renders
        if stats.get("accel") != "bvh" or stats.get("spheres") != self.spheres:
            raise RuntimeError(f"the engine did not render {self.spheres} spheres with the BVH: {stats}")
        return image, wall, cpu, stats

    def cycles(self, samples: int):
        self.bu.use_cycles_whitted(self.scene, self.max_depth)
        self.scene.cycles.samples = samples
        return _timed(self.bpy, self.bu, self.scene)


@contextlib.contextmanager
def opened_flake(bpy, level: int):
    """The level's sphereflake open in bpy (the committed .blend, or build.py's build of it in a temporary
    file, kept while it is open); yields its sphere count."""
    spec = build.sphereflake_spec(level)
    with tempfile.TemporaryDirectory() as folder:
        path = BLEND
        if level != build.FLAKE_LEVEL:
            path = Path(folder) / f"sphereflake_{level}.blend"
            build.build(spec, path)
        bpy.ops.wm.open_mainfile(filepath=str(path))
        yield len(spec["spheres"])


def converged_image(renders: FlakeRenders, cache: Path) -> tuple[np.ndarray, float]:
    """Cycles at CONVERGED_SAMPLES and its wall time, from the cache when it holds this size."""
    if cache.exists() and np.load(cache)["image"].shape[:2] == (SIZE, SIZE):
        cached = np.load(cache)
        return cached["image"], float(cached["wall_s"])
    converged, converged_wall, _ = renders.cycles(CONVERGED_SAMPLES)
    np.savez_compressed(cache, image=converged.astype(np.float32), wall_s=converged_wall,
                        samples=CONVERGED_SAMPLES, blender=renders.bpy.app.version_string)
    return converged, converged_wall


def timed_runs(renders: FlakeRenders, engine_samples: int, repeats: int) -> tuple[dict, dict, dict, dict]:
    """The timed runs, interleaved (the machine is shared: load changes hit both alike): the tracer's and
    Cycles' runs by sample count, and the last image of each."""
    tracer_runs = {n: [] for n in sorted(set(TRACER_SAMPLES) | {engine_samples})}
    cycles_runs = {n: [] for n in CYCLES_SAMPLES}
    tracer_images, cycles_images = {}, {}
    for samples in tracer_runs:                                # the sweep, once each (chart, error floor)
        if samples != engine_samples:
            image, wall, cpu, stats = renders.tracer(samples)
            tracer_images[samples] = image
            tracer_runs[samples].append((wall, cpu, stats))
    for repeat in range(repeats):                              # the engine's setting before every Cycles run
        for samples in CYCLES_SAMPLES:
            image, wall, cpu, stats = renders.tracer(engine_samples)
            tracer_images[engine_samples] = image
            tracer_runs[engine_samples].append((wall, cpu, stats))
            image, wall, cpu = renders.cycles(samples)
            cycles_images[samples] = image
            cycles_runs[samples].append((wall, cpu))
    return tracer_runs, cycles_runs, tracer_images, cycles_images


def tracer_points_of(tracer_runs: dict, pixels: int) -> list[dict]:
    points = []
    for samples, runs in tracer_runs.items():
        stats = runs[0][2]
        render_s = statistics.median(r[2]["render_ms"] for r in runs) / 1e3
        points.append({
            "samples": samples, "op_wall_s": statistics.median(r[0] for r in runs),
            "op_cpu_s": statistics.median(r[1] for r in runs), "render_s": render_s,
            "render_cpu_s": statistics.median(r[2]["cpu_ms"] for r in runs) / 1e3,
            "export_s": statistics.median(r[2]["export_ms"] for r in runs) / 1e3,
            "rays": stats["rays"], "rays_per_s": stats["rays"] / render_s,
            "camera_samples_per_s": pixels * samples / render_s, "accel": stats["accel"],
            "bvh_nodes": stats.get("bvh_nodes"), "spheres": stats["spheres"], "path": stats["path"],
            "repeats": len(runs), "op_wall_s_runs": [r[0] for r in runs]})
    return points


def cycles_points_of(cycles_runs: dict, cycles_images: dict, converged: np.ndarray, pixels: int) -> list[dict]:
    points = []
    for samples, runs in cycles_runs.items():
        wall = statistics.median(r[0] for r in runs)
        points.append({"samples": samples, "op_wall_s": wall,
                       "op_cpu_s": statistics.median(r[1] for r in runs),
                       "error": sva.relative_mse(cycles_images[samples], converged),
                       "camera_samples_per_s": pixels * samples / wall, "repeats": len(runs),
                       "op_wall_s_runs": [r[0] for r in runs]})
    return points


def cycles_fit(cycles_points: list[dict], pixels: int) -> dict:
    """Cycles' time per frame as setup + N x per-sample time, least squares over the ladder."""
    n = np.array(CYCLES_SAMPLES, dtype=np.float64)
    slope, setup = np.polyfit(n, [p["op_wall_s"] for p in cycles_points], 1)
    cpu_slope, cpu_setup = np.polyfit(n, [p["op_cpu_s"] for p in cycles_points], 1)
    return {"setup_wall_s": float(setup), "per_sample_wall_s": float(slope),
            "setup_cpu_s": float(cpu_setup), "per_sample_cpu_s": float(cpu_slope),
            "sampling_camera_samples_per_s": pixels / float(slope),
            "sampling_camera_samples_per_cpu_s": pixels / float(cpu_slope)}


def tracer_direct(level: int, repeats: int) -> dict:
    """The CLI's own sphereflake(level) (the tracer's material, Phong, 512x512, depth 5): the tracer alone."""
    from tracer import Renderer
    from tracer.sphereflake import sphereflake
    flake, flake_settings = sphereflake(level)
    with Renderer() as renderer:
        renderer.render(flake, flake_settings)
        direct = [renderer.render(flake, flake_settings).stats for _ in range(repeats)]
    direct_render_s = statistics.median(s["render_ms"] for s in direct) / 1e3
    return {"width": flake_settings.width, "height": flake_settings.height, "spp": flake_settings.spp,
            "max_depth": flake_settings.max_depth, "specular": flake_settings.specular,
            "render_s": direct_render_s,
            "render_cpu_s": statistics.median(s["cpu_ms"] for s in direct) / 1e3,
            "rays": direct[0]["rays"], "rays_per_s": direct[0]["rays"] / direct_render_s,
            "accel": direct[0]["accel"]}


def equal_quality(at_engine: dict, cycles_points: list[dict], engine_samples: int, fit: dict) -> dict:
    """The Cycles samples (and times) at the tracer's error at its engine settings, and the speed-ups."""
    errors = [p["error"] for p in cycles_points]
    eq = {"definition": "Cycles samples whose relative MSE against converged Cycles "
          f"({CONVERGED_SAMPLES} spp) equals the tracer's at its engine settings "
          f"({engine_samples} spp), log-log interpolation", "tracer_error": at_engine["error"]}
    equal_n = _crossing(at_engine["error"], CYCLES_SAMPLES, errors)
    if equal_n is None:
        eq["cycles_samples"] = None
        eq["note"] = ("no crossing: the tracer's error is outside Cycles' ladder "
                      f"({errors[0]:.3g} at 1 spp .. {errors[-1]:.3g} at {CYCLES_SAMPLES[-1]} spp)")
        return eq
    walls = [p["op_wall_s"] for p in cycles_points]
    cpus = [p["op_cpu_s"] for p in cycles_points]
    c_wall, c_cpu = _log_interp(equal_n, CYCLES_SAMPLES, walls), _log_interp(equal_n, CYCLES_SAMPLES, cpus)
    c_sampling = equal_n * fit["per_sample_wall_s"]
    c_sampling_cpu = equal_n * fit["per_sample_cpu_s"]
    eq.update({
        "cycles_samples": equal_n, "cycles_op_wall_s": c_wall, "cycles_op_cpu_s": c_cpu,
        "cycles_sampling_wall_s": c_sampling,
        "speedup_op_wall": c_wall / at_engine["op_wall_s"], "speedup_op_cpu": c_cpu / at_engine["op_cpu_s"],
        "speedup_sampling_vs_tracer_render": c_sampling / at_engine["render_s"],
        "cycles_sampling_cpu_s": c_sampling_cpu,
        "speedup_sampling_cpu_vs_tracer_render_cpu": c_sampling_cpu / at_engine["render_cpu_s"],
        "speedup_op_wall_vs_tracer_render": c_wall / at_engine["render_s"]})
    return eq


def add_equal_quality(tracer_points: list[dict], cycles_points: list[dict]) -> None:
    """Every tracer point at equal quality (operator wall time): where the tracer stops being the faster."""
    errors = [p["error"] for p in cycles_points]
    walls = [p["op_wall_s"] for p in cycles_points]
    for p in tracer_points:
        n_eq = _crossing(p["error"], CYCLES_SAMPLES, errors)
        p["equal_quality_cycles_samples"] = n_eq
        p["equal_quality_speedup_op_wall"] = (_log_interp(n_eq, CYCLES_SAMPLES, walls) / p["op_wall_s"]
                                              if n_eq else None)


def settings_record(props, engine_samples: int, max_depth: int, threads: int) -> dict:
    """The engine's settings and Cycles' matched ones."""
    return {"engine_settings": {"samples": engine_samples, "max_depth": max_depth, "specular": props.specular_model,
                                "shadow_samples": int(props.shadow_samples),
                                "min_contribution": float(props.min_contribution)},
            "cycles_settings": {"device": "CPU", "diffuse_bounces": 0, "glossy_bounces": max_depth - 1,
                                "transmission_bounces": max_depth - 1, "max_bounces": max_depth - 1,
                                "caustics": False, "denoising": False, "adaptive_sampling": False,
                                "threads": threads}}


def measure(level: int) -> dict:
    bpy, bu = sva._blender()
    name, repeats = report.FLAKE_RESULTS[level], REPEATS[level]
    cache = RESULTS / f"{name}_converged.npz"
    load_before = os.getloadavg()
    with opened_flake(bpy, level) as spheres:
        scene = bpy.context.scene
        bu.set_resolution(scene, SIZE, SIZE)
        renders = FlakeRenders(bpy, bu, scene, spheres)
        engine_samples, max_depth, pixels = int(renders.props.samples), renders.max_depth, SIZE * SIZE
        _, _, _, first_stats = renders.tracer(engine_samples)     # shader compile, BVH build (then cached)
        converged, converged_wall = converged_image(renders, cache)
        renders.cycles(1)                                          # Cycles' first render in this process
        tracer_runs, cycles_runs, tracer_images, cycles_images = timed_runs(renders, engine_samples, repeats)
        renders.props.samples = engine_samples
    load_after = os.getloadavg()
    tracer_points = tracer_points_of(tracer_runs, pixels)
    warm_up = {"compile_ms": first_stats.get("compile_ms"), "bvh_build_ms": first_stats.get("bvh_build_ms"),
               "export_ms": first_stats.get("export_ms")}
    cycles_points = cycles_points_of(cycles_runs, cycles_images, converged, pixels)
    fit = cycles_fit(cycles_points, pixels)
    direct = tracer_direct(level, repeats)
    for p in tracer_points:
        p["error"] = sva.relative_mse(tracer_images[p["samples"]], converged)
    at_engine = next(p for p in tracer_points if p["samples"] == engine_samples)
    result = {
        "note": __doc__, "level": level, "blender": bpy.app.version_string, "device": first_stats["device"],
        "machine": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
        "load_avg_before": load_before, "load_avg_after": load_after, "size": [SIZE, SIZE], "pixels": pixels,
        "spheres": at_engine["spheres"], **settings_record(renders.props, engine_samples, max_depth, scene.render.threads),
        "converged": {"samples": CONVERGED_SAMPLES, "wall_s": converged_wall, "cache": cache.name},
        "tracer": tracer_points, "tracer_warm_up": warm_up, f"tracer_direct_sphereflake{level}": direct,
        "cycles": cycles_points, "cycles_fit": fit,
        "tracer_error_floor_64spp": next(p["error"] for p in tracer_points if p["samples"] == 64),
        "equal_quality": equal_quality(at_engine, cycles_points, engine_samples, fit),
    }
    add_equal_quality(tracer_points, cycles_points)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{name}.json").write_text(json.dumps(result, indent=1) + "\n")
    chart(result, tracer_images[engine_samples], cycles_images, converged, RESULTS / f"{name}.png")
    return result


def _srgb(image: np.ndarray) -> np.ndarray:
    x = np.clip(np.asarray(image, dtype=np.float64)[..., :3], 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def chart(result: dict, tracer_image, cycles_images: dict, converged, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eq = result["equal_quality"]
    near = min(cycles_images, key=lambda n: abs(np.log(n) - np.log(eq["cycles_samples"] or 1)))
    fig = plt.figure(figsize=(13, 4.2))
    ax = fig.add_subplot(1, 4, 1)
    cyc, tr = result["cycles"], result["tracer"]
    ax.loglog([p["op_wall_s"] for p in cyc], [p["error"] for p in cyc], "-o", color="tab:red", ms=3,
              label="Cycles CPU (spp)")
    for p in cyc:
        ax.annotate(str(p["samples"]), (p["op_wall_s"], p["error"]), fontsize=7, color="tab:red")
    ax.loglog([p["op_wall_s"] for p in tr], [p["error"] for p in tr], "-s", color="tab:blue", ms=3,
              label="tracer, WHITTED_GL (spp)")
    for p in tr:
        ax.annotate(str(p["samples"]), (p["op_wall_s"], p["error"]), fontsize=7, color="tab:blue")
    ax.axhline(eq["tracer_error"], color="grey", ls=":", lw=0.8)
    if eq.get("cycles_samples"):
        ax.scatter([eq["cycles_op_wall_s"]], [eq["tracer_error"]], marker="*", s=80, color="black", zorder=4,
                   label=f"equal quality: Cycles {eq['cycles_samples']:.1f} spp")
    ax.set(xlabel="wall time per frame, render operator (s)",
           ylabel=f"relative MSE vs Cycles {result['converged']['samples']} spp",
           title=f"sphereflake {result['level']} ({result['spheres']:,} spheres), "
                 f"{result['size'][0]}x{result['size'][1]}")
    ax.legend(fontsize=7)
    panels = [(tracer_image, f"tracer {result['engine_settings']['samples']} spp"),
              (cycles_images[near], f"Cycles {near} spp"),
              (converged, f"Cycles {result['converged']['samples']} spp (truth)")]
    for i, (image, title) in enumerate(panels):
        axi = fig.add_subplot(1, 4, i + 2)
        axi.imshow(_srgb(image), interpolation="nearest")
        axi.set_title(title, fontsize=9)
        axi.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, choices=sorted(REPEATS), default=build.FLAKE_LEVEL,
                        help="the sphereflake's level (default: %(default)s, the committed .blend)")
    level = parser.parse_args(argv or []).level
    measure(level)
    print(report.flake(level))
    print(report.flake_sweep(level))


if __name__ == "__main__":
    main(sys.argv[1:])
