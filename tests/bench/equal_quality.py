"""Benchmark (issue 15, speed at equal quality): CPU time to reach an error, for the tracer, Mitsuba 3 and
Cycles on the same CPU, against one physical truth.

Scene: tests/scenes/whitted.json at 320x240 with a box pixel filter one pixel wide (the tracer's
pixel_filter="box", filter_width=1; Mitsuba's 'box' rfilter; Cycles' Box filter of width 1).

Error: sRGB RMSE: linear RGB clipped to [0, 1], encoded with the plain sRGB curve, RMSE over pixels and
channels, against the physical truth: Mitsuba 3 (llvm_ad_rgb) at TRUTH_SPP samples per pixel with the
Whitted integrator of tests/bench/mitsuba_integrator.py (the tracer's shading model on analytic spheres and
point lights, one branch of each delta split sampled per path: an unbiased estimate of the tracer's ray
tree, no min_contribution pruning), seeds apart from those of the measured Mitsuba runs. The truth is
checked against the tracer's own float64 reference (tracer.reference) at CHECK_SIZE: the reference at
CHECK_SPP box-filtered samples against the Mitsuba integrator at TRUTH_SPP.

Measured, in one process, interleaved round by round (a warm-up round, then REPEATS timed rounds):
* the tracer (tracer.Renderer(): llvmpipe on a machine without a GPU) at the scene's own settings
  ("defaults": the JSON's render section over RenderSettings' defaults, with the box filter and size) and
  at TRACER_SPP samples per pixel, and with adaptive samples (TRACER_ADAPTIVE);
* Mitsuba with the Whitted integrator at MITSUBA_SPP samples (independent sampler; a new seed every run,
  the error is the mean of the timed runs'); its first call compiles the kernel (Dr.Jit caches kernels in
  memory and on disk, ~/.drjit), so the warm-up runs every sample count once;
* Cycles (bpy, CPU) on blend_scenes/whitted.blend at CYCLES_SAMPLES, light paths matched to Whitted
  transport (tests/addon/blender_util.py use_cycles_whitted: no diffuse bounces, glossy and transmission
  bounces = max depth - 1, no caustics, no denoising, no adaptive sampling), the world seen only by camera
  and singular rays, fine meshes for the spheres (speed_vs_accuracy.refine_spheres), persistent data (the
  BVH is built in the warm-up, as Mitsuba's scene is loaded once). The .blend's materials are not
  whitted.json's (its ground has Specular IOR Level 0.2, its red/blue/yellow 0.5, mirror and glass
  roughness 0), so they are replaced in memory by the nearest Cycles equivalents of the JSON's
  (cycles_materials()): an opaque dielectric with ks < 1 is Mix(ks) of a Principled BSDF without and one
  with its specular layer (diffuse x (1 - ks albedo) + ks x highlight, the tracer's layering), single-
  scatter GGX. The mirror and the glass stay at roughness 0 (delta lobes): at the JSON's 0.05 Cycles would
  trace them as rough lobes, which see no world; their point-light highlights are then missing in Cycles
  (the error budget measures that part). The .blend as it is, for the record, once at its top count.
Then the tracer through the add-on (measure_addon): the .blend at the engine panel's defaults, F12's path
(export and render) beside the direct render of the same export, its error against a Mitsuba truth of
that export (the .blend's own scene).
Times: CPU seconds of this process (time.process_time: llvmpipe's, Dr.Jit's and Cycles' threads included)
and wall seconds around the render call (the tracer's Renderer.render, mi.render with the image read back,
bpy.ops.render.render), the minimum over the timed rounds.
Equal-quality ratios: for the error of the tracer at its defaults and at 2 samples, the CPU (and wall)
time Mitsuba and Cycles need to reach that error, interpolated log-log along their curves, divided by the
tracer's time (> 1: the tracer is faster). Outside a curve's range there is no crossing: then the bound.
Needs .venv-bench (requirements-bench.txt) and LLVM 19 (tests/bench/mitsuba_whitted.py find_libllvm()).
"""

from __future__ import annotations

import copy
import json
import platform
import statistics
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from tests.bench import mitsuba_whitted as mw
from tests.bench import speed_vs_accuracy as sva

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
SCENE = ROOT / "tests/scenes/whitted.json"
BLEND = ROOT / "blend_scenes/whitted.blend"
WIDTH, HEIGHT = 320, 240
BOX = dict(pixel_filter="box", filter_width=1.0)
TRUTH_SPP, TRUTH_PASS_SPP, TRUTH_SEED = 1024, 128, 1_000_000
CHECK_SIZE, CHECK_SPP = (80, 60), 64
TRACER_SPP = [1, 2, 4, 8, 16]
# Adaptive supersampling: spp, then adaptive_spp more where a neighbour differs by the threshold (the
# compute path refines only the marked pixels); each is also an equal-quality target.
TRACER_ADAPTIVE = {"1 + 4 adaptive": dict(spp=1, adaptive_spp=4, adaptive_threshold=0.1),
                   "1 + 8 adaptive": dict(spp=1, adaptive_spp=8, adaptive_threshold=0.2),
                   "2 + 8 adaptive": dict(spp=2, adaptive_spp=8, adaptive_threshold=0.1),
                   "2 + 16 adaptive": dict(spp=2, adaptive_spp=16, adaptive_threshold=0.05),
                   "4 + 8 adaptive": dict(spp=4, adaptive_spp=8, adaptive_threshold=0.05)}
ENGINE_DEFAULTS = "2 + 16 adaptive"   # addon/properties.py's samples, adaptive samples and threshold
MITSUBA_SPP = [1, 2, 4, 8, 16, 32, 64, 128]
CYCLES_SAMPLES = [1, 2, 4, 8, 16, 32, 64]
REPEATS = 3
BUDGET_SPP = 16     # the tracer's renders for the Cycles error budget


# ---- error ------------------------------------------------------------------------------------------

def srgb(image: np.ndarray) -> np.ndarray:
    x = np.clip(np.asarray(image, dtype=np.float64)[..., :3], 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def rmse(image: np.ndarray, truth: np.ndarray) -> float:
    if not np.all(np.isfinite(image[..., :3])):
        raise RuntimeError("non-finite pixels in a benchmark image")
    return float(np.sqrt(np.mean((srgb(image) - srgb(truth)) ** 2)))


def worst_pixels(image: np.ndarray, truth: np.ndarray, count: int = 5) -> dict:
    """The sRGB RMSE without the `count` pixels of largest squared error, and those pixels (row, column,
    linear RGB of both): sub-pixel highlights (GGX alpha 0.0025 on the mirror and the glass, radiance up
    to ~1e4) make a few pixels converge slowly, and at 80x60 they dominate the RMSE."""
    squared = (srgb(image) - srgb(truth)) ** 2
    per_pixel = squared.sum(axis=2).ravel()
    order = np.argsort(per_pixel)[::-1][:count]
    rest = (squared.sum() - per_pixel[order].sum()) / squared.size
    pixels = [{"row": int(i // image.shape[1]), "column": int(i % image.shape[1]),
               "image": np.asarray(image[..., :3]).reshape(-1, 3)[i].tolist(),
               "truth": np.asarray(truth[..., :3]).reshape(-1, 3)[i].tolist()} for i in order]
    return {"rmse_without_worst": float(np.sqrt(max(rest, 0.0))), "worst": pixels}


# ---- Cycles -------------------------------------------------------------------------------------------

def _principled(tree, base, roughness, ior, level, metallic=0.0, transmission=0.0):
    node = tree.nodes.new("ShaderNodeBsdfPrincipled")
    node.distribution = "GGX"
    node.inputs["Base Color"].default_value = (*map(float, base), 1.0)
    node.inputs["Roughness"].default_value = float(roughness)
    node.inputs["IOR"].default_value = float(ior)
    node.inputs["Specular IOR Level"].default_value = float(level)
    node.inputs["Metallic"].default_value = float(metallic)
    node.inputs["Transmission Weight"].default_value = float(transmission)
    node.inputs["Specular Tint"].default_value = (1.0, 1.0, 1.0, 1.0)
    return node


def cycles_materials(bpy, tracer_scene) -> dict:
    """Replace the .blend's materials (by name) with the nearest Cycles equivalents of whitted.json's."""
    chosen = {}
    for m in tracer_scene.materials:
        material = bpy.data.materials[m.name]
        tree = material.node_tree
        for node in list(tree.nodes):
            tree.nodes.remove(node)
        output = tree.nodes.new("ShaderNodeOutputMaterial")
        if m.kt > 0:          # clear glass: delta reflection and refraction, dielectric Fresnel
            shader = _principled(tree, m.color, 0.0, m.ior, 0.5, transmission=1.0)
            chosen[m.name] = f"Principled glass, IOR {m.ior:g}, roughness 0 (JSON {m.roughness:g})"
        elif m.fresnel == "conductor":   # F82-tint with a white tint = Schlick with F0 = base colour
            shader = _principled(tree, m.specular_color, 0.0, m.ior, 0.5, metallic=1.0)
            chosen[m.name] = f"Principled metal, base {list(m.specular_color)}, roughness 0 (JSON {m.roughness:g})"
        else:                 # opaque dielectric: Mix(ks) of without and with the specular layer
            plain = _principled(tree, m.color, m.roughness, m.ior, 0.0)
            layered = _principled(tree, m.color, m.roughness, m.ior, 0.5)
            shader = tree.nodes.new("ShaderNodeMixShader")
            shader.inputs["Fac"].default_value = float(min(m.ks, 1.0))
            tree.links.new(plain.outputs[0], shader.inputs[1])
            tree.links.new(layered.outputs[0], shader.inputs[2])
            chosen[m.name] = (f"Mix {m.ks:g}: Principled level 0 / level 0.5, IOR {m.ior:g}, "
                              f"roughness {m.roughness:g}, GGX")
        tree.links.new(shader.outputs[0], output.inputs["Surface"])
    return chosen


def open_cycles(bpy, bu, max_depth: int, tracer_scene=None):
    """The .blend set up for Cycles (with the JSON's materials when tracer_scene is given), the description
    of the materials chosen, and the add-on's export of the .blend (before the spheres are refined)."""
    bpy.ops.wm.open_mainfile(filepath=str(BLEND))
    scene = bpy.context.scene
    bu.set_resolution(scene, WIDTH, HEIGHT)
    exported = sva._export(bpy)
    bu.use_cycles_whitted(scene, max_depth)
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = 1.0
    scene.render.use_persistent_data = True
    sva.refine_spheres(bpy)
    sva.whitted_world(scene)
    chosen = cycles_materials(bpy, tracer_scene) if tracer_scene is not None else None
    return scene, chosen, exported


def render_cycles(bpy, bu, scene, samples: int):
    scene.cycles.samples = samples
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return bu.read_render_result(scene)[..., :3], wall, cpu


# ---- equal quality --------------------------------------------------------------------------------

def time_for(error: float, curve: list[dict], key: str) -> dict:
    """The time (key) along `curve` (points by increasing samples) to reach `error`, log-log interpolated
    between the first pair that brackets it; outside the curve, the bound its end gives."""
    reached = sva.time_to_error(error, curve, "rmse", key)
    if reached is not None:
        time, i = reached
        return {"time": time, "between": [curve[i]["spp"], curve[i + 1]["spp"]]}
    if error > curve[0]["rmse"]:
        return {"time": None, "at_most": curve[0][key],
                "note": f"error above the curve's first point ({curve[0]['spp']} spp): reached in less time"}
    return {"time": None, "at_least": curve[-1][key],
            "note": f"error below the curve's last point ({curve[-1]['spp']} spp, {curve[-1]['rmse']:.4f}): not reached"}


def ratios(target: dict, curve: list[dict]) -> dict:
    out = {}
    for key in ("cpu_s", "wall_s"):
        t = time_for(target["rmse"], curve, key)
        entry = {"time_to_error": t["time"], "tracer_time": target[key]}
        if t["time"] is not None:
            entry["ratio"] = t["time"] / target[key]
            entry["between_spp"] = t["between"]
        else:
            entry["ratio"] = None
            if "at_most" in t:
                entry["ratio_at_most"] = t["at_most"] / target[key]
            else:
                entry["ratio_at_least"] = t["at_least"] / target[key]
            entry["note"] = t["note"]
        out[key.replace("_s", "")] = entry
    return out


def _mitsuba_device() -> str:
    cpu = "CPU"
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import os
    return f"Dr.Jit LLVM backend on {cpu} ({os.cpu_count()} CPUs)"


def chart(points: list[dict], defaults: dict, targets: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    styles = {"tracer": ("tab:blue", "o"), "mitsuba": ("tab:green", "s"), "cycles": ("tab:red", "^")}
    for renderer, (color, marker) in styles.items():
        curve = [p for p in points if p["renderer"] == renderer and p["settings_name"] != "defaults"
                 and p["settings_name"] not in TRACER_ADAPTIVE]
        if not curve:
            continue
        ax.plot([p["cpu_s"] for p in curve], [p["rmse"] for p in curve], "-" + marker, color=color, ms=4,
                label={"tracer": "tracer (llvmpipe)", "mitsuba": "Mitsuba 3, Whitted integrator",
                       "cycles": "Cycles (CPU), JSON-matched materials"}.get(renderer, renderer))
        for p in curve:
            ax.annotate(str(p["spp"]), (p["cpu_s"], p["rmse"]), fontsize=7, color=color,
                        textcoords="offset points", xytext=(3, 3))
    adaptive = [p for p in points if p["renderer"] == "tracer" and p["settings_name"] in TRACER_ADAPTIVE]
    ax.scatter([p["cpu_s"] for p in adaptive], [p["rmse"] for p in adaptive], marker="D", s=28, color="tab:purple",
               zorder=4, label="tracer, adaptive (spp + adaptive samples)")
    for p in adaptive:
        label = p["settings_name"].replace(" adaptive", "")
        ax.annotate(label + (" (engine defaults)" if p["settings_name"] == ENGINE_DEFAULTS else ""),
                    (p["cpu_s"], p["rmse"]), fontsize=7,
                    color="tab:purple", textcoords="offset points", xytext=(3, -9))
    ax.scatter([defaults["cpu_s"]], [defaults["rmse"]], marker="*", s=160, color="black", zorder=4,
               label="tracer at the scene file's settings (1 spp)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for name, value in targets.items():
        ax.axhline(value, color="grey", lw=0.6, ls="--")
        ax.text(0.01, value, f" {name}", fontsize=7, color="grey", va="bottom",
                transform=ax.get_yaxis_transform())
    for p in points:
        if p["renderer"] == "cycles (.blend as is)":
            ax.axhline(p["rmse"], color="tab:pink", lw=0.8, ls=":")
            ax.text(0.01, p["rmse"], f" Cycles, the .blend's own materials ({p['spp']} samples)", fontsize=7,
                    color="tab:pink", va="bottom", transform=ax.get_yaxis_transform())
    ax.set(xlabel="CPU seconds per frame (process time)", ylabel="sRGB RMSE vs Mitsuba 1024 spp truth",
           title=f"whitted.json {WIDTH}x{HEIGHT}, box filter: error against CPU time")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def measure_addon(bpy, bu, mi, mw, renderer) -> dict:
    """The tracer through the add-on: blend_scenes/whitted.blend at WIDTH x HEIGHT with a box filter and
    the engine panel's defaults, F12's path (addon.engine.render_scene: the export, then the render)
    beside the tracer's direct render of the same export, each timed REPEATS times after a warm-up. The
    .blend's materials are not whitted.json's, so its error is taken against a Mitsuba truth of the
    .blend's own export (the same integrator and samples), not the JSON scene's truth."""
    from addon import engine, export

    bpy.ops.wm.open_mainfile(filepath=str(BLEND))
    scene = bpy.context.scene
    bu.set_resolution(scene, WIDTH, HEIGHT)
    scene.render.engine = "WHITTED_GL"
    props = sva.engine_defaults(scene, ("samples", "adaptive_samples", "adaptive_threshold", "max_depth",
                                        "min_contribution", "shadow_samples", "specular_model", "tile_size"))
    props.pixel_filter = "BOX"
    scene.render.filter_size = 1.0
    exported = export.export_scene(bpy.context.evaluated_depsgraph_get())
    from tracer import with_settings
    msc, integrator = mw.load(mi, exported.scene, with_settings(exported.settings, min_contribution=0.0))
    truth = mw.render_mean(mi, msc, integrator, TRUTH_SPP, TRUTH_PASS_SPP, TRUTH_SEED)
    runs = {"addon": [], "direct": []}
    image = None
    for repeat in range(1 + REPEATS):
        wall, cpu = time.perf_counter(), time.process_time()
        engine.render_scene(bpy.context.evaluated_depsgraph_get())
        addon_times = {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}
        wall, cpu = time.perf_counter(), time.process_time()
        image = renderer.render(exported.scene, exported.settings).image[..., :3]
        direct_times = {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}
        if repeat:
            runs["addon"].append(addon_times)
            runs["direct"].append(direct_times)
    settings = exported.settings
    return {"scene": "blend_scenes/whitted.blend (its own materials), box filter, the engine panel's defaults",
            "settings": {"spp": settings.spp, "adaptive_spp": settings.adaptive_spp,
                         "adaptive_threshold": settings.adaptive_threshold, "max_depth": settings.max_depth},
            "rmse_against_its_own_truth": rmse(image, truth),
            **{f"{path}_{key}": min(run[key] for run in path_runs) for path, path_runs in runs.items()
               for key in ("cpu_s", "wall_s")},
            "note": "addon: addon.engine.render_scene (export + render, as F12 without Blender's image "
                    "writes); direct: Renderer.render of the same export; interleaved, min of the timed runs"}


class Truth(NamedTuple):
    """The physical truth: the Mitsuba scene and integrator at WIDTH x HEIGHT, their mean image, and its record."""
    scene: object
    integrator: object
    image: np.ndarray
    record: dict


class CyclesSetup(NamedTuple):
    """Cycles on the .blend: the JSON-matched scene and the materials chosen, the .blend as is at the top
    sample count (image and wall time), and the .blend's own scene in the tracer's model."""
    scene: object
    chosen: dict
    as_is: np.ndarray
    as_is_wall: float
    blend_tracer_scene: object


def measure_truth(mi, scene, truth_settings, log) -> Truth:
    msc, integrator = mw.load(mi, scene, truth_settings)
    t0 = time.perf_counter()
    passes = TRUTH_SPP // TRUTH_PASS_SPP
    truth = mw.render_mean(mi, msc, integrator, TRUTH_SPP, TRUTH_PASS_SPP, TRUTH_SEED)
    truth_wall = time.perf_counter() - t0
    log(f"truth: Mitsuba {TRUTH_SPP} spp in {truth_wall:.1f} s")
    record = {"renderer": "mitsuba", "variant": mw.VARIANT, "integrator": "whitted_bench (tests/bench/mitsuba_whitted.py)",
              "spp": TRUTH_SPP, "passes": passes, "seeds": [TRUTH_SEED, TRUTH_SEED + passes - 1],
              "max_depth": truth_settings.max_depth, "min_contribution": 0.0, "rfilter": "box",
              "sampler": "independent", "wall_s": truth_wall}
    return Truth(msc, integrator, truth, record)


def check_truth(mi, scene, truth_settings, log) -> dict:
    """The truth's integrator against the float64 reference at CHECK_SIZE."""
    from tracer import with_settings
    from tracer.reference import render_reference
    cw, ch = CHECK_SIZE
    check_settings = with_settings(truth_settings, width=cw, height=ch, spp=CHECK_SPP)
    small_scene, small_integrator = mw.load(mi, scene, check_settings)
    small_truth = mw.render_mean(mi, small_scene, small_integrator, TRUTH_SPP, TRUTH_PASS_SPP, TRUTH_SEED)
    t0 = time.perf_counter()
    reference = render_reference(scene, check_settings).image[..., :3]
    reference_wall = time.perf_counter() - t0
    check = {"size": [cw, ch], "reference": {"spp": CHECK_SPP, "min_contribution": 0.0, "wall_s": reference_wall},
             "mitsuba_spp": TRUTH_SPP, "rmse": rmse(small_truth, reference),
             "rmse_image_flipped_vertically": rmse(small_truth[::-1], reference),
             "rmse_image_flipped_horizontally": rmse(small_truth[:, ::-1], reference),
             "worst_pixels": worst_pixels(small_truth, reference),
             "mean_linear_clipped": {"mitsuba": np.clip(small_truth, 0, 1).mean(axis=(0, 1)).tolist(),
                                     "reference": np.clip(reference, 0, 1).mean(axis=(0, 1)).tolist()}}
    log(f"truth check at {cw}x{ch}: sRGB RMSE {check['rmse']:.4f} against the float64 reference")
    return check


def setup_cycles(bpy, bu, scene, max_depth: int, log) -> CyclesSetup:
    """Cycles and the tracer, set up (bpy after Dr.Jit's LLVM is loaded)."""
    blend_scene, _, exported = open_cycles(bpy, bu, max_depth)
    as_is, as_is_wall, _ = render_cycles(bpy, bu, blend_scene, CYCLES_SAMPLES[-1])
    blend_tracer_scene = exported.scene   # the .blend's scene in the tracer's model (fitted analytic spheres)
    cycles_scene, cycles_chosen, _ = open_cycles(bpy, bu, max_depth, scene)
    log(f"Cycles set up (the .blend as is, {CYCLES_SAMPLES[-1]} samples: {as_is_wall:.1f} s)")
    return CyclesSetup(cycles_scene, cycles_chosen, as_is, as_is_wall, blend_tracer_scene)


def tracer_runs(defaults) -> list:
    """(settings name, settings) of every tracer point: the scene file's, fixed spp, adaptive."""
    from tracer import with_settings
    return ([("defaults", defaults)] + [(f"spp {s}", with_settings(defaults, spp=s)) for s in TRACER_SPP]
            + [(name, with_settings(defaults, **overrides)) for name, overrides in TRACER_ADAPTIVE.items()])


def _tracer_job(renderer, scene, settings):
    def run(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        image = renderer.render(scene, settings).image
        return image[..., :3], time.perf_counter() - wall, time.process_time() - cpu
    return run


def _mitsuba_job(mi, truth: Truth, spp, index):
    def run(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        image = mw.render(mi, truth.scene, truth.integrator, spp, 1000 * repeat + index)
        return image, time.perf_counter() - wall, time.process_time() - cpu
    return run


def measurement_jobs(renderer, scene, runs, mi, truth: Truth, bpy, bu, cycles: CyclesSetup) -> list:
    """(renderer, settings name, spp, run(repeat) -> (image, wall, cpu)) for every point."""
    jobs = [("tracer", name, settings.spp, _tracer_job(renderer, scene, settings)) for name, settings in runs]
    for i, spp in enumerate(MITSUBA_SPP):
        jobs.append(("mitsuba", f"spp {spp}", spp, _mitsuba_job(mi, truth, spp, i)))
    for samples in CYCLES_SAMPLES:
        jobs.append(("cycles", f"samples {samples}", samples,
                     lambda repeat, samples=samples: render_cycles(bpy, bu, cycles.scene, samples)))
    return jobs


def run_rounds(jobs: list, truth: np.ndarray, log) -> list[dict]:
    """Every job once a round, interleaved: round 0 a warm-up (compiles, BVHs, kernel caches), then REPEATS
    timed rounds; each job's record of first call, timed runs and errors."""
    records = [{"first_wall_s": None, "runs": [], "errors": []} for _ in jobs]
    for repeat in range(1 + REPEATS):
        for job, record in zip(jobs, records):
            image, wall, cpu = job[3](repeat)
            if repeat == 0:
                record["first_wall_s"], record["first_cpu_s"] = wall, cpu
                continue
            record["runs"].append({"wall_s": wall, "cpu_s": cpu})
            if job[0] == "mitsuba" or not record["errors"]:   # the tracer's and Cycles' runs repeat one image
                record["errors"].append(rmse(image, truth))
        log(f"round {repeat} done" + (" (warm-up)" if repeat == 0 else ""))
    return records


def measured_points(jobs: list, records: list[dict], runs: dict, max_depth: int) -> list[dict]:
    """A point per job: its error and times, and the settings it ran at."""
    points = []
    for (name, settings_name, spp, _), record in zip(jobs, records):
        points.append({"renderer": name, "settings_name": settings_name, "spp": spp,
                       "rmse": statistics.mean(record["errors"]), "rmse_runs": record["errors"],
                       "cpu_s": min(r["cpu_s"] for r in record["runs"]),
                       "wall_s": min(r["wall_s"] for r in record["runs"]),
                       "cpu_s_runs": [r["cpu_s"] for r in record["runs"]],
                       "wall_s_runs": [r["wall_s"] for r in record["runs"]],
                       "first_wall_s": record["first_wall_s"], "first_cpu_s": record["first_cpu_s"]})
    for p in points:
        if p["renderer"] == "tracer":
            s = runs[p["settings_name"]]
            p["settings"] = {k: getattr(s, k) for k in ("spp", "max_depth", "min_contribution", "shadow_samples",
                                                        "adaptive_spp", "adaptive_threshold", "specular",
                                                        "pixel_filter", "filter_width")}
        elif p["renderer"] == "mitsuba":
            p["settings"] = {"integrator": "whitted_bench", "max_depth": max_depth,
                             "sampler": "independent", "rfilter": "box", "variant": mw.VARIANT}
        else:
            p["settings"] = {"samples": p["spp"], "pixel_filter": "BOX 1 px", "persistent_data": True,
                             "materials": "JSON-matched (cycles_materials)"}
    return points


def as_is_point(cycles: CyclesSetup, truth: np.ndarray) -> dict:
    return {"renderer": "cycles (.blend as is)", "settings_name": f"samples {CYCLES_SAMPLES[-1]}",
            "spp": CYCLES_SAMPLES[-1], "rmse": rmse(cycles.as_is, truth), "wall_s": cycles.as_is_wall, "cpu_s": None,
            "settings": {"note": "the .blend's own materials (refined spheres, Whitted world), one untimed-"
                                 "quality run: how far its scene is from whitted.json"}}


def error_budget(renderer, scene, defaults, blend_tracer_scene, truth: np.ndarray, points: list[dict]) -> dict:
    """Where Cycles' error floor comes from: the tracer's converged-ish renders of the scene variants."""
    from tracer import with_settings
    tracer_16 = renderer.render(scene, with_settings(defaults, spp=BUDGET_SPP)).image[..., :3]
    no_highlight = copy.deepcopy(scene)
    for m in no_highlight.materials:
        if m.kr > 0 or m.kt > 0:
            m.roughness = 0.0
    return {
        "tracer_spp": BUDGET_SPP,
        "tracer_vs_truth": rmse(tracer_16, truth),
        "mirror_and_glass_highlights_removed (tracer, as Cycles' delta lobes)":
            rmse(renderer.render(no_highlight, with_settings(defaults, spp=BUDGET_SPP)).image, tracer_16),
        "blend_scene_vs_json_scene (tracer, the .blend's exported materials)":
            rmse(renderer.render(blend_tracer_scene, with_settings(defaults, spp=BUDGET_SPP)).image, tracer_16),
        "cycles_top_vs_truth": next(p["rmse"] for p in points if p["renderer"] == "cycles"
                                    and p["spp"] == CYCLES_SAMPLES[-1]),
        "note": "sRGB RMSE between tracer renders of scene variants at the same samples (their noise mostly "
                "cancels): the part of Cycles' floor each cause can explain",
    }


def tracer_point(points: list[dict], settings_name: str) -> dict:
    return next(p for p in points if p["renderer"] == "tracer" and p["settings_name"] == settings_name)


def equal_quality_ratios(points: list[dict]) -> dict:
    """For the tracer's defaults, 2 spp and each adaptive setting: Mitsuba's and Cycles' time to its error."""
    curves = {r: [p for p in points if p["renderer"] == r and p["settings_name"] != "defaults"
                  and p["settings_name"] not in TRACER_ADAPTIVE] for r in ("tracer", "mitsuba", "cycles")}
    equal_quality = {}
    adaptive = [p for p in points if p["renderer"] == "tracer" and p["settings_name"] in TRACER_ADAPTIVE]
    for label, target in [("tracer defaults", tracer_point(points, "defaults")),
                          ("tracer 2 spp", tracer_point(points, "spp 2"))] + \
            [(f"tracer {p['settings_name']}", p) for p in adaptive]:
        equal_quality[label] = {"rmse": target["rmse"], "cpu_s": target["cpu_s"], "wall_s": target["wall_s"],
                                "mitsuba": ratios(target, curves["mitsuba"]), "cycles": ratios(target, curves["cycles"])}
    return equal_quality


def versions(mi, dr, bpy, libllvm: Path) -> dict:
    import moderngl
    return {"mitsuba": mi.__version__, "drjit": dr.__version__, "bpy": bpy.app.version_string,
            "moderngl": moderngl.__version__, "numpy": np.__version__, "python": platform.python_version(),
            "libllvm": str(libllvm.relative_to(ROOT) if libllvm.is_relative_to(ROOT) else libllvm),
            "llvm_version": ".".join(map(str, dr.detail.llvm_version()))}


def print_summary(result: dict) -> None:
    check, points = result["truth_check"], result["points"]
    cw, ch = check["size"]
    print(f"truth: Mitsuba {TRUTH_SPP} spp; vs float64 reference at {cw}x{ch}: sRGB RMSE {check['rmse']:.4f}")
    print(f"{'renderer':10} {'setting':16} {'rmse':>8} {'cpu s':>8} {'wall s':>8}")
    for p in points:
        if p["cpu_s"] is None:
            continue
        print(f"{p['renderer']:10} {p['settings_name']:16} {p['rmse']:8.4f} {p['cpu_s']:8.3f} {p['wall_s']:8.3f}")
    print(f"Cycles, the .blend as is, {CYCLES_SAMPLES[-1]} samples: rmse {points[-1]['rmse']:.4f}")
    for label, entry in result["equal_quality"].items():
        for other in ("mitsuba", "cycles"):
            c = entry[other]["cpu"]
            text = (f"{c['ratio']:.2f}" if c["ratio"] is not None else
                    f"<= {c['ratio_at_most']:.2f}" if "ratio_at_most" in c else f">= {c['ratio_at_least']:.2f}")
            print(f"equal quality at {label} (rmse {entry['rmse']:.4f}): {other} CPU time / tracer CPU time = {text}")
    print(f"total {result['total_s']:.0f} s")


def main() -> None:
    started = time.perf_counter()
    mi, dr, libllvm = mw.import_mitsuba()      # first: Dr.Jit must see DRJIT_LIBLLVM_PATH before it loads
    from tracer import Renderer, load_scene, with_settings

    def log(message):
        print(f"[{time.perf_counter() - started:6.1f} s] {message}", flush=True)

    scene, file_settings = load_scene(SCENE)
    defaults = with_settings(file_settings, width=WIDTH, height=HEIGHT, **BOX)
    truth_settings = with_settings(defaults, min_contribution=0.0)
    truth = measure_truth(mi, scene, truth_settings, log)
    check = check_truth(mi, scene, truth_settings, log)
    bpy, bu = sva._blender()
    cycles = setup_cycles(bpy, bu, scene, defaults.max_depth, log)
    renderer = Renderer()
    runs = tracer_runs(defaults)
    jobs = measurement_jobs(renderer, scene, runs, mi, truth, bpy, bu, cycles)
    points = measured_points(jobs, run_rounds(jobs, truth.image, log), dict(runs), truth_settings.max_depth)
    points.append(as_is_point(cycles, truth.image))
    budget = error_budget(renderer, scene, defaults, cycles.blend_tracer_scene, truth.image, points)
    cycles_device = f"Cycles CPU, {cycles.scene.render.threads} threads"
    addon = measure_addon(bpy, bu, mi, mw, renderer)   # opens the .blend again: cycles.scene is gone
    log(f"add-on: {addon['addon_cpu_s']:.3f} CPU s (direct {addon['direct_cpu_s']:.3f}), "
        f"RMSE {addon['rmse_against_its_own_truth']:.4f} against its own truth")
    device = renderer.device
    renderer.close()
    result = {
        "note": __doc__, "scene": "whitted", "width": WIDTH, "height": HEIGHT, "device": device,
        "devices": {"tracer": device, "mitsuba": _mitsuba_device(), "cycles": cycles_device},
        "blender": bpy.app.version_string, "versions": versions(mi, dr, bpy, libllvm),
        "truth": truth.record, "truth_check": check, "cycles_materials": cycles.chosen, "cycles_error_budget": budget,
        "repeats": REPEATS, "timing": "min over the timed rounds after one warm-up round, interleaved",
        "kernel_cache": "first_wall_s / first_cpu_s: the warm-up call of each point. Mitsuba's compiles its kernel "
                        "unless Dr.Jit's kernel cache (in memory, and on disk in ~/.drjit) holds it; the tracer's "
                        "compiles its GLSL program once per specialisation; Cycles' builds its BVH (persistent data)",
        "points": points, "engine_defaults": ENGINE_DEFAULTS, "addon": addon,
        "equal_quality": equal_quality_ratios(points),
        "equal_quality_note": "ratio = the other renderer's time to reach the tracer's error (log-log interpolation "
                              "along its curve) / the tracer's time; > 1: the tracer is faster",
    }
    result["total_s"] = time.perf_counter() - started
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "equal_quality.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    default_point, two = tracer_point(points, "defaults"), tracer_point(points, "spp 2")
    chart(points, default_point, {"tracer, scene file (1 spp)": default_point["rmse"], "tracer 2 spp": two["rmse"]},
          RESULTS / "equal_quality.png")
    print_summary(result)
