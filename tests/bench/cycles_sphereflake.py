"""Benchmark (issue 5): the tracer against Cycles CPU on the sphereflake, level 4 (7,381 spheres), at equal
quality, both measured in this one process and run.

The scene is blend_scenes/sphereflake.blend: tracer.sphereflake(4) built as 7,381 geometry-nodes instances
of one smooth UV sphere (128 x 64), its three point lights, camera and background, and a Principled BSDF
(blend_scenes/build.py, FLAKE_MATERIAL_NOTE says how far it matches the tracer's own material).

* Tracer: the WHITTED_GL engine through bpy.ops.render.render (the add-on exports the evaluated scene to
  the tracer; its stats must say accel == "bvh"), the .blend's engine settings (4 samples, depth 5,
  GGX). Timed: the render operator's wall and CPU time (export included) and the tracer's own render_ms /
  cpu_ms (tracing and read-back), after a warm-up (shader compile, BVH build); medians of its runs, one
  before each Cycles render, so that load from other users of the machine falls on both alike.
* Cycles: CPU, light paths matched to Whitted transport: diffuse bounces 0, glossy (and transmission)
  bounces = max depth - 1 = 4 (the tracer's depth counts the camera ray), caustics off, no denoising, no
  adaptive sampling, fixed seed, threads AUTO (both renderers use the machine's 2 cores).
* Truth: Cycles at CONVERGED_SAMPLES of the same .blend and size, cached in
  results/cycles_sphereflake_converged.npz (delete it to re-render; it is not a timed measurement).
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

Writes results/cycles_sphereflake.json and .png (error against time, and the three images) and prints the
tables docs/benchmarks.md shows (tests/bench/report.py). Asserts no time.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from tests.bench import speed_vs_accuracy as sva

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
BLEND = ROOT / "blend_scenes" / "sphereflake.blend"
CACHE = RESULTS / "cycles_sphereflake_converged.npz"
SIZE = 256                       # square frame, as the SPD scene
CONVERGED_SAMPLES = 1024
CYCLES_SAMPLES = [1, 2, 4, 8, 16, 32, 64]
TRACER_SAMPLES = [1, 4, 16, 64]  # the sweep for the chart; 4 is the engine's setting in the .blend
REPEATS = 5                      # Cycles ladder repeats; the tracer runs once before each Cycles render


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


def measure() -> dict:
    bpy, bu = sva._blender()
    from addon import engine
    from tracer import Renderer
    from tracer.sphereflake import sphereflake

    load_before = os.getloadavg()
    bpy.ops.wm.open_mainfile(filepath=str(BLEND))
    scene = bpy.context.scene
    bu.set_resolution(scene, SIZE, SIZE)
    props = scene.whitted_gl
    engine_samples, max_depth = int(props.samples), int(props.max_depth)
    pixels = SIZE * SIZE

    def tracer_run(samples: int):
        scene.render.engine = "WHITTED_GL"
        props.samples = samples
        with engine.recorded_renders() as renders:
            image, wall, cpu = _timed(bpy, bu, scene)
        ((_, stats),) = renders
        if stats.get("accel") != "bvh" or stats.get("spheres") != 7381:
            raise RuntimeError(f"the engine did not render 7381 spheres with the BVH: {stats}")
        return image, wall, cpu, stats

    def cycles_run(samples: int):
        bu.use_cycles_whitted(scene, max_depth)
        scene.cycles.samples = samples
        return _timed(bpy, bu, scene)

    # ---- warm-up and the converged Cycles image (cached) -----------------------------------------------
    _, _, _, first_stats = tracer_run(engine_samples)         # shader compile, BVH build (then cached)
    if CACHE.exists() and np.load(CACHE)["image"].shape[:2] == (SIZE, SIZE):
        cached = np.load(CACHE)
        converged, converged_wall = cached["image"], float(cached["wall_s"])
    else:
        converged, converged_wall, _ = cycles_run(CONVERGED_SAMPLES)
        np.savez_compressed(CACHE, image=converged.astype(np.float32), wall_s=converged_wall,
                            samples=CONVERGED_SAMPLES, blender=bpy.app.version_string)
    cycles_run(1)                                              # Cycles' first render in this process

    # ---- the timed runs, interleaved (the machine is shared: load changes hit both alike) --------------
    tracer_runs = {n: [] for n in sorted(set(TRACER_SAMPLES) | {engine_samples})}
    cycles_runs = {n: [] for n in CYCLES_SAMPLES}
    tracer_images, cycles_images = {}, {}
    for samples in tracer_runs:                                # the sweep, once each (chart, error floor)
        if samples != engine_samples:
            image, wall, cpu, stats = tracer_run(samples)
            tracer_images[samples] = image
            tracer_runs[samples].append((wall, cpu, stats))
    for repeat in range(REPEATS):                              # the engine's setting before every Cycles run
        for samples in CYCLES_SAMPLES:
            image, wall, cpu, stats = tracer_run(engine_samples)
            tracer_images[engine_samples] = image
            tracer_runs[engine_samples].append((wall, cpu, stats))
            image, wall, cpu = cycles_run(samples)
            cycles_images[samples] = image
            cycles_runs[samples].append((wall, cpu))
    props.samples = engine_samples
    load_after = os.getloadavg()
    device = first_stats["device"]

    tracer_points = []
    for samples, runs in tracer_runs.items():
        stats = runs[0][2]
        render_s = statistics.median(r[2]["render_ms"] for r in runs) / 1e3
        tracer_points.append({
            "samples": samples, "op_wall_s": statistics.median(r[0] for r in runs),
            "op_cpu_s": statistics.median(r[1] for r in runs), "render_s": render_s,
            "render_cpu_s": statistics.median(r[2]["cpu_ms"] for r in runs) / 1e3,
            "export_s": statistics.median(r[2]["export_ms"] for r in runs) / 1e3,
            "rays": stats["rays"], "rays_per_s": stats["rays"] / render_s,
            "camera_samples_per_s": pixels * samples / render_s, "accel": stats["accel"],
            "bvh_nodes": stats.get("bvh_nodes"), "spheres": stats["spheres"], "path": stats["path"],
            "repeats": len(runs), "op_wall_s_runs": [r[0] for r in runs]})
    warm_up = {"compile_ms": first_stats.get("compile_ms"), "bvh_build_ms": first_stats.get("bvh_build_ms"),
               "export_ms": first_stats.get("export_ms")}

    cycles_points = []
    for samples, runs in cycles_runs.items():
        wall = statistics.median(r[0] for r in runs)
        cycles_points.append({"samples": samples, "op_wall_s": wall,
                              "op_cpu_s": statistics.median(r[1] for r in runs),
                              "error": sva.relative_mse(cycles_images[samples], converged),
                              "camera_samples_per_s": pixels * samples / wall, "repeats": len(runs),
                              "op_wall_s_runs": [r[0] for r in runs]})
    n = np.array(CYCLES_SAMPLES, dtype=np.float64)
    slope, setup = np.polyfit(n, [p["op_wall_s"] for p in cycles_points], 1)
    cpu_slope, cpu_setup = np.polyfit(n, [p["op_cpu_s"] for p in cycles_points], 1)

    # The CLI's own sphereflake(4) (the tracer's material, Phong, 512x512, depth 5): the tracer alone.
    flake, flake_settings = sphereflake(4)
    with Renderer() as renderer:
        renderer.render(flake, flake_settings)
        direct = [renderer.render(flake, flake_settings).stats for _ in range(REPEATS)]
    direct_render_s = statistics.median(s["render_ms"] for s in direct) / 1e3
    tracer_direct = {"width": flake_settings.width, "height": flake_settings.height, "spp": flake_settings.spp,
                     "max_depth": flake_settings.max_depth, "specular": flake_settings.specular,
                     "render_s": direct_render_s,
                     "render_cpu_s": statistics.median(s["cpu_ms"] for s in direct) / 1e3,
                     "rays": direct[0]["rays"], "rays_per_s": direct[0]["rays"] / direct_render_s,
                     "accel": direct[0]["accel"]}

    # ---- equal quality -----------------------------------------------------------------------------
    for p in tracer_points:
        p["error"] = sva.relative_mse(tracer_images[p["samples"]], converged)
    at_engine = next(p for p in tracer_points if p["samples"] == engine_samples)
    errors = [p["error"] for p in cycles_points]
    equal_n = _crossing(at_engine["error"], CYCLES_SAMPLES, errors)
    result = {
        "note": __doc__, "blender": bpy.app.version_string, "device": device, "machine": platform.processor()
        or platform.machine(), "cpu_count": os.cpu_count(), "load_avg_before": load_before,
        "load_avg_after": load_after, "size": [SIZE, SIZE], "pixels": pixels, "spheres": at_engine["spheres"],
        "engine_settings": {"samples": engine_samples, "max_depth": max_depth, "specular": props.specular_model,
                            "shadow_samples": int(props.shadow_samples),
                            "min_contribution": float(props.min_contribution)},
        "cycles_settings": {"device": "CPU", "diffuse_bounces": 0, "glossy_bounces": max_depth - 1,
                            "transmission_bounces": max_depth - 1, "max_bounces": max_depth - 1,
                            "caustics": False, "denoising": False, "adaptive_sampling": False,
                            "threads": scene.render.threads},
        "converged": {"samples": CONVERGED_SAMPLES, "wall_s": converged_wall, "cache": CACHE.name},
        "tracer": tracer_points, "tracer_warm_up": warm_up, "tracer_direct_sphereflake4": tracer_direct, "cycles": cycles_points,
        "cycles_fit": {"setup_wall_s": float(setup), "per_sample_wall_s": float(slope),
                       "setup_cpu_s": float(cpu_setup), "per_sample_cpu_s": float(cpu_slope),
                       "sampling_camera_samples_per_s": pixels / float(slope),
                       "sampling_camera_samples_per_cpu_s": pixels / float(cpu_slope)},
        "tracer_error_floor_64spp": next(p["error"] for p in tracer_points if p["samples"] == 64),
        "equal_quality": {"definition": "Cycles samples whose relative MSE against converged Cycles "
                          f"({CONVERGED_SAMPLES} spp) equals the tracer's at its engine settings "
                          f"({engine_samples} spp), log-log interpolation", "tracer_error": at_engine["error"]},
    }
    eq = result["equal_quality"]
    if equal_n is None:
        eq["cycles_samples"] = None
        eq["note"] = ("no crossing: the tracer's error is outside Cycles' ladder "
                      f"({errors[0]:.3g} at 1 spp .. {errors[-1]:.3g} at {CYCLES_SAMPLES[-1]} spp)")
    else:
        walls = [p["op_wall_s"] for p in cycles_points]
        cpus = [p["op_cpu_s"] for p in cycles_points]
        c_wall, c_cpu = _log_interp(equal_n, CYCLES_SAMPLES, walls), _log_interp(equal_n, CYCLES_SAMPLES, cpus)
        c_sampling = equal_n * float(slope)
        eq.update({
            "cycles_samples": equal_n, "cycles_op_wall_s": c_wall, "cycles_op_cpu_s": c_cpu,
            "cycles_sampling_wall_s": c_sampling,
            "speedup_op_wall": c_wall / at_engine["op_wall_s"], "speedup_op_cpu": c_cpu / at_engine["op_cpu_s"],
            "speedup_sampling_vs_tracer_render": c_sampling / at_engine["render_s"],
            "cycles_sampling_cpu_s": equal_n * float(cpu_slope),
            "speedup_sampling_cpu_vs_tracer_render_cpu": equal_n * float(cpu_slope) / at_engine["render_cpu_s"],
            "speedup_op_wall_vs_tracer_render": c_wall / at_engine["render_s"]})
    # Every tracer point at equal quality (operator wall time): where the tracer stops being the faster.
    walls = [p["op_wall_s"] for p in cycles_points]
    for p in tracer_points:
        n_eq = _crossing(p["error"], CYCLES_SAMPLES, errors)
        p["equal_quality_cycles_samples"] = n_eq
        p["equal_quality_speedup_op_wall"] = (_log_interp(n_eq, CYCLES_SAMPLES, walls) / p["op_wall_s"]
                                              if n_eq else None)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "cycles_sphereflake.json").write_text(json.dumps(result, indent=1) + "\n")
    chart(result, tracer_images[engine_samples], cycles_images, converged, RESULTS / "cycles_sphereflake.png")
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
           title=f"sphereflake 4 ({result['spheres']} spheres), {result['size'][0]}x{result['size'][1]}")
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


def main() -> None:
    from tests.bench import report

    measure()
    print(report.flake())
    print(report.flake_sweep())


if __name__ == "__main__":
    main()
