"""Benchmark (issue 27): the world's light against Cycles, and its error against world samples and cost.

Scenes: random diffuse spheres (one scene also a glossy Principled sphere, roughness 0.4) under a uniform
grey world of 0.3 and one point light of zero size: smooth UV spheres of 64 x 32, 64 x 48 pixels.
* Cycles: CPU, no bounces (max bounces 0: direct light only, tests/addon/blender_util.py
  use_cycles_whitted with depth 1), CYCLES_SAMPLES samples, no denoising, fixed seed: the truth.
* Tracer: the WHITTED_GL engine through bpy.ops.render.render, depth 1, SAMPLES camera samples, and world
  samples (the engine's Shadow Samples, one shadow ray each) along WORLD_SAMPLES.
* Error: over RGB and the pixels the spheres cover (transparent film), the mean ratio ours / Cycles and
  the relative RMSE, sqrt(mean((ours - Cycles)^2)) / mean(Cycles). Cost: the tracer's CPU time (its stats' cpu_ms: tracing and read-back).

Writes results/world.json and results/world.png (relative RMSE and CPU time against world samples) and
prints the table docs/benchmarks.md shows (tests/bench/report.py). Asserts no time.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "tests" / "bench" / "results"
WORLD_GREY = 0.3
WIDTH, HEIGHT = 64, 48
CYCLES_SAMPLES = 768
SAMPLES = 16
WORLD_SAMPLES = (1, 2, 4, 8, 16)
SCENES = {"diffuse-1": (1, False), "diffuse-2": (2, False), "glossy": (3, True)}   # name: (seed, glossy)


def world_scene(bpy, bu, seed: int, glossy: bool):
    """Five random diffuse spheres (the first Principled glossy where `glossy`), a point light of zero size,
    a camera and a uniform grey world lit for Diffuse rays."""
    from blend_scenes.build import node_material
    rng = np.random.default_rng(seed)
    scene = bu.empty_scene()
    bu.set_resolution(scene, WIDTH, HEIGHT)
    world = bu.black_world(scene)
    for node in world.node_tree.nodes:
        if node.bl_idname == "ShaderNodeBackground":
            node.inputs["Color"].default_value = (WORLD_GREY, WORLD_GREY, WORLD_GREY, 1.0)
            node.inputs["Strength"].default_value = 1.0
    world.cycles_visibility.diffuse = True
    for i in range(5):
        if glossy and i == 0:
            material, shader, _ = node_material("glossy", "ShaderNodeBsdfPrincipled")
            shader.inputs["Base Color"].default_value = (0.2, 0.3, 0.6, 1.0)
            shader.inputs["Roughness"].default_value = 0.4
        else:
            material = bu.diffuse_material(f"diffuse{i}", tuple(rng.uniform(0.3, 0.9, 3)))
        center = (rng.uniform(-1.6, 1.6), rng.uniform(-1.0, 1.0), rng.uniform(-0.7, 0.7))
        obj = bu.add_sphere(scene, center, float(rng.uniform(0.5, 1.1)), material, f"Sphere{i}", 64, 32)
        for polygon in obj.data.polygons:
            polygon.use_smooth = True
    bu.add_camera(scene, (0, -9, 3), (0, 0, 0), lens=60)
    scene.render.film_transparent = True   # the errors count the spheres' pixels, not the background's
    light = bpy.data.lights.new("Light", "POINT")
    light.energy, light.shadow_soft_size = 300.0, 0.0
    obj = bpy.data.objects.new("Light", light)
    scene.collection.objects.link(obj)
    obj.location = tuple(rng.uniform(-3.0, 3.0, 2)) + (4.0,)
    return scene


def errors(ours: np.ndarray, cycles: np.ndarray) -> dict:
    """The mean ratio ours / Cycles and the relative RMSE, over RGB and the pixels that Cycles' spheres
    cover (transparent film: alpha)."""
    covered = cycles[..., 3] > 0.5
    ours, cycles = ours[covered, :3].astype(np.float64), cycles[covered, :3].astype(np.float64)
    return {"mean_ratio": float(ours.mean() / cycles.mean()),
            "relative_rmse": float(np.sqrt(np.mean((ours - cycles) ** 2)) / cycles.mean())}


def render_cycles(bu, scene, samples: int = CYCLES_SAMPLES) -> np.ndarray:
    bu.use_cycles_whitted(scene, max_depth=1, samples=samples)
    return bu.render(scene)


def render_ours(bu, scene, world_samples: int, samples: int = SAMPLES) -> tuple[np.ndarray, dict]:
    """The WHITTED_GL render at depth 1 with `world_samples` shadow samples; the image and its stats."""
    scene.render.engine = "WHITTED_GL"
    settings = scene.whitted_gl
    settings.samples, settings.shadow_samples, settings.max_depth = samples, world_samples, 1
    image, _, stats = bu.render_recorded(scene)
    return image, stats


def measure(bpy, bu) -> dict:
    rows = {}
    for name, (seed, glossy) in SCENES.items():
        scene = world_scene(bpy, bu, seed, glossy)
        cycles = render_cycles(bu, scene)
        rows[name] = []
        for count in WORLD_SAMPLES:
            image, stats = render_ours(bu, scene, count)
            rows[name].append({"world_samples": count, "cpu_ms": stats["cpu_ms"], **errors(image, cycles)})
            print(f"{name:10s} world samples {count:3d}: ratio {rows[name][-1]['mean_ratio']:.4f}, "
                  f"relative RMSE {rows[name][-1]['relative_rmse']:.4f}, CPU {stats['cpu_ms']:.0f} ms")
    return {"size": [WIDTH, HEIGHT], "samples": SAMPLES, "cycles_samples": CYCLES_SAMPLES,
            "world": WORLD_GREY, "scenes": rows}


def chart(results: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figure, (error_axis, cost_axis) = plt.subplots(1, 2, figsize=(9, 3.6))
    for name, rows in results["scenes"].items():
        counts = [row["world_samples"] for row in rows]
        error_axis.plot(counts, [row["relative_rmse"] for row in rows], "o-", label=name)
        cost_axis.plot(counts, [row["cpu_ms"] for row in rows], "o-", label=name)
    for axis, label in ((error_axis, "relative RMSE against Cycles"), (cost_axis, "tracer CPU time (ms)")):
        axis.set_xscale("log", base=2)
        axis.set_xlabel(f"world samples per camera sample ({results['samples']} camera samples)")
        axis.set_ylabel(label)
        axis.grid(True, which="both", alpha=0.3)
    error_axis.axhline(0.05, color="grey", linestyle="--", linewidth=1)
    error_axis.legend()
    figure.suptitle(f"World light {results['world']} against Cycles (no bounces, "
                    f"{results['cycles_samples']} samples), {results['size'][0]}x{results['size'][1]}")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def main() -> None:
    sys.path.insert(0, str(ROOT / "tests" / "addon"))
    import bpy

    import blender_util as bu
    from addon import register
    if not hasattr(bpy.types.Scene, "whitted_gl"):
        register()
    results = measure(bpy, bu)
    (RESULTS / "world.json").write_text(json.dumps(results, indent=1) + "\n")
    chart(results, RESULTS / "world.png")


if __name__ == "__main__":
    main()
