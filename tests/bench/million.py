"""Benchmark (issue 23): a million spheres. BVH build time, tree quality and render time against the sphere
count, today's builder beside the binned-SAH builder it replaced; and a 1,000,000-point cloud through Blender,
the engine's F12 beside Cycles'.

* Trees: random clouds of 10^3 ... 5 x 10^6 spheres in a cube and sphereflake levels 3 ... 7 (820 ... 5,380,840
  spheres). Each tree is built by tracer.bvh_build.build_bvh and by the binned-SAH builder of BASELINE (its
  tracer/bvh.py read from git, so the old code is measured, not kept), timed in CPU and wall seconds, with its
  surface-area cost (BVH.cost). Up to RENDER_MAX spheres each tree renders the case at 640x480, one sample,
  depth 5 (tracer.renderer's builder swapped while each tree's renderer builds it), old and new alternating
  RENDER_ROUNDS times; the figure is each tree's least CPU time, and the two must trace the same rays (but
  for ties: RAYS_TOLERANCE).
* Haines' level 8 (48,427,561 spheres) in a fresh process: generation, BVH build (CPU and wall seconds), the
  first render at 256x256, one sample (the renderer builds and lays out its tree, packs and uploads the
  scene), a second render (the tree cached), and the process's peak resident memory.
* Point cloud: a mesh of POINTS random vertices in a cube made points by geometry nodes (Mesh to Points,
  radius POINT_RADIUS), one sun, 640x480. The WHITTED_GL engine renders it by bpy.ops.render.render at the
  engine's defaults (export, BVH build and tracing included; the first render, which builds the BVH, and a
  second with the tree cached), then Cycles at 16 samples (CPU, the same scene). Wall and CPU seconds of the
  render operator.
Writes results/million.json and million.png and prints a table. Asserts no time.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import matplotlib
import numpy as np

from tracer import Camera, Material, RenderSettings, Renderer, Scene, Spheres, SunLight, World, renderer
from tracer.bvh_build import build_bvh
from tracer.sphereflake import sphereflake

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
BASELINE = "05078af"            # the last landing with the binned-SAH builder
CLOUD_SIZES = (1_000, 10_000, 100_000, 1_000_000, 5_000_000)
FLAKE_LEVELS = (3, 4, 5, 6, 7)
RENDER_MAX = 1_100_000          # render both trees up to this many spheres
RENDER_ROUNDS = 3
# The trees must trace the same rays but for ties: where spheres touch exactly (the sphereflake's), a ray
# grazing the contact may be counted against either, in the order its tree offers them.
RAYS_TOLERANCE = 1e-5
POINTS, POINT_RADIUS = 1_000_000, 0.004


def baseline_builder():
    """build_bvh of BASELINE's tracer/bvh.py (numpy only), loaded from git."""
    source = subprocess.run(["git", "-C", str(ROOT), "show", f"{BASELINE}:tracer/bvh.py"], capture_output=True,
                            text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "baseline_bvh.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("baseline_bvh", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module   # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module.build_bvh


def cloud_scene(count: int, seed: int = 1) -> Scene:
    """``count`` spheres in a cube of side 2, sized to cover a fair part of the view."""
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-1.0, 1.0, (count, 3))
    radii = np.full(count, 0.6 / count ** (1 / 3))
    camera = Camera(position=np.array([0.0, -4.2, 1.2]), forward=np.array([0.0, 1.0, -0.28]), fov_deg=40.0)
    return Scene(camera, Spheres(centers, radii, np.zeros(count, dtype=np.int64)),
                 [Material(color=np.array([0.8, 0.6, 0.4]), ks=0.2)],
                 [SunLight(direction=np.array([-0.4, 0.5, -1.0]), strength=3.0)], World()).validate()


def cases():
    for count in CLOUD_SIZES:
        yield f"cloud {count:,}", lambda count=count: cloud_scene(count)
    for level in FLAKE_LEVELS:
        yield f"sphereflake {level}", lambda level=level: sphereflake(level)[0]


def timed_build(builder, scene: Scene) -> dict:
    wall, cpu = time.perf_counter(), time.process_time()
    tree = builder(scene.spheres.centers, scene.spheres.radii)
    return {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu, "cost": tree.cost,
            "nodes": tree.node_count}


def timed_renders(builders: dict, scene: Scene) -> dict:
    """Each builder's least CPU time over RENDER_ROUNDS alternating renders, each tree on a renderer of its
    own (whose cache keeps it) after one render that builds it and compiles, with its wall time and rays."""
    settings = RenderSettings(width=640, height=480, spp=1, max_depth=5, accel="bvh")
    best = {}
    tracer_renderers = {name: Renderer("compute") for name in builders}
    try:
        for name, builder in builders.items():
            with mock.patch.object(renderer, "build_bvh", builder):
                tracer_renderers[name].render(scene, settings)
        for _ in range(RENDER_ROUNDS):
            for name in builders:
                stats = tracer_renderers[name].render(scene, settings).stats
                if name not in best or stats["cpu_ms"] < best[name]["cpu_ms"]:
                    best[name] = {key: stats[key] for key in ("cpu_ms", "render_ms", "rays")}
    finally:
        for tracer_renderer in tracer_renderers.values():
            tracer_renderer.close()
    if abs(best["old"]["rays"] - best["new"]["rays"]) > RAYS_TOLERANCE * best["old"]["rays"]:
        sys.exit(f"the trees trace different rays ({best['old']['rays']:,} against {best['new']['rays']:,})")
    return best


def measure_trees() -> list[dict]:
    builders = {"old": baseline_builder(), "new": build_bvh}
    rows = []
    for name, make in cases():
        scene = make()
        row = {"case": name, "spheres": len(scene.spheres),
               "build": {key: timed_build(builder, scene) for key, builder in builders.items()}}
        if len(scene.spheres) <= RENDER_MAX:
            row["render"] = timed_renders(builders, scene)
        rows.append(row)
        print_tree_row(row)
    return rows


def print_tree_row(row: dict) -> None:
    build = row["build"]
    line = (f"{row['case']:>20} {row['spheres']:>10,}  build {build['old']['cpu_s']:7.2f} -> {build['new']['cpu_s']:6.2f}"
            f" CPU s  cost {build['old']['cost']:7.1f} -> {build['new']['cost']:7.1f}")
    if "render" in row:
        render = row["render"]
        line += f"  render {render['old']['cpu_ms']:7.0f} -> {render['new']['cpu_ms']:7.0f} CPU ms"
    print(line, flush=True)


# Runs in a fresh interpreter, so that its peak resident memory is the level-8 scene's alone.
LEVEL8 = """
import json, resource, sys, time
sys.path.insert(0, sys.argv[1])
from tracer import Renderer, with_settings
from tracer.bvh_build import build_bvh
from tracer.sphereflake import sphereflake
def timed(function):
    wall, cpu = time.perf_counter(), time.process_time()
    result = function()
    return result, {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}
(scene, settings), out = timed(lambda: sphereflake(8))
figures = {"spheres": len(scene.spheres), "generate": out}
tree, figures["build"] = timed(lambda: build_bvh(scene.spheres.centers, scene.spheres.radii))
figures["nodes"] = tree.node_count
del tree
settings = with_settings(settings, width=256, height=256, spp=1, accel="bvh")
with Renderer("compute") as renderer:
    for run in ("first_render", "second_render"):
        result, figures[run] = timed(lambda: renderer.render(scene, settings))
        figures[run].update({key: result.stats[key] for key in ("render_ms", "cpu_ms", "rays", "bvh_build_ms",
                                                                 "gpu_scene_bytes")})
figures["peak_rss_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20
print(json.dumps(figures))
"""


def measure_level8() -> dict:
    done = subprocess.run([sys.executable, "-c", LEVEL8, str(ROOT)], capture_output=True, text=True)
    if done.returncode != 0:   # recorded, not fatal: the other figures stand
        print(f"sphereflake 8 failed (exit {done.returncode}): {done.stderr.strip().splitlines()[-1:]}", flush=True)
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}"}
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"sphereflake 8: {figures['spheres']:,} spheres, build {figures['build']['wall_s']:.0f} s, first render "
          f"{figures['first_render']['wall_s']:.0f} s, second {figures['second_render']['wall_s']:.0f} s, "
          f"peak {figures['peak_rss_gib']:.1f} GiB", flush=True)
    return figures


def point_cloud_scene(bpy, bu):
    """The point-cloud case: POINTS random vertices made points by geometry nodes, one sun, a camera."""
    scene = bu.empty_scene()
    bu.set_resolution(scene, 640, 480)
    bu.add_camera(scene, (0.0, -4.2, 1.2), (0.0, 0.0, 0.0), lens=40.0)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.6, 0.3, 0.0)
    scene.collection.objects.link(sun)
    holder = bpy.data.objects.new("Points", bpy.data.meshes.new("Points"))
    holder.data.vertices.add(POINTS)
    holder.data.vertices.foreach_set("co", np.random.default_rng(1).uniform(-1, 1, 3 * POINTS).astype(np.float32))
    holder.data.materials.append(bu.diffuse_material("points", (0.8, 0.6, 0.4)))
    scene.collection.objects.link(holder)
    tree, group_input, output = bu.add_node_tree(holder, "Mesh to points")
    to_points = tree.nodes.new("GeometryNodeMeshToPoints")
    to_points.inputs["Radius"].default_value = POINT_RADIUS
    tree.links.new(group_input.outputs["Geometry"], to_points.inputs["Mesh"])
    tree.links.new(to_points.outputs["Points"], output.inputs["Geometry"])
    return scene


def timed_f12(bpy) -> dict:
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    return {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}


def measure_point_cloud() -> dict:
    from tests.bench import speed_vs_accuracy as sva
    bpy, bu = sva._blender()
    scene = point_cloud_scene(bpy, bu)
    scene.render.engine = "WHITTED_GL"
    first, cached = timed_f12(bpy), timed_f12(bpy)
    bu.use_cycles_whitted(scene, max_depth=5, samples=16)
    cycles = timed_f12(bpy)
    result = {"points": POINTS, "radius": POINT_RADIUS, "image": "640x480", "engine_first": first,
              "engine_cached_bvh": cached, "cycles_16": cycles,
              "cycles_over_engine_wall": cycles["wall_s"] / first["wall_s"]}
    print(f"point cloud {POINTS:,}: engine {first['wall_s']:.1f} s wall ({cached['wall_s']:.1f} s with the BVH "
          f"cached), Cycles 16 samples {cycles['wall_s']:.1f} s: Cycles/engine {result['cycles_over_engine_wall']:.2f}")
    return result


def chart(rows: list[dict]) -> None:
    figure, (build_axis, render_axis) = plt.subplots(1, 2, figsize=(12, 4.5))
    for kind, marker in (("cloud", "o"), ("sphereflake", "s")):
        picked = [row for row in rows if row["case"].startswith(kind)]
        n = [row["spheres"] for row in picked]
        for key, style in (("old", "--"), ("new", "-")):
            build_axis.loglog(n, [row["build"][key]["cpu_s"] for row in picked], marker + style,
                              label=f"{kind}, {'binned SAH (' + BASELINE + ')' if key == 'old' else 'PLOC'}")
            rendered = [row for row in picked if "render" in row]
            render_axis.loglog([row["spheres"] for row in rendered], [row["render"][key]["cpu_ms"] / 1e3 for row in rendered],
                               marker + style, label=f"{kind}, {'binned SAH' if key == 'old' else 'PLOC'} tree")
    build_axis.set(xlabel="spheres", ylabel="CPU seconds", title="BVH build")
    render_axis.set(xlabel="spheres", ylabel="CPU seconds per frame", title="640×480, 1 spp, depth 5")
    for axis in (build_axis, render_axis):
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(RESULTS / "million.png", dpi=110)
    plt.close(figure)


def main() -> None:
    with Renderer() as probe:
        results = {"device": probe.device, "baseline": BASELINE}
    RESULTS.mkdir(parents=True, exist_ok=True)
    for part, measure in (("trees", measure_trees), ("point_cloud", measure_point_cloud), ("level8", measure_level8)):
        results[part] = measure()
        (RESULTS / "million.json").write_text(json.dumps(results, indent=1) + "\n")   # each part as it ends
    chart(results["trees"])


if __name__ == "__main__":
    main()
