"""The WHITTED_GL render engine: a thin shell around export -> tracer -> Combined pass.

Tiles go to Blender as they finish (``begin_result``/``end_result`` per tile, so the Image Editor
fills in), ``update_progress`` follows them, and ``test_break`` is asked between tiles (Esc).
Errors end up in the render's status and in the reports, never as a silent black frame.
"""

from __future__ import annotations

import json
import time

import numpy as np

import bpy

from . import export
from .tracer_link import tracer

last_stats: dict = {}       # the tracer's stats for the last render in this process (for the CLI)
last_export = None          # the last export (tests, CLI)
cancel_hook = None          # tests: a callable(engine) -> bool asked instead of test_break()


def to_blender_pixels(rgba: np.ndarray, background: np.ndarray, transparent: bool) -> np.ndarray:
    """Tracer RGBA (row 0 at the top, background in RGB, alpha = coverage) -> Blender's Combined
    (row 0 at the bottom; opaque, or premultiplied over a transparent film)."""
    pixels = np.array(rgba[::-1], dtype=np.float32, copy=True)
    if transparent:
        # Camera samples that missed every sphere added exactly the background: take it out again.
        pixels[..., :3] -= (1.0 - pixels[..., 3:4]) * background.astype(np.float32)
        np.maximum(pixels[..., :3], 0.0, out=pixels[..., :3])
    else:
        pixels[..., 3] = 1.0
    return pixels


class WhittedGLRenderEngine(bpy.types.RenderEngine):
    bl_idname = "WHITTED_GL"
    bl_label = "Whitted GL"
    bl_use_preview = False
    bl_use_postprocess = True
    bl_use_shading_nodes_custom = False     # materials are edited with the standard shader nodes

    def _fail(self, message: str) -> None:
        message = f"Whitted GL: {message}"
        print(message)
        self.report({"ERROR"}, message)
        self.error_set(message)
        self.update_stats("", f"Error: {message}")

    def render(self, depsgraph):
        try:
            self._render(depsgraph)
        except Exception as error:  # a bug: still say so in the render's status, never a blank frame
            import traceback
            traceback.print_exc()
            self._fail(f"internal error: {type(error).__name__}: {error}")

    def _render(self, depsgraph):
        global last_stats, last_export
        scene = depsgraph.scene
        self.update_stats("", "Whitted GL | exporting")
        start = time.perf_counter()
        try:
            camera = self.camera_override or scene.camera
            exported = export.export_scene(depsgraph, camera.evaluated_get(depsgraph) if camera else None)
        except tracer.SceneError as error:
            self._fail(f"cannot export the scene: {error}")
            return
        export_ms = (time.perf_counter() - start) * 1000.0
        last_export = exported
        for warning in exported.warnings:
            print(f"Whitted GL: warning: {warning}")
            self.report({"WARNING"}, f"Whitted GL: {warning}")
        if len(exported.scene.spheres) == 0:
            self._fail("nothing to render: no spheres in the scene"
                       + (f" ({len(exported.left_out)} object(s) left out)" if exported.left_out else ""))
            return
        settings = exported.settings
        region_w, region_h = settings.window()[2:]
        layer = depsgraph.view_layer.name
        background = exported.scene.world.background
        transparent = bool(scene.render.film_transparent)

        def progress(done, total, tile, rgba):
            x, y, w, h = tile
            result = self.begin_result(x, region_h - y - h, w, h, layer=layer)
            combined = result.layers[0].passes["Combined"]
            if len(combined.rect) != w * h:
                self.end_result(result, cancel=True)
                raise tracer.RenderError(f"Blender's render result for tile {tile} has {len(combined.rect)} "
                                         f"pixels, not {w * h}: border region mismatch")
            combined.rect.foreach_set(to_blender_pixels(rgba, background, transparent).ravel())
            self.end_result(result)
            self.update_progress(done / total)
            self.update_stats("", f"Whitted GL | tile {done}/{total}")

        def should_cancel():
            return cancel_hook(self) if cancel_hook is not None else self.test_break()

        try:
            renderer = tracer.shared_renderer()
            result = renderer.render(exported.scene, settings, progress=progress,
                                     should_cancel=should_cancel)
        except (tracer.RenderError, tracer.SceneError) as error:
            self._fail(str(error))
            return
        stats = dict(result.stats)
        stats["export_ms"] = round(export_ms, 3)
        stats["frame"] = scene.frame_current
        stats["cancelled"] = result.cancelled
        stats["warnings"] = len(exported.warnings)
        last_stats = stats
        if result.cancelled:
            self.update_stats("", "Whitted GL | cancelled")
            return
        self.update_stats("", f"Whitted GL | {stats['render_ms'] / 1000:.2f} s, "
                              f"{len(exported.scene.spheres)} spheres, {len(exported.scene.lights)} lights")

    @staticmethod
    def stats_line() -> str:
        return json.dumps(last_stats)


def register():
    bpy.utils.register_class(WhittedGLRenderEngine)


def unregister():
    bpy.utils.unregister_class(WhittedGLRenderEngine)
