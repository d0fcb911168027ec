"""Benchmark (issue 12): Rendered mode's responsiveness on this machine, headless in bpy.

The viewport's own code path (addon/viewport.py: ``ViewportRender.sync`` from Blender's depsgraph
handler, as ``view_update`` is called, then ``update`` and ``advance`` per ``view_draw`` slice with its
25 ms budget) on a camera view whose frame fills a 960 x 540 region. Blender's own part of a redraw
(uploading the frame as a GPU texture and drawing it) needs a screen and is not in these figures; the
real-UI check of make test-blender covers it.

* edit -> first frame: a sphere moves (its location set, the depsgraph updated); the time until every
  pixel of the frame shows it (one complete pass), over the slices it takes. Pixel size 2 (the frame is
  480 x 270), the Whitted scene and the level-4 sphereflake with one extra sphere object moved (7,382
  spheres: the move must refit the BVH, not export the scene again: ``exports`` counts full exports).
* 16 samples: after a camera move, the time until the view converges at Viewport Samples 16, pixel size 1.
* slice: the longest single ``advance`` (one view_draw's tracing, read-back and conversion).
* one shot: the converged frame's samples rendered as F12 renders them (all samples in one pass per
  128-px tile), interleaved with the 16-sample runs: the floor for the viewport's time to converge.

Each figure is the median of RUNS runs (wall and this process's CPU time). Writes results/viewport.json
and prints a table; asserts nothing.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).parent / "results"
REGION = (960, 540)
RUNS = 5
TARGETS = {"edit_ms": 100.0, "flake_edit_ms": 150.0, "converge_s": 3.0, "slice_ms": 50.0}


def camera_view(scene, pixel_size: int):
    import bpy
    from addon.view import ViewParameters
    camera = scene.camera
    depsgraph = bpy.context.evaluated_depsgraph_get()
    window = np.array(camera.calc_matrix_camera(depsgraph, x=REGION[0], y=REGION[1]))
    return ViewParameters(np.array(camera.matrix_world.inverted()), window, True, True, REGION, pixel_size, None)


class Viewport:
    """One view's Rendered mode, driven as Blender drives it."""

    def __init__(self, scene):
        import bpy
        from addon import viewport
        self.scene, self.render = scene, viewport.ViewportRender()
        self.handler = lambda _scene, depsgraph: self.render.sync(depsgraph)
        bpy.app.handlers.depsgraph_update_post.append(self.handler)
        self.render.sync(bpy.context.evaluated_depsgraph_get())

    def close(self):
        import bpy
        bpy.app.handlers.depsgraph_update_post.remove(self.handler)
        self.render.close()

    def draw_until(self, view, done) -> dict:
        """Redraw (update + one advance slice) until ``done(session)``; wall and CPU time and the slices."""
        wall, cpu = time.perf_counter(), time.process_time()
        slices = []
        self.render.update(self.scene, view, self.scene.camera)
        while not done(self.render.session):
            start = time.perf_counter()
            self.render.advance(view)
            slices.append((time.perf_counter() - start) * 1000.0)
        return {"wall_ms": (time.perf_counter() - wall) * 1000.0, "cpu_ms": (time.process_time() - cpu) * 1000.0,
                "slices": len(slices), "longest_slice_ms": max(slices, default=0.0)}

    def edit(self, change) -> tuple[float, float]:
        """Apply ``change`` and let the depsgraph (and so ``sync``) see it; its wall and CPU ms."""
        import bpy
        wall, cpu = time.perf_counter(), time.process_time()
        change()
        bpy.context.view_layer.update()
        return (time.perf_counter() - wall) * 1000.0, (time.process_time() - cpu) * 1000.0


def first_frame_after_moves(scene, obj, pixel_size: int) -> dict:
    view = camera_view(scene, pixel_size)
    viewport = Viewport(scene)
    try:
        viewport.draw_until(view, lambda session: session.converged)   # warm: compiled, converged
        exports, runs = viewport.render.exporter.exports, []
        for run in range(RUNS + 1):
            step = 0.05 if run % 2 == 0 else -0.05
            edit_wall, edit_cpu = viewport.edit(lambda: setattr(obj, "location", obj.location + type(obj.location)((step, 0, 0))))
            drawn = viewport.draw_until(view, lambda session: session.samples >= 1)
            if run:   # the first move also warms the refit path
                runs.append({**drawn, "wall_ms": drawn["wall_ms"] + edit_wall, "cpu_ms": drawn["cpu_ms"] + edit_cpu,
                             "sync_ms": edit_wall})
            viewport.draw_until(view, lambda session: session.converged)
        return {**summary(runs), "full_exports": viewport.render.exporter.exports - exports,
                "frame": list(view.frame_size()), "spheres": len(viewport.render.exporter.exported.scene.spheres)}
    finally:
        viewport.close()


def converge_after_camera_moves(scene) -> dict:
    view = camera_view(scene, 1)
    viewport = Viewport(scene)
    camera = scene.camera
    try:
        viewport.draw_until(view, lambda session: session.converged)
        runs, one_shot = [], []
        for run in range(RUNS):
            viewport.edit(lambda: setattr(camera, "location", camera.location + type(camera.location)((0.01, 0, 0))))
            runs.append(viewport.draw_until(camera_view(scene, 1), lambda session: session.converged))
            one_shot.append(one_shot_render(viewport.render.session))
        return {**summary(runs), "samples": viewport.render.session.samples, "frame": list(REGION),
                "one_shot_wall_ms": statistics.median(r["wall_ms"] for r in one_shot),
                "one_shot_cpu_ms": statistics.median(r["cpu_ms"] for r in one_shot)}
    finally:
        viewport.close()


def one_shot_render(session) -> dict:
    """The same frame rendered as F12 renders it (one pass of all samples per 128-px tile), interleaved
    with the viewport's runs: the floor for the viewport's time to converge."""
    from tracer import with_settings
    settings = with_settings(session.settings, tile_size=128)
    wall, cpu = time.perf_counter(), time.process_time()
    session.renderer.render(session.scene, settings)
    return {"wall_ms": (time.perf_counter() - wall) * 1000.0, "cpu_ms": (time.process_time() - cpu) * 1000.0}


def summary(runs: list[dict]) -> dict:
    return {"wall_ms": statistics.median(r["wall_ms"] for r in runs),
            "cpu_ms": statistics.median(r["cpu_ms"] for r in runs),
            "slices": statistics.median(r["slices"] for r in runs),
            "longest_slice_ms": max(r["longest_slice_ms"] for r in runs),
            "sync_ms": statistics.median(r.get("sync_ms", 0.0) for r in runs), "runs": len(runs)}


def main() -> None:
    import bpy
    sys.path.insert(0, str(ROOT / "tests" / "addon"))
    import blender_util as bu
    from addon import renderers

    results = {"region": list(REGION), "targets": TARGETS, "blender": bpy.app.version_string}
    scene = bu.open_blend("whitted")
    scene.whitted_gl.viewport_samples = 16
    results["whitted_edit"] = first_frame_after_moves(scene, scene.objects["Sphere.03 red"], 2)
    results["whitted_converge"] = converge_after_camera_moves(scene)
    scene = bu.open_blend("sphereflake")
    scene.whitted_gl.viewport_samples = 16
    extra = bu.add_sphere(scene, (0.0, 0.0, 3.0), 0.2, name="Extra")
    results["flake_edit"] = first_frame_after_moves(scene, extra, 2)
    results["device"] = renderers.viewport_renderer().device
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "viewport.json").write_text(json.dumps(results, indent=1) + "\n")
    rows = [("Whitted: move a sphere -> first frame, 480x270 (pixel size 2)", results["whitted_edit"], "edit_ms"),
            ("Whitted: move the camera -> 16 samples, 960x540", results["whitted_converge"], "converge_s"),
            ("sphereflake: move a sphere -> first frame, 480x270", results["flake_edit"], "flake_edit_ms")]
    print(f"{'measure':62} {'wall ms':>9} {'CPU ms':>9} {'slices':>6} {'longest':>8}  target")
    for name, row, target in rows:
        print(f"{name:62} {row['wall_ms']:9.1f} {row['cpu_ms']:9.1f} {row['slices']:6.0f} "
              f"{row['longest_slice_ms']:8.1f}  {TARGETS[target]:g}{' s' if target.endswith('_s') else ' ms'}")
    print(f"sphereflake move: {results['flake_edit']['full_exports']} full exports; the same 16 samples in one "
          f"pass per tile (as F12): {results['whitted_converge']['one_shot_wall_ms']:.0f} ms wall, "
          f"{results['whitted_converge']['one_shot_cpu_ms']:.0f} ms CPU")


if __name__ == "__main__":
    main()
