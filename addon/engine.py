"""The WHITTED_GL render engine: :func:`render_scene` (export -> tracer, tiles in Blender's layout) and
the RenderEngine, a thin door around it as in Cycles' add-on.

The door writes each tile into Blender's render result as it finishes (``begin_result``/``end_result``,
so the Image Editor fills in), follows them with ``update_progress``, and asks ``test_break`` (Esc)
before each GPU call. Errors end up in the render's status and in the reports, never as a silent black frame.
"""

from __future__ import annotations

import time
import traceback
import weakref
from contextlib import contextmanager
from typing import Callable, NamedTuple

import numpy as np

import bpy

from . import export, passes as render_passes, pixels, renderers, report, viewport
from .tracer_link import tracer


REDRAW_RETRY_S = 0.25   # how often a view whose scene changed asks again to be redrawn


class RenderFailed(Exception):
    """The scene cannot be rendered; the message says why, as the user reads it."""


def in_blender_terms(error: Exception) -> str:
    """A tracer error as a Blender user reads it: the loop limit names the engine's settings, not the
    tracer's command-line options."""
    if isinstance(error, tracer.LoopLimitError):
        return (f"{error.cut_short()}; lower Samples, Adaptive or Shadow Samples or Max Depth, or raise Min "
                f"Contribution (Render Properties › Whitted GL), or render on a hardware GPU")
    return str(error)


class FinishedTile(NamedTuple):
    """One finished tile, placed and laid out as Blender's render result takes it."""
    done: int              # tiles finished so far, this one included
    total: int
    rect: tuple            # (x, y, width, height) in the render result, from its bottom-left corner
    pixels: np.ndarray     # (height, width, 4) float32 Combined pass, bottom row first


def _tiles_for_blender(progress: Callable[[FinishedTile], None], exported: export.Export, transparent: bool):
    """A progress callback for the tracer (tiles placed from the region's top-left, rows top first) that
    hands ``progress`` each tile as a :class:`FinishedTile` in Blender's layout."""
    region_height = exported.settings.window()[3]
    background = exported.scene.world.background

    def on_tile(done, total, tile, rgba):
        x, y, width, height = tile
        progress(FinishedTile(done, total, (x, region_height - y - height, width, height),
                              pixels.to_blender_pixels(rgba, background, transparent)))
    return on_tile


def render_scene(depsgraph, camera_object=None, progress: Callable[[FinishedTile], None] | None = None,
                 should_cancel: Callable[[], bool] | None = None,
                 warn: Callable[[str], None] | None = None,
                 eye: export.StereoEye | None = None,
                 finished: Callable[[np.ndarray, dict], None] | None = None,
                 preview: bool = False) -> tuple[export.Export, dict]:
    """Export what ``depsgraph`` (evaluated) shows through ``camera_object`` (evaluated; default: the
    scene's camera), or through one ``eye`` of it, and render it on the add-on's final renderer.

    ``warn(message)`` hears each export warning before the render starts, ``progress(tile)`` each
    :class:`FinishedTile`, ``finished(pixels, passes)`` the whole region's Combined and render passes in
    Blender's layout (when the view layer asks for passes), and ``should_cancel()`` is asked before each
    GPU call. Returns the export and the stats: the tracer's, plus ``export_ms``, ``frame``, ``cancelled``
    and ``warnings`` (their count).
    Raises :class:`RenderFailed` when there is nothing to render or the export or the tracer fails."""
    scene = depsgraph.scene
    start = time.perf_counter()
    try:
        exported = export.export_scene(depsgraph, camera_object, eye, preview)
    except tracer.SceneError as error:
        raise RenderFailed(f"cannot export the scene: {error}") from error
    export_ms = (time.perf_counter() - start) * 1000.0
    if warn is not None:
        for warning in exported.warnings:
            warn(warning)
    if len(exported.scene.spheres) == 0:
        left_out = (f" ({report.counted(len(exported.left_out), 'object')} left out: {exported.left_out_summary})"
                    if exported.left_out else "")
        raise RenderFailed("nothing to render: no spheres in the scene; add a UV sphere, an Ico sphere or a "
                           "metaball" + left_out)
    on_tile = None if progress is None else _tiles_for_blender(progress, exported,
                                                                bool(scene.render.film_transparent))
    try:
        with renderers.final_renderer() as renderer:
            result = renderer.render(exported.scene, exported.settings, progress=on_tile, should_cancel=should_cancel)
    except (tracer.RenderError, tracer.SceneError) as error:
        raise RenderFailed(in_blender_terms(error)) from error
    if finished is not None and result.passes:
        finished(pixels.to_blender_pixels(result.image, exported.scene.world.background,
                                          bool(scene.render.film_transparent)),
                 render_passes.blender_layout(result.passes, scene, depsgraph.view_layer))
    stats = dict(result.stats)
    stats["export_ms"] = round(export_ms, 3)
    stats["frame"] = scene.frame_current
    stats["cancelled"] = result.cancelled
    stats["warnings"] = len(exported.warnings)
    return exported, stats


class WhittedGLRenderEngine(bpy.types.RenderEngine):
    bl_idname = "WHITTED_GL"
    bl_label = "Whitted GL"
    bl_use_preview = True                  # material previews
    bl_use_eevee_viewport = True           # Material Preview mode shows EEVEE, as with Cycles
    bl_use_postprocess = True
    bl_use_shading_nodes_custom = False     # materials are edited with the standard shader nodes

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.viewport: viewport.ViewportRender | None = None   # in a 3D view's Rendered mode
        self.frame_texture: viewport.FrameTexture | None = None

    def __del__(self):
        try:
            render = getattr(self, "viewport", None)
        except ReferenceError:   # Blender freed the engine's struct first (an interrupted render)
            return
        if render is not None:
            renderers.release_later(render)

    def render(self, depsgraph):
        self.update_stats("", "Whitted GL | exporting")
        scene = depsgraph.scene
        camera = self.camera_override or scene.camera
        camera = camera.evaluated_get(depsgraph) if camera is not None else None
        layer = depsgraph.view_layer.name
        if not self.is_preview:
            renderers.reported_warnings().start(scene, self.is_animation)
        for view in render_views(scene.render):   # each eye of a stereo render, as Cycles renders them
            try:
                eye = None
                if view and camera is not None:
                    self.active_view_set(view)
                    eye = export.StereoEye(np.array(self.camera_model_matrix(camera, use_spherical_stereo=False)),
                                           self.camera_shift_x(camera, use_spherical_stereo=False))
                exported, stats = render_scene(depsgraph, camera, eye=eye,
                                               progress=lambda tile: self.write_tile(tile, layer, view),
                                               finished=lambda image, passes: self.write_passes(image, passes,
                                                                                                layer, view),
                                               should_cancel=self.cancel_requested,
                                               warn=None if self.is_preview else self.warn,
                                               preview=self.is_preview)
            except RenderFailed as error:
                if self.is_preview:   # previews have no report: the console says why one is empty
                    print(f"Whitted GL: preview: {error}")
                else:
                    self.fail(str(error))
                return
            except Exception as error:  # a bug: still say so in the render's status, never a blank frame
                traceback.print_exc()
                self.fail(f"internal error: {type(error).__name__}: {error}")
                return
            self.finished(exported, stats)
            if stats["cancelled"]:
                return

    # ---- Rendered mode in a 3D view (main thread) ----------------------------------------------------

    def view_update(self, context, depsgraph):
        try:
            if self.viewport is None:
                self.viewport = viewport.ViewportRender()
            if self.viewport.sync(depsgraph):
                self.redraw_until_drawn()
        except ReferenceError:   # the engine or its view went away meanwhile
            return
        except Exception as error:
            self.viewport_failed(error)

    def view_draw(self, context, depsgraph):
        scene = depsgraph.scene
        try:
            if self.viewport is None or not self.viewport.synced:
                self.view_update(context, depsgraph)
            view = viewport.view_parameters(context, scene, self.get_preview_pixel_size(scene))
            camera = scene.camera.evaluated_get(depsgraph) if view.in_camera else None
            self.viewport.update(scene, view, camera)
            frame = self.viewport.advance(view)
        except ReferenceError:
            return
        except Exception as error:
            self.viewport_failed(error)
            return
        if self.viewport.refining:
            self.tag_redraw()
        if frame is None and self.viewport.building:
            self.update_stats("", "Whitted GL | building the BVH")
        if frame is not None:
            self.frame_texture = viewport.FrameTexture(frame)
            spp = self.viewport.session.settings.spp
            self.update_stats("", f"Whitted GL | sample {frame.samples}/{spp}" if spp < viewport.KEEP_REFINING
                              else f"Whitted GL | sample {frame.samples}")
        if self.frame_texture is not None:
            self.frame_texture.draw(self, scene)

    def redraw_until_drawn(self) -> None:
        """Ask for redraws until view_draw has shown the scene as it now is: Blender drops the request
        while an F12 job runs and does not redraw the view after it, which kept the image from before.
        The timer holds only a weak reference to this view's render (never the engine, whose __del__
        releases it) and tags the 3D views."""
        self.tag_redraw()
        render = weakref.ref(self.viewport)

        def retry():
            live = render()
            if live is None or not live.waiting_to_draw:
                return None
            for window in bpy.context.window_manager.windows:
                for area in window.screen.areas:
                    if area.type == "VIEW_3D":
                        area.tag_redraw()
            return REDRAW_RETRY_S
        bpy.app.timers.register(retry, first_interval=REDRAW_RETRY_S)

    def viewport_failed(self, error: Exception) -> None:
        """Say why the view shows nothing, in its status text (and once in the console)."""
        if not isinstance(error, (tracer.RenderError, tracer.SceneError)):
            traceback.print_exc()
            message = f"internal error: {type(error).__name__}: {error}"
        else:
            message = in_blender_terms(error)
        self.frame_texture = None
        if self.viewport is not None:
            self.viewport.close()   # and read the scene again at the next redraw
        self.update_stats("", f"Whitted GL: {message}")
        print(f"Whitted GL: viewport: {message}")

    # ---- F12 --------------------------------------------------------------------------------------

    def write_tile(self, tile: FinishedTile, layer: str, view: str) -> None:
        x, y, width, height = tile.rect
        result = self.begin_result(x, y, width, height, layer=layer, view=view)
        combined = result.layers[0].passes["Combined"]
        if len(combined.rect) != width * height:
            self.end_result(result, cancel=True)
            raise RenderFailed(f"Blender's render result for tile {tile.rect} has {len(combined.rect)} "
                               f"pixels, not {width * height}: border region mismatch")
        combined.rect.foreach_set(tile.pixels.ravel())
        self.end_result(result)
        self.update_progress(tile.done / tile.total)
        self.update_stats("", f"Whitted GL | tile {tile.done}/{tile.total}")

    def write_passes(self, image: np.ndarray, passes: dict, layer: str, view: str) -> None:
        """The whole region once more, with its render passes (tiles carry only Combined)."""
        height, width = image.shape[:2]
        result = self.begin_result(0, 0, width, height, layer=layer, view=view)
        layer_result = result.layers[0]
        layer_result.passes["Combined"].rect.foreach_set(image.ravel())
        for name, values in passes.items():
            layer_result.passes[name].rect.foreach_set(values.ravel())
        self.end_result(result)

    def update_render_passes(self, scene=None, renderlayer=None):
        """The passes the render result holds for ``renderlayer``: Combined and those it asks for."""
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        for blender_pass in render_passes.wanted(scene, renderlayer):
            self.register_pass(scene, renderlayer, blender_pass.name, len(blender_pass.channels),
                               blender_pass.channels, blender_pass.kind)

    def cancel_requested(self) -> bool:
        """Esc; a Python method (unlike ``test_break``) so that a subclass can stand in for the user."""
        return self.test_break()

    def warn(self, message: str) -> None:
        if not renderers.reported_warnings().is_new(message):   # reported on an earlier frame of this animation
            return
        print(f"Whitted GL: warning: {message}")
        self.report({"WARNING"}, f"Whitted GL: {message}")

    def fail(self, message: str) -> None:
        message = f"Whitted GL: {message}"
        if not bpy.app.background:   # there Blender prints the report itself
            print(message)
        self.report({"ERROR"}, message)
        self.error_set(message)
        self.update_stats("", f"Error: {message}")

    def finished(self, exported: export.Export, stats: dict) -> None:
        """The render completed or was cancelled: say what happened in the status line."""
        self.update_stats("", status_line(exported, stats))


def render_views(render) -> list[str]:
    """The views a render fills: "left" and "right" for stereo 3D, the views in use for multiview, or one
    unnamed view."""
    if not render.use_multiview:
        return [""]
    if render.views_format == "STEREO_3D":
        return ["left", "right"]
    return [view.name for view in render.views if view.use]


def status_line(exported: export.Export, stats: dict) -> str:
    """What a finished render did, for its status line: 'Whitted GL | 0.46 s | 6 spheres, 2 lights |
    1 object left out (see Info)', or 'Whitted GL | cancelled after 0.21 s'."""
    seconds = f"{(stats['export_ms'] + stats['compile_ms'] + stats['render_ms']) / 1000:.2f} s"
    if stats["cancelled"]:
        return f"Whitted GL | cancelled after {seconds}"
    scene = exported.scene
    parts = ["Whitted GL", seconds,
             f"{report.counted(len(scene.spheres), 'sphere')}, {report.counted(len(scene.lights), 'light')}"]
    notes = [f"{report.counted(len(exported.left_out), 'object')} left out"] if exported.left_out else []
    other_warnings = len(exported.warnings) - bool(exported.left_out)    # the left-out line is one of them
    if other_warnings:
        notes.append(report.counted(other_warnings, "warning"))
    if notes:
        parts.append(", ".join(notes) + " (see Info)")
    return " | ".join(parts)


@contextmanager
def engine_class_in_use(engine_class: type):
    """Within the block, WHITTED_GL renders with ``engine_class``: a subclass of
    :class:`WhittedGLRenderEngine` that extends its hooks (``cancel_requested``, ``finished``)."""
    bpy.utils.unregister_class(WhittedGLRenderEngine)
    bpy.utils.register_class(engine_class)
    try:
        yield
    finally:
        bpy.utils.unregister_class(engine_class)
        bpy.utils.register_class(WhittedGLRenderEngine)


@contextmanager
def recorded_renders(engine_class: type = WhittedGLRenderEngine, cancel: Callable[[], bool] | None = None,
                     failures: list | None = None):
    """Within the block, each WHITTED_GL render that completes or is cancelled (through
    ``bpy.ops.render.render``, say) appends its ``(Export, stats)`` to the list it yields; ``cancel()``,
    where given, stops a render as Esc does (the command line's Ctrl+C). With a ``failures`` list, a
    failed render's message goes there instead of Blender's reports (which print it twice in the console
    and raise it from the operator): the command line says it once."""
    renders: list[tuple[export.Export, dict]] = []

    class RecordingEngine(engine_class):
        bl_idname = WhittedGLRenderEngine.bl_idname

        def finished(self, exported, stats):
            super().finished(exported, stats)
            renders.append((exported, stats))

        def cancel_requested(self) -> bool:
            return super().cancel_requested() or (cancel is not None and cancel())

        def fail(self, message: str) -> None:
            if failures is None:
                super().fail(message)
            else:
                failures.append(f"Whitted GL: {message}")
                self.error_set(f"Whitted GL: {message}")

    with engine_class_in_use(RecordingEngine):
        yield renders


def register():
    bpy.utils.register_class(WhittedGLRenderEngine)


def unregister():
    bpy.utils.unregister_class(WhittedGLRenderEngine)
