"""Benchmark (issue 4, speed against accuracy; a first measurement, not the full study): time per frame
against error for the tracer's settings and for Cycles' sample counts, on three committed .blend scenes.

Everything runs in this process: bpy loads the scene, Cycles renders it on the CPU with light paths
matched to Whitted transport (no diffuse bounces, glossy and transmission bounces = max depth - 1,
caustics off, no denoising, no adaptive sampling), and the add-on's export gives the tracer the same
scene. Renders are small (160 px wide) because the machine is shared.

* Physical truth: Cycles at CONVERGED_SAMPLES, rendered once and cached in
  tests/bench/results/speed_vs_accuracy_<scene>_cycles.npz (delete it to re-render).
* Model truth: the float64 reference (tracer.reference) at MODEL_TRUTH: depth 12 and no threshold, but
  only 16 samples per pixel (float64 numpy is slow), with the tracer's own sample positions: the
  16-spp tracer point shares its samples and shows only the float32 and depth part, and points of more
  samples carry the truth's own noise.
* Points: Cycles at 1..1024 samples; the tracer swept one setting at a time from the engine's defaults
  (max depth, min contribution, samples per pixel, shadow samples, specular model).
* Error: relative MSE, mean over pixels and RGB of (x - ref)^2 / (ref^2 + 0.01), on linear radiance.
  FLIP (NVIDIA's flip-evaluator) is not installed here and is not computed.
* Time: wall and CPU seconds (llvmpipe's and Cycles' threads run in this process); the tracer's is
  its render_ms (tracing and read-back, compile excluded), Cycles' the render operator's call.

* Error budget of the engine defaults against Cycles: the worst pixels' share, and the error without
  highlights on smooth surfaces (see measure_scene), at the default and at 64 samples.

Writes speed_vs_accuracy.png and speed_vs_accuracy.json. Not done (see the JSON's "not_done"): FLIP,
a converged model truth, the causes of the remaining bias, and choosing the engine defaults on the front.
"""

from __future__ import annotations

import copy
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
SCENES = {"whitted": "whitted.blend", "lights": "lights.blend", "instances": "instances.blend"}
WIDTH = 160
CONVERGED_SAMPLES = 4096
CYCLES_SAMPLES = [1, 2, 4, 8, 16, 32, 64, 128, 256, 1024]
MODEL_TRUTH = dict(spp=16, shadow_samples=16, max_depth=12, min_contribution=0.0)
SWEEPS = {"max_depth": [1, 2, 3, 5, 8, 12], "min_contribution": [0.0, 0.001, 0.01, 0.1],
          "spp": [1, 2, 4, 16, 64], "shadow_samples": [1, 4, 16, 64], "specular": ["phong", "ggx"]}
TRACER_REPEATS = 3
SMOOTH = 0.05  # roughness below which the error budget drops the specular lobe (see measure_scene)


def relative_mse(image: np.ndarray, reference: np.ndarray) -> float:
    a = np.asarray(image, dtype=np.float64)[..., :3]
    b = np.asarray(reference, dtype=np.float64)[..., :3]
    return float(np.mean((a - b) ** 2 / (b * b + 0.01)))


def _blender():
    sys.path.insert(0, str(ROOT / "tests" / "addon"))
    import bpy

    import blender_util
    from addon import register
    if not hasattr(bpy.types.Scene, "whitted_gl"):
        register()
    return bpy, blender_util


def _open(bpy, bu, name: str):
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "blend_scenes" / SCENES[name]))
    scene = bpy.context.scene
    height = round(WIDTH * scene.render.resolution_y / scene.render.resolution_x)
    bu.set_resolution(scene, WIDTH, height)
    return scene


def _cycles_setup(scene, max_depth: int) -> None:
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = c.glossy_bounces = c.transmission_bounces = max_depth - 1
    c.diffuse_bounces = 0
    c.transparent_max_bounces = 0
    c.caustics_reflective = c.caustics_refractive = False
    c.seed = 1
    scene.render.threads_mode = "AUTO"


def _cycles(bpy, bu, scene, samples: int) -> tuple[np.ndarray, float, float]:
    scene.cycles.samples = samples
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return bu.read_render_result(scene), wall, cpu


def _pareto(points: list[dict], key: str) -> list[int]:
    """Indices of the points no other point beats in both time and error (by `key`)."""
    order = sorted(range(len(points)), key=lambda i: (points[i]["wall_s"], points[i][key]))
    front, best = [], np.inf
    for i in order:
        if points[i][key] < best:
            front.append(i)
            best = points[i][key]
    return front


def _cycles_time_for(error: float, curve: list[dict]) -> float | None:
    """Cycles' wall time to reach `error`, interpolated log-log along its curve (None if out of range)."""
    for a, b in zip(curve, curve[1:]):
        if a["error"] >= error >= b["error"]:
            f = (np.log(error) - np.log(a["error"])) / (np.log(b["error"]) - np.log(a["error"]))
            return float(np.exp(np.log(a["wall_s"]) + f * (np.log(b["wall_s"]) - np.log(a["wall_s"]))))
    return None


def measure_scene(name: str, bpy, bu) -> dict:
    from addon import export
    from tracer import Renderer, with_settings
    from tracer.reference import render_reference

    scene = _open(bpy, bu, name)
    exported = export.export_scene(bpy.context.evaluated_depsgraph_get())
    defaults = exported.settings
    _cycles_setup(scene, defaults.max_depth)

    cache = RESULTS / f"speed_vs_accuracy_{name}_cycles.npz"
    if cache.exists() and np.load(cache)["image"].shape[1] == WIDTH:
        cached = np.load(cache)
        converged, converged_wall = cached["image"], float(cached["wall_s"])
    else:
        converged, converged_wall, _ = _cycles(bpy, bu, scene, CONVERGED_SAMPLES)
        np.savez_compressed(cache, image=converged.astype(np.float32), wall_s=converged_wall,
                            samples=CONVERGED_SAMPLES, blender=bpy.app.version_string)

    renderer = Renderer()
    start = time.perf_counter()
    model_truth = render_reference(exported.scene, with_settings(defaults, **MODEL_TRUTH)).image
    model_truth_s = time.perf_counter() - start

    settings_list = [("defaults", None, defaults)]
    for field, values in SWEEPS.items():
        for value in values:
            if getattr(defaults, field) != value:
                settings_list.append((field, value, with_settings(defaults, **{field: value})))
    images, runs = {}, {i: [] for i in range(len(settings_list))}
    for i, (_, _, settings) in enumerate(settings_list):  # compile outside the timed runs
        images[i] = renderer.render(exported.scene, settings).image
    for _ in range(TRACER_REPEATS):                         # interleaved: load hits every setting alike
        for i, (_, _, settings) in enumerate(settings_list):
            runs[i].append(renderer.render(exported.scene, settings).stats)
    tracer_points = []
    for i, (field, value, settings) in enumerate(settings_list):
        tracer_points.append({
            "sweep": field, "value": value, "wall_s": statistics.median(s["render_ms"] for s in runs[i]) / 1e3,
            "cpu_s": statistics.median(s["cpu_ms"] for s in runs[i]) / 1e3, "rays": runs[i][0]["rays"],
            "error": relative_mse(images[i], converged), "error_model": relative_mse(images[i], model_truth)})

    cycles_points = []
    for samples in CYCLES_SAMPLES:
        image, wall, cpu = _cycles(bpy, bu, scene, samples)
        cycles_points.append({"samples": samples, "wall_s": wall, "cpu_s": cpu, "error": relative_mse(image, converged)})

    front = _pareto(tracer_points, "error")
    default = tracer_points[0]
    # Where the defaults' error comes from: its worst pixels' share, and the worst pixel itself.
    per_pixel = ((images[0][..., :3] - converged[..., :3]) ** 2 / (converged[..., :3] ** 2 + 0.01)).mean(axis=2)
    ranked = np.sort(per_pixel.ravel())[::-1]
    worst_y, worst_x = np.unravel_index(int(np.argmax(per_pixel)), per_pixel.shape)
    # One suspected cause, measured: a highlight from a delta light on a (nearly) perfectly smooth surface.
    # GGX with alpha clamped at 1e-3 puts it into one or two pixels at ~1e5 times the lobe's mean; Cycles
    # gives a roughness-0 surface no highlight from a point light at all. Variant: ks = 0 where
    # roughness < SMOOTH (the mirror and refraction terms stay).
    smooth = copy.deepcopy(exported.scene)
    for material in smooth.materials:
        if material.roughness < SMOOTH:
            material.ks = 0.0
    no_highlight = renderer.render(smooth, defaults).image
    no_highlight_64 = renderer.render(smooth, with_settings(defaults, spp=64)).image
    budget = {"error_defaults": default["error"],
              "error_without_smooth_highlights": relative_mse(no_highlight, converged),
              "error_without_smooth_highlights_64spp": relative_mse(no_highlight_64, converged),
              "share_of_worst_pixel": float(ranked[0] / ranked.sum()),
              "share_of_worst_20_pixels": float(ranked[:20].sum() / ranked.sum()),
              "error_without_worst_20_pixels": float(ranked[20:].sum() / per_pixel.size),
              "worst_pixel": {"row": int(worst_y), "column": int(worst_x),
                              "tracer_rgb": images[0][worst_y, worst_x, :3].tolist(),
                              "cycles_rgb": converged[worst_y, worst_x, :3].tolist()}}
    c16 = next(p for p in cycles_points if p["samples"] == 16)
    t_equal = _cycles_time_for(default["error"], cycles_points)
    return {
        "scene": name, "resolution": list(converged.shape[1::-1]), "spheres": len(exported.scene.spheres),
        "engine_defaults": {k: getattr(defaults, k) for k in ("spp", "max_depth", "min_contribution",
                                                               "shadow_samples", "specular", "pixel_filter",
                                                               "filter_width")},
        "converged_cycles": {"samples": CONVERGED_SAMPLES, "wall_s": converged_wall, "cache": cache.name},
        "model_truth": {**MODEL_TRUTH, "wall_s": model_truth_s},
        "cycles": cycles_points, "tracer": tracer_points, "pareto_front": front, "defaults_error_budget": budget,
        "defaults_vs_cycles": {
            "error": default["error"], "cycles_16_error": c16["error"],
            "beats_cycles_16_error": default["error"] < c16["error"],
            "time_ratio_cycles16_over_tracer": c16["wall_s"] / default["wall_s"],
            "under_1_50_of_cycles16_time": default["wall_s"] < c16["wall_s"] / 50,
            "equal_quality_speedup": (t_equal / default["wall_s"]) if t_equal else None,
            "equal_quality_note": ("Cycles time to the tracer's error / the tracer's time" if t_equal else
                                   "the tracer's error is outside Cycles' curve (above its 1-sample error or "
                                   "below its 1024-sample error): no crossing"),
        },
    }


def chart(results: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(results), figsize=(5 * len(results), 8.4), squeeze=False)
    colours = {"defaults": "black", "max_depth": "tab:blue", "min_contribution": "tab:orange", "spp": "tab:green",
               "shadow_samples": "tab:purple", "specular": "tab:brown"}
    for column, result in enumerate(results):
        for row, key, truth in ((0, "error", f"Cycles {CONVERGED_SAMPLES} spp"), (1, "error_model", "float64 reference")):
            ax = axes[row][column]
            if row == 0:
                cyc = result["cycles"]
                ax.loglog([p["wall_s"] for p in cyc], [p["error"] for p in cyc], "-o", color="tab:red", ms=3,
                          label="Cycles 1..1024 spp")
                for p in cyc:
                    ax.annotate(str(p["samples"]), (p["wall_s"], p["error"]), fontsize=6, color="tab:red")
            points = result["tracer"]
            for sweep in colours:
                chosen = [p for p in points if p["sweep"] == sweep]
                if chosen:
                    ax.scatter([p["wall_s"] for p in chosen], [max(p[key], 1e-12) for p in chosen], s=14,
                               color=colours[sweep], label=f"tracer: {sweep}", zorder=3)
            if row == 0:  # the error budget's variant, at the defaults' time
                budget = result["defaults_error_budget"]
                ax.scatter([points[0]["wall_s"]] * 2, [budget["error_without_smooth_highlights"],
                                                       budget["error_without_worst_20_pixels"]],
                           marker="*", s=60, color=["black", "grey"], zorder=4,
                           label="defaults: no smooth-surface highlights (black), worst 20 px left out (grey)")
            front = sorted((points[i] for i in _pareto(points, key)), key=lambda p: p["wall_s"])
            ax.plot([p["wall_s"] for p in front], [max(p[key], 1e-12) for p in front], ":", color="grey",
                    label="tracer Pareto front")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set(xlabel="wall time per frame (s)", ylabel=f"relative MSE vs {truth}",
                   title=f"{result['scene']} ({result['resolution'][0]}x{result['resolution'][1]})")
            if column == 0:
                ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    bpy, bu = _blender()
    results = [measure_scene(name, bpy, bu) for name in SCENES]
    (RESULTS / "speed_vs_accuracy.json").write_text(json.dumps({
        "note": __doc__, "blender": bpy.app.version_string, "scenes": results,
        "not_done": ["FLIP (flip-evaluator is not installed)",
                     "a converged float64 model truth (16 spp here)",
                     "the causes of the bias left once smooth-surface highlights are removed "
                     "(suspects: tessellated .blend spheres against analytic ones, Principled layering)",
                     "choosing the engine defaults on the Pareto front"]}, indent=1) + "\n")
    chart(results, RESULTS / "speed_vs_accuracy.png")
    for r in results:
        d = r["defaults_vs_cycles"]
        print(f"{r['scene']:10} defaults: relMSE {d['error']:.3g} (Cycles 16 spp {d['cycles_16_error']:.3g}), "
              f"Cycles-16 time / tracer time {d['time_ratio_cycles16_over_tracer']:.1f}, "
              f"equal-quality speed-up {d['equal_quality_speedup']}")


if __name__ == "__main__":
    main()
