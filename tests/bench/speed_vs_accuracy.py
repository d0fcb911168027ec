"""Benchmark (issue 4, speed against accuracy): time per frame against error for the tracer's settings
and for Cycles' sample counts, on three committed .blend scenes, with an error budget of the bias.

Everything runs in this process: bpy loads the scene, the add-on's export gives the tracer the scene
(analytic spheres), and Cycles renders it on the CPU with light paths matched to Whitted transport: no
diffuse bounces, glossy and transmission bounces = the engine's max depth - 1, caustics off, no
denoising, no adaptive sampling, the world lighting no surface (diffuse visibility off in the .blend).
Renders are small (160 px wide) because the machine is shared.

Physical truth: Mitsuba 3 on the analytic spheres of the tracer's export, with the Whitted integrator of
tests/bench/mitsuba_integrator.py (the equal-quality benchmark's; it agrees with the float64 reference to
noise), at TRUTH_SPP samples per subpixel: box-filtered at SUPERSAMPLE x SUPERSAMPLE subpixels a pixel over
an image plane MARGIN pixels wider on every side, then filtered with the engine's pixel filter
(Blackman-Harris 1.5 px, separable, as the tracer and Cycles importance-sample it), which Mitsuba lacks.
Cycles on meshes is no truth for glass (its tessellation, and its refraction through point-cloud spheres).
Converged Cycles: CONVERGED_SAMPLES on the same scene as the tracer sees it, rendered once and cached in
tests/bench/results/speed_vs_accuracy_<scene>_cycles.npz (delete it to re-render; the .blend as it is,
also at CONVERGED_SAMPLES, in ..._<scene>_blend_cycles.npz): the reference of the error budget, which
explains the converged tracer's difference from Cycles. Two things of the .blend's are changed in memory
for it (the budget measures both):
* the spheres: the .blend holds 32x16 UV spheres (96x48 for the ground, whose top is then a cone of 2 m
  over 65 m), which the tracer replaces by exact spheres; Cycles gets fine meshes (192x96, and a 512x600
  polar cap of 0.2 rad for ground spheres), within 1e-4 of a radius.
* the world: it is seen only along camera rays and singular (mirror and refraction) paths, as in
  Whitted transport (Background strength x max(Is Camera Ray, Is Singular Ray)); in the .blend it also
  lights the rough glossy lobes, which the tracer does not model.
Model truth: the float64 reference (tracer.reference) at MODEL_TRUTH on MODEL_WIDTH-wide images; the
tracer points against it are rendered (and timed) at that size.
Points: Cycles at 1..1024 samples; the tracer swept one setting at a time from the engine panel's
defaults (addon/properties.py) plus samples x shadow-samples combinations.
Errors, both on the RGB of the images:
* relative MSE: mean over pixels and channels of (x - ref)^2 / (ref^2 + 0.01), linear radiance;
* mean FLIP (NVIDIA's flip-evaluator, LDR-FLIP at its default 67 pixels per degree) on the images as a
  display shows them with the plain sRGB transform: linear RGB clipped to [0, 1], sRGB-encoded (not
  Blender's AgX view transform).
Times: wall and CPU seconds (llvmpipe's and Cycles' threads run in this process); the tracer's is its
render_ms (tracing and read-back, compile excluded), Cycles' the render operator's call. Runs are
interleaved: the tracer's settings round-robin, and a tracer-defaults run beside every Cycles run, so
the speed ratios are of neighbouring runs.
Equal-quality speed-up: Cycles' time to reach the tracer's error (log-log interpolation along its curve)
over the tracer's time.
Error budget (per scene, Cycles variants at BUDGET_SAMPLES): the converged tracer (64 spp, 16 shadow
samples, no threshold) against converged Cycles, and the change of that error with one cause switched
back on or off at a time (see budget()).
"""

from __future__ import annotations

import copy
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from tests.bench import mitsuba_whitted as mw

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
SCENES = {"whitted": "whitted.blend", "lights": "lights.blend", "instances": "instances.blend"}
WIDTH = 160
MODEL_WIDTH = 40
CONVERGED_SAMPLES = 4096
BUDGET_SAMPLES = 256
CYCLES_SAMPLES = [1, 2, 4, 8, 16, 32, 64, 128, 256, 1024]
CYCLES_REPEATS = 2          # for counts up to 64
MODEL_TRUTH = dict(spp=256, shadow_samples=16, max_depth=12, min_contribution=0.0)
CONVERGED_TRACER = dict(spp=64, shadow_samples=16, min_contribution=0.0)
SWEEPS = {"max_depth": [1, 2, 3, 5, 8, 12], "min_contribution": [0.0, 0.001, 0.01, 0.1],
          "spp": [1, 2, 4, 8, 16, 32, 64], "shadow_samples": [1, 2, 4, 16, 64], "specular": ["phong", "ggx"]}
COMBOS = [dict(spp=s, shadow_samples=k) for s in (1, 2, 4, 8, 16) for k in (1, 2, 4) if s * k <= 32]
TRACER_REPEATS = 3
TRUTH_VARIANT = "fine meshes, Whitted world"   # converged Cycles' scene
SUPERSAMPLE = 4          # Mitsuba subpixels a side per pixel
MARGIN = 2               # pixels of image plane beyond each border: the filter reaches 1.5 px out
TRUTH_SPP, TRUTH_PASS_SPP, TRUTH_SEED = 256, 64, 2_000_000
CHECK_SIZE, CHECK_ROUGHNESS, CHECK_SPP = (48, 36), 0.4, 256
PANEL = {"max_depth": "max_depth", "min_contribution": "min_contribution", "samples": "spp",
         "shadow_samples": "shadow_samples", "specular_model": "specular", "pixel_filter": "pixel_filter",
         "adaptive_samples": "adaptive_spp", "adaptive_threshold": "adaptive_threshold"}


# ---- errors ---------------------------------------------------------------------------------------

def relative_mse(image: np.ndarray, reference: np.ndarray) -> float:
    a = np.asarray(image, dtype=np.float64)[..., :3]
    b = np.asarray(reference, dtype=np.float64)[..., :3]
    return float(np.mean((a - b) ** 2 / (b * b + 0.01)))


def srgb(image: np.ndarray) -> np.ndarray:
    """What FLIP sees: linear RGB clipped to [0, 1], encoded with the sRGB transfer function."""
    x = np.clip(np.asarray(image, dtype=np.float64)[..., :3], 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055).astype(np.float32)


def mean_flip(image: np.ndarray, reference: np.ndarray) -> float:
    import flip_evaluator
    _, mean, _ = flip_evaluator.evaluate(srgb(reference), srgb(image), "LDR", inputsRGB=True,
                                         applyMagma=False)
    return float(mean)


def errors(image, physical=None, model=None) -> dict:
    if not np.all(np.isfinite(image)):
        raise RuntimeError("non-finite pixels in a benchmark image")
    out = {}
    if physical is not None:
        out.update(error=relative_mse(image, physical), flip=mean_flip(image, physical))
    if model is not None:
        out.update(error_model=relative_mse(image, model), flip_model=mean_flip(image, model))
    return out


# ---- the analytic truth ---------------------------------------------------------------------------

def _widened(scene, width: int, height: int):
    """The scene with its camera's image plane MARGIN pixels wider on every side."""
    from tracer.scene import Camera
    camera = scene.camera
    horizontal = camera.fov_axis == "horizontal" or (camera.fov_axis == "auto" and width >= height)
    pixels = width if horizontal else height
    half = math.tan(math.radians(camera.fov_deg) / 2) * (pixels + 2 * MARGIN) / pixels
    wide = copy.deepcopy(scene)
    wide.camera = Camera(**{**camera.__dict__, "fov_deg": math.degrees(2 * math.atan(half)),
                            "fov_axis": "horizontal" if horizontal else "vertical"})
    return wide


def _filter_weights(pixels: int, kind: str, width: float) -> np.ndarray:
    """(pixels, (pixels + 2 MARGIN) SUPERSAMPLE): each pixel's share of every subpixel column, the pixel
    filter integrated over the subpixel (exact for radiance constant across a subpixel)."""
    from tracer.sampling import filter_cdf
    x, cdf = filter_cdf(kind, width)
    edges = np.arange((pixels + 2 * MARGIN) * SUPERSAMPLE + 1) / SUPERSAMPLE - MARGIN
    below = np.interp(edges[None, :] - (np.arange(pixels)[:, None] + 0.5), x, cdf, left=0.0, right=1.0)
    return np.diff(below, axis=1)


def analytic_truth(mi, scene, settings) -> np.ndarray:
    """Mitsuba's Whitted render of `scene` (see the module's note): (height, width, 3) linear RGB."""
    from tracer import with_settings
    wide_w, wide_h = ((n + 2 * MARGIN) * SUPERSAMPLE for n in (settings.width, settings.height))
    msc, integrator = mw.load(mi, _widened(scene, settings.width, settings.height),
                              with_settings(settings, width=wide_w, height=wide_h, min_contribution=0.0))
    subpixels = mw.render_mean(mi, msc, integrator, TRUTH_SPP, TRUTH_PASS_SPP, TRUTH_SEED)
    rows = _filter_weights(settings.height, settings.pixel_filter, settings.filter_width)
    columns = _filter_weights(settings.width, settings.pixel_filter, settings.filter_width)
    return np.einsum("yi,ijc,xj->yxc", rows, subpixels, columns)


def check_truth(mi) -> dict:
    """The truth's filtering checked against the float64 reference at the engine's pixel filter:
    tests/scenes/whitted.json at CHECK_SIZE with every roughness at least CHECK_ROUGHNESS (a sharp
    highlight of a point light is a few pixels that no sample count converges), sRGB RMSE."""
    from tests.bench.equal_quality import rmse
    from tracer import load_scene, with_settings
    from tracer.reference import render_reference
    scene, settings = load_scene(ROOT / "tests" / "scenes" / "whitted.json")
    for material in scene.materials:
        material.roughness = max(material.roughness, CHECK_ROUGHNESS)
    settings = with_settings(settings, width=CHECK_SIZE[0], height=CHECK_SIZE[1], specular="ggx",
                             pixel_filter="blackman-harris", filter_width=1.5, min_contribution=0.0)
    reference = render_reference(scene, with_settings(settings, spp=CHECK_SPP)).image
    return {"scene": "whitted.json", "size": list(CHECK_SIZE), "roughness_at_least": CHECK_ROUGHNESS,
            "reference_spp": CHECK_SPP, "srgb_rmse": rmse(analytic_truth(mi, scene, settings), reference)}


# ---- Blender side ---------------------------------------------------------------------------------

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
    engine_defaults(scene, PANEL)
    return scene


def engine_defaults(scene, names):
    """The engine panel's defaults for the settings `names`, whatever the .blend stores; the settings."""
    props = scene.whitted_gl
    for name in names:
        setattr(props, name, props.bl_rna.properties[name].default)
    return props


def _uv_sphere(radius: float, segments: int, rings: int, theta_max: float = math.pi):
    """Vertices and faces of a UV sphere about the origin (poles on z), or of its polar cap up to
    theta_max, wound counter-clockwise seen from outside."""
    full = theta_max >= math.pi - 1e-9
    thetas = np.linspace(0.0, theta_max, rings + 1)[1:]
    thetas = thetas[:-1] if full else thetas
    phis = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    t, p = np.meshgrid(thetas, phis, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    verts = np.vstack([[0.0, 0.0, 1.0], ring] + ([[0.0, 0.0, -1.0]] if full else [])) * radius

    def at(i, j):
        return 1 + i * segments + (j % segments)
    faces = [(0, at(0, j), at(0, j + 1)) for j in range(segments)]
    faces += [(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1))
              for i in range(len(thetas) - 1) for j in range(segments)]
    if full:
        bottom = len(verts) - 1
        faces += [(bottom, at(len(thetas) - 1, j + 1), at(len(thetas) - 1, j)) for j in range(segments)]
    return verts, faces


def refine_spheres(bpy, segments: int = 192, cap_segments: int = 512, cap_rings: int = 600,
                   cap_angle: float = 0.2) -> int:
    """Replace every sphere-shaped mesh by a fine UV sphere (ground spheres, radius > 100: a polar cap of
    cap_angle rad, which holds all that is seen of them) and give geometry-nodes ico spheres 6 subdivisions.
    Run after the tracer's export (which fits spheres to whole meshes). Returns how many were changed."""
    changed = 0
    for mesh in list(bpy.data.meshes):
        n = len(mesh.vertices)
        if n < 12:
            continue
        co = np.empty(n * 3)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        center = 0.5 * (co.min(axis=0) + co.max(axis=0))
        distance = np.linalg.norm(co - center, axis=1)
        radius = float(distance.max())
        if radius <= 0.0 or distance.min() < 0.99 * radius:
            continue
        if radius > 100.0:
            verts, faces = _uv_sphere(radius, cap_segments, cap_rings, cap_angle)
        else:
            verts, faces = _uv_sphere(radius, segments, segments // 2)
        materials = list(mesh.materials)
        mesh.clear_geometry()
        mesh.from_pydata([tuple(v) for v in verts + center], [], faces)
        mesh.polygons.foreach_set("use_smooth", [True] * len(mesh.polygons))
        mesh.update()
        mesh.materials.clear()
        for material in materials:
            mesh.materials.append(material)
        changed += 1
    for tree in bpy.data.node_groups:
        for node in tree.nodes:
            if node.bl_idname == "GeometryNodeMeshIcoSphere":
                node.inputs["Subdivisions"].default_value = 6
                changed += 1
    return changed


def whitted_world(scene) -> None:
    """The world seen only by camera rays and singular paths: Background strength x max(Is Camera Ray,
    Is Singular Ray). Light sampling of the world and rough glossy bounces then see black."""
    tree = scene.world.node_tree
    background = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    path = tree.nodes.new("ShaderNodeLightPath")
    either = tree.nodes.new("ShaderNodeMath")
    either.operation = "MAXIMUM"
    strength = tree.nodes.new("ShaderNodeMath")
    strength.operation = "MULTIPLY"
    strength.inputs[1].default_value = background.inputs["Strength"].default_value
    tree.links.new(path.outputs["Is Camera Ray"], either.inputs[0])
    tree.links.new(path.outputs["Is Singular Ray"], either.inputs[1])
    tree.links.new(either.outputs[0], strength.inputs[0])
    tree.links.new(strength.outputs[0], background.inputs["Strength"])


def no_specular_layer(bpy) -> None:
    """Specular IOR Level 0 on every dielectric, opaque Principled BSDF: no specular layer at all."""
    for material in bpy.data.materials:
        if material.node_tree is None:
            continue
        for node in material.node_tree.nodes:
            if (node.bl_idname == "ShaderNodeBsdfPrincipled" and node.inputs["Metallic"].default_value < 0.5
                    and node.inputs["Transmission Weight"].default_value == 0.0):
                node.inputs["Specular IOR Level"].default_value = 0.0


def metal_tints(bpy) -> list:
    tints = []
    for material in bpy.data.materials:
        for node in (material.node_tree.nodes if material.node_tree else []):
            if node.bl_idname == "ShaderNodeBsdfPrincipled" and node.inputs["Metallic"].default_value >= 0.5:
                tints.append({"material": material.name,
                              "specular_tint": list(node.inputs["Specular Tint"].default_value)[:3]})
    return tints


def _cycles(bpy, bu, scene, samples: int) -> tuple[np.ndarray, float, float]:
    scene.cycles.samples = samples
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return bu.read_render_result(scene), wall, cpu


def _export(bpy):
    from addon import export
    return export.export_scene(bpy.context.evaluated_depsgraph_get())


# ---- fronts and crossings -------------------------------------------------------------------------

def _pareto(points: list[dict], key: str, time_key: str = "wall_s") -> list[int]:
    """Indices of the points no other point beats in both time and error (by `key`)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][time_key], points[i][key]))
    front, best = [], np.inf
    for i in order:
        if points[i][key] < best:
            front.append(i)
            best = points[i][key]
    return front


def time_to_error(error: float, curve: list[dict], key: str, time_key: str) -> tuple[float, int] | None:
    """The time (`time_key`) along `curve` (points by increasing samples) to reach `error` (`key`), log-log
    interpolated between the first pair that brackets it, and the index of that pair's first point; None
    outside the curve."""
    for i, (a, b) in enumerate(zip(curve, curve[1:])):
        if a[key] >= error >= b[key]:
            f = (math.log(error) - math.log(a[key])) / (math.log(b[key]) - math.log(a[key]))
            return math.exp(math.log(a[time_key]) + f * (math.log(b[time_key]) - math.log(a[time_key]))), i
    return None


def _speedup(point: dict, curve: list[dict], key: str) -> dict:
    """Cycles' time to the point's error over the point's. Where the point's error is below Cycles' whole
    curve, Cycles' most samples over the point's time: a lower bound (`lower_bound`)."""
    below = point[key] < min(p[key] for p in curve)
    out = {}
    for time_key in ("wall_s", "cpu_s"):
        reached = time_to_error(point[key], curve, key, time_key)
        t = max(p[time_key] for p in curve) if below else (reached[0] if reached else None)
        out[time_key] = t / point[time_key] if t else None
    out["lower_bound"] = below
    return out


# ---- one scene ------------------------------------------------------------------------------------

def _settings_list(defaults):
    from tracer import with_settings
    out = [("defaults", None, defaults)]
    for field, values in SWEEPS.items():
        for value in values:
            if getattr(defaults, field) != value:
                out.append((field, value, with_settings(defaults, **{field: value})))
    for combo in COMBOS:
        if any(getattr(defaults, k) != v for k, v in combo.items()):
            out.append(("spp x shadow", f"{combo['spp']}x{combo['shadow_samples']}", with_settings(defaults, **combo)))
    return out


def _timed_tracer(renderer, scene, settings_list):
    images, runs = {}, {i: [] for i in range(len(settings_list))}
    for i, (_, _, settings) in enumerate(settings_list):   # compile outside the timed runs
        images[i] = renderer.render(scene, settings).image
    for _ in range(TRACER_REPEATS):                         # interleaved: load hits every setting alike
        for i, (_, _, settings) in enumerate(settings_list):
            runs[i].append(renderer.render(scene, settings).stats)
    times = [{"wall_s": statistics.median(s["render_ms"] for s in runs[i]) / 1e3,
              "cpu_s": statistics.median(s["cpu_ms"] for s in runs[i]) / 1e3, "rays": runs[i][0]["rays"]}
             for i in range(len(settings_list))]
    return images, times


class CyclesReferences(NamedTuple):
    """Cycles' renders the errors are measured against or budgeted with."""
    as_blend: np.ndarray          # the .blend as it is (coarse meshes, the world lighting rough glossy lobes)
    fine_full_world: np.ndarray   # fine meshes, the full world, at BUDGET_SAMPLES
    converged: np.ndarray         # fine meshes, the Whitted world, at CONVERGED_SAMPLES (TRUTH_VARIANT)
    converged_wall: float
    cache: Path                   # where `converged` is cached
    truth_budget: np.ndarray      # as `converged`, at BUDGET_SAMPLES


def _blend_as_is(name: str, bpy, bu, scene) -> np.ndarray:
    """The .blend as it is, for the budget: cached."""
    blend_cache = RESULTS / f"speed_vs_accuracy_{name}_blend_cycles.npz"
    if blend_cache.exists() and np.load(blend_cache)["image"].shape[1] == WIDTH:
        return np.load(blend_cache)["image"]
    as_blend, wall, _ = _cycles(bpy, bu, scene, CONVERGED_SAMPLES)
    np.savez_compressed(blend_cache, image=as_blend.astype(np.float32), wall_s=wall, samples=CONVERGED_SAMPLES,
                        variant="the .blend as it is", blender=bpy.app.version_string)
    return as_blend


def _converged_cycles(name: str, bpy, bu, scene, log) -> tuple[np.ndarray, float, Path]:
    """Cycles at CONVERGED_SAMPLES of TRUTH_VARIANT and its wall time, cached, and the cache's path."""
    cache = RESULTS / f"speed_vs_accuracy_{name}_cycles.npz"
    cached = np.load(cache) if cache.exists() else None
    if (cached is not None and cached["image"].shape[1] == WIDTH and "variant" in cached
            and str(cached["variant"]) == TRUTH_VARIANT and int(cached["samples"]) == CONVERGED_SAMPLES):
        return cached["image"], float(cached["wall_s"]), cache
    log(f"  {name}: converged Cycles, {CONVERGED_SAMPLES} samples")
    converged_cycles, converged_wall, _ = _cycles(bpy, bu, scene, CONVERGED_SAMPLES)
    np.savez_compressed(cache, image=converged_cycles.astype(np.float32), wall_s=converged_wall,
                        samples=CONVERGED_SAMPLES, variant=TRUTH_VARIANT, blender=bpy.app.version_string)
    return converged_cycles, converged_wall, cache


def cycles_references(name: str, bpy, bu, scene, log) -> CyclesReferences:
    """Cycles' references, in this order: the .blend as it is, then with fine spheres, then the Whitted world."""
    as_blend = _blend_as_is(name, bpy, bu, scene)
    refine_spheres(bpy)
    fine_full_world, _, _ = _cycles(bpy, bu, scene, BUDGET_SAMPLES)
    whitted_world(scene)
    converged, converged_wall, cache = _converged_cycles(name, bpy, bu, scene, log)
    truth_budget, _, _ = _cycles(bpy, bu, scene, BUDGET_SAMPLES)
    return CyclesReferences(as_blend, fine_full_world, converged, converged_wall, cache, truth_budget)


def model_truth(name: str, tracer_scene, defaults, log):
    """The float64 reference at MODEL_WIDTH: its settings (before MODEL_TRUTH), its image and its time."""
    from tracer import with_settings
    from tracer.reference import render_reference
    model_settings = with_settings(defaults, width=MODEL_WIDTH, height=round(MODEL_WIDTH * defaults.height / defaults.width))
    start = time.perf_counter()
    model = render_reference(tracer_scene, with_settings(model_settings, **MODEL_TRUTH)).image
    model_truth_s = time.perf_counter() - start
    log(f"  {name}: model truth {model_truth_s:.1f} s")
    return model_settings, model, model_truth_s


def tracer_points_of(renderer, tracer_scene, settings_list, model_settings, physical, model):
    """Every setting timed at full size (error against the physical truth) and at the model truth's size
    (error against it): the points, and the full-size images."""
    from tracer import with_settings
    images, times = _timed_tracer(renderer, tracer_scene, settings_list)
    small_list = [(f, v, with_settings(s, width=model_settings.width, height=model_settings.height))
                  for f, v, s in settings_list]
    small_images, small_times = _timed_tracer(renderer, tracer_scene, small_list)
    tracer_points = []
    for i, (field, value, settings) in enumerate(settings_list):
        e = errors(images[i], physical=physical)
        m = errors(small_images[i], model=model)
        tracer_points.append({"sweep": field, "value": value, **times[i], **e, **m,
                              "model_wall_s": small_times[i]["wall_s"], "model_cpu_s": small_times[i]["cpu_s"],
                              "settings": {k: getattr(settings, k) for k in ("spp", "max_depth", "min_contribution",
                                                                             "shadow_samples", "specular")}})
    return tracer_points, images


def cycles_curve(bpy, bu, scene, renderer, tracer_scene, defaults, physical) -> tuple[list[dict], list[dict]]:
    """Cycles' curve (median times, the first run's errors); a tracer-defaults run beside every Cycles run."""
    cycles_runs = {s: [] for s in CYCLES_SAMPLES}
    paired = []
    for repeat in range(CYCLES_REPEATS):
        for samples in CYCLES_SAMPLES:
            if repeat and samples > 64:
                continue
            image, wall, cpu = _cycles(bpy, bu, scene, samples)
            stats = renderer.render(tracer_scene, defaults).stats
            cycles_runs[samples].append((image, wall, cpu))
            paired.append({"samples": samples, "cycles_wall_s": wall, "cycles_cpu_s": cpu,
                           "tracer_wall_s": stats["render_ms"] / 1e3, "tracer_cpu_s": stats["cpu_ms"] / 1e3})
    cycles_points = []
    for samples, runs in cycles_runs.items():
        cycles_points.append({"samples": samples, "wall_s": statistics.median(r[1] for r in runs),
                              "cpu_s": statistics.median(r[2] for r in runs), **errors(runs[0][0], physical=physical)})
    return cycles_points, paired


def defaults_vs_cycles(tracer_points, cycles_points, paired, error_front) -> dict:
    """The engine's defaults against Cycles at 16 and 64 samples, and the speed-ups at equal quality."""
    default = tracer_points[0]
    c16 = next(p for p in cycles_points if p["samples"] == 16)
    c64 = next(p for p in cycles_points if p["samples"] == 64)
    pairs16 = [p for p in paired if p["samples"] == 16]
    ratio16 = statistics.median(p["cycles_wall_s"] / p["tracer_wall_s"] for p in pairs16)
    ratio16_cpu = statistics.median(p["cycles_cpu_s"] / p["tracer_cpu_s"] for p in pairs16)
    return {
        "error": default["error"], "flip": default["flip"], "wall_s": default["wall_s"], "cpu_s": default["cpu_s"],
        "cycles_16": {k: c16[k] for k in ("error", "flip", "wall_s", "cpu_s")},
        "cycles_64": {k: c64[k] for k in ("error", "flip", "wall_s", "cpu_s")},
        "beats_cycles_16_error": default["error"] < c16["error"],
        "beats_cycles_16_flip": default["flip"] < c16["flip"],
        "cycles16_time_over_tracer_time_paired": {"wall": ratio16, "cpu": ratio16_cpu},
        "under_1_50_of_cycles16_time": ratio16 > 50,
        "equal_quality_speedup": {"relative_mse": _speedup(default, cycles_points, "error"),
                                  "flip": _speedup(default, cycles_points, "flip")},
        "equal_quality_speedup_on_front": [
            {"sweep": tracer_points[i]["sweep"], "value": tracer_points[i]["value"],
             "error": tracer_points[i]["error"], "wall_s": tracer_points[i]["wall_s"],
             **{f"speedup_{t}": v for t, v in _speedup(tracer_points[i], cycles_points, "error").items()}}
            for i in error_front],
        "equal_quality_note": "Cycles' time to the tracer's error / the tracer's time; lower_bound: the "
                              "tracer's error is below Cycles' whole 1..1024-sample curve (Cycles' 1024 "
                              "samples' time over the tracer's); None: above it",
    }


def measure_scene(name: str, bpy, bu, mi, log) -> dict:
    from tracer import Renderer
    from tracer.reference_bsdf import SINGULAR_ALPHA2

    scene = _open(bpy, bu, name)
    exported = _export(bpy)
    defaults = exported.settings
    tracer_scene = exported.scene
    tints = metal_tints(bpy)
    bu.use_cycles_whitted(scene, defaults.max_depth)
    with Renderer() as renderer:
        cycles = cycles_references(name, bpy, bu, scene, log)
        start = time.perf_counter()
        physical = analytic_truth(mi, tracer_scene, defaults)
        physical_wall = time.perf_counter() - start
        log(f"  {name}: Mitsuba truth {physical_wall:.1f} s")
        model_settings, model, model_truth_s = model_truth(name, tracer_scene, defaults, log)
        tracer_points, images = tracer_points_of(renderer, tracer_scene, _settings_list(defaults), model_settings,
                                                 physical, model)
        cycles_points, paired = cycles_curve(bpy, bu, scene, renderer, tracer_scene, defaults, physical)
        log(f"  {name}: Cycles curve done")
        budget_result = budget(name, bpy, bu, scene, renderer, tracer_scene, defaults, cycles.converged,
                               cycles.truth_budget, cycles.as_blend, cycles.fine_full_world, images[0], tints,
                               SINGULAR_ALPHA2)
        fronts = {key: _pareto(tracer_points, key) for key in ("error", "flip")}
        fronts.update({key: _pareto(tracer_points, key, "model_wall_s") for key in ("error_model", "flip_model")})
        return {
            "scene": name, "resolution": list(physical.shape[1::-1]), "model_resolution": [model_settings.width, model_settings.height],
            "spheres": len(tracer_scene.spheres),
            "engine_defaults": {k: getattr(defaults, k) for k in ("spp", "adaptive_spp", "adaptive_threshold",
                                                                  "max_depth", "min_contribution", "shadow_samples",
                                                                  "specular", "pixel_filter", "filter_width")},
            "physical_truth": {"renderer": "mitsuba", "variant": mw.VARIANT,
                               "integrator": "whitted_bench (tests/bench/mitsuba_whitted.py)",
                               "spp_per_subpixel": TRUTH_SPP, "supersample": SUPERSAMPLE, "margin_px": MARGIN,
                               "pixel_filter": [defaults.pixel_filter, defaults.filter_width], "wall_s": physical_wall},
            "converged_cycles": {"samples": CONVERGED_SAMPLES, "variant": TRUTH_VARIANT, "wall_s": cycles.converged_wall,
                                 "cache": cycles.cache.name},
            "converged_cycles_vs_physical_truth": {"error": relative_mse(cycles.converged, physical),
                                                   "flip": mean_flip(cycles.converged, physical)},
            "model_truth": {**MODEL_TRUTH, "wall_s": model_truth_s},
            "cycles": cycles_points, "tracer": tracer_points, "pareto_front": fronts, "paired_runs": paired,
            "error_budget": budget_result,
            "defaults_vs_cycles": defaults_vs_cycles(tracer_points, cycles_points, paired, fronts["error"]),
        }


def budget(name, bpy, bu, scene, renderer, tracer_scene, defaults, physical, truth_budget, as_blend,
           fine_full_world, defaults_image, tints, singular_alpha2) -> dict:
    """The bias of the converged tracer against converged Cycles (`physical` here), and what each cause
    adds or removes, one at a time. Cycles variants at BUDGET_SAMPLES (their noise: `cycles_noise`)."""
    from tracer import with_settings
    converged_settings = with_settings(defaults, **CONVERGED_TRACER)
    converged = renderer.render(tracer_scene, converged_settings).image
    base = relative_mse(converged, physical)
    out = {"converged_tracer": {**CONVERGED_TRACER, "max_depth": defaults.max_depth},
           "bias_converged_tracer": base, "flip_converged_tracer": mean_flip(converged, physical),
           "cycles_noise": relative_mse(truth_budget, physical)}
    causes = {}
    causes["tracer noise at the defaults (defaults vs converged tracer)"] = relative_mse(defaults_image, physical) - base
    causes[".blend's tessellated spheres in Cycles (32x16 UV meshes) and the world lighting rough glossy"] = \
        relative_mse(converged, as_blend) - relative_mse(converged, truth_budget)
    causes["world lighting rough glossy lobes in Cycles (fine meshes)"] = \
        relative_mse(converged, fine_full_world) - relative_mse(converged, truth_budget)
    singular = copy.deepcopy(tracer_scene)
    for material in singular.materials:
        if material.roughness ** 4 <= singular_alpha2:
            material.roughness = 0.004  # just above Cycles' threshold: the lobe is evaluated (alpha clamped to 1e-3)
    causes["smooth-surface GGX highlight evaluated (the fixed singular lobe)"] = \
        relative_mse(renderer.render(singular, converged_settings).image, physical) - base
    causes["box pixel filter instead of Cycles' Blackman-Harris 1.5 px"] = \
        relative_mse(renderer.render(tracer_scene, with_settings(converged_settings, pixel_filter="box")).image,
                     physical) - base
    causes["max depth 12 instead of Cycles' bounces + 1"] = \
        relative_mse(renderer.render(tracer_scene, with_settings(converged_settings, max_depth=12)).image,
                     physical) - base
    causes["Phong instead of GGX highlights"] = \
        relative_mse(renderer.render(tracer_scene, with_settings(converged_settings, specular="phong")).image,
                     physical) - base
    # The Principled dielectric specular layer (highlight, layering, multiple scattering, glossy
    # interreflection): switched off on both sides.
    no_specular_layer(bpy)
    cycles_plain, _, _ = _cycles(bpy, bu, scene, BUDGET_SAMPLES)
    flat = copy.deepcopy(tracer_scene)
    for material in flat.materials:
        if material.fresnel == "dielectric" and material.kt == 0.0:
            material.ks = material.kr = 0.0
    residual = relative_mse(renderer.render(flat, converged_settings).image, cycles_plain) - out["cycles_noise"]
    causes["Principled dielectric specular layer vs the tracer's (error left when both drop it: residual below)"] = \
        base - out["cycles_noise"] - residual
    out["residual_without_specular_layer"] = residual
    causes["metals: Cycles' F82-tint vs the tracer's Schlick"] = 0.0
    out["metal_tints"] = tints
    out["metal_note"] = ("F82-tint with a white Specular Tint is Schlick exactly (Hoffman's tint term vanishes); "
                         "every metal here has a white tint, so this term is 0 by construction")
    out["causes_delta_relative_mse"] = causes
    out["note"] = ("Each cause: the change of the converged tracer's relative MSE when that cause alone is put back "
                   "(tessellation, world, singular lobe, filter, depth, Phong) or the part of the bias it explains "
                   "(specular layer). Deltas are not exactly additive.")
    return out


# ---- chart ----------------------------------------------------------------------------------------

def chart(results: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [("error", "wall_s", "relative MSE vs Mitsuba truth"), ("flip", "wall_s", "mean FLIP vs Mitsuba truth"),
            ("error_model", "model_wall_s", "relative MSE vs float64 reference"),
            ("flip_model", "model_wall_s", "mean FLIP vs float64 reference")]
    fig, axes = plt.subplots(len(rows), len(results), figsize=(5.2 * len(results), 3.6 * len(rows)), squeeze=False)
    colors = {"defaults": "black", "max_depth": "tab:blue", "min_contribution": "tab:orange", "spp": "tab:green",
               "shadow_samples": "tab:purple", "specular": "tab:brown", "spp x shadow": "tab:olive"}
    for column, result in enumerate(results):
        for row, (key, time_key, label) in enumerate(rows):
            ax = axes[row][column]
            points = result["tracer"]
            if key in ("error", "flip"):
                cyc = result["cycles"]
                ax.plot([p["wall_s"] for p in cyc], [p[key] for p in cyc], "-o", color="tab:red", ms=3,
                        label="Cycles 1..1024 samples")
                for p in cyc:
                    ax.annotate(str(p["samples"]), (p["wall_s"], p[key]), fontsize=6, color="tab:red")
            for sweep, color in colors.items():
                chosen = [p for p in points if p["sweep"] == sweep]
                if chosen:
                    ax.scatter([p[time_key] for p in chosen], [max(p[key], 1e-9) for p in chosen], s=12 if sweep != "defaults" else 40,
                               color=color, marker="o" if sweep != "defaults" else "*", label=f"tracer: {sweep}", zorder=3)
            front = sorted((points[i] for i in result["pareto_front"][key]), key=lambda p: p[time_key])
            ax.plot([p[time_key] for p in front], [max(p[key], 1e-9) for p in front], "--", color="grey", lw=1,
                    label="tracer Pareto front")
            ax.set_xscale("log")
            ax.set_yscale("log")
            size = result["resolution"] if time_key == "wall_s" else result["model_resolution"]
            ax.set(xlabel=f"wall time per frame (s), {size[0]}x{size[1]}", ylabel=label, title=result["scene"])
            ax.grid(True, which="major", lw=0.3)
            if column == 0 and row in (0, 2):
                ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    mi, _, _ = mw.import_mitsuba()      # first: Dr.Jit must see DRJIT_LIBLLVM_PATH before it loads
    RESULTS.mkdir(parents=True, exist_ok=True)
    bpy, bu = _blender()

    def log(message):
        print(message, flush=True)
    truth_check = check_truth(mi)
    log(f"truth check: sRGB RMSE {truth_check['srgb_rmse']:.4f} against the float64 reference")
    results = [measure_scene(name, bpy, bu, mi, log) for name in SCENES]
    (RESULTS / "speed_vs_accuracy.json").write_text(json.dumps({
        "note": __doc__, "blender": bpy.app.version_string, "truth_check": truth_check, "scenes": results},
        indent=1, default=float) + "\n")
    chart(results, RESULTS / "speed_vs_accuracy.png")
    for r in results:
        d = r["defaults_vs_cycles"]
        print(f"{r['scene']:10} defaults: relMSE {d['error']:.3g} FLIP {d['flip']:.3g} (Cycles 16: {d['cycles_16']['error']:.3g}, "
              f"{d['cycles_16']['flip']:.3g}), Cycles-16 / tracer time {d['cycles16_time_over_tracer_time_paired']}, "
              f"equal-quality speed-up {d['equal_quality_speedup']}")


if __name__ == "__main__":
    main()
