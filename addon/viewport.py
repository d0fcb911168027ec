"""Rendered mode in a 3D view: a :class:`ViewportRender` per view region keeps the exported scene and a
render session between redraws and refines the image a time slice per ``view_draw``.

Blender calls ``view_update`` after depsgraph changes (:meth:`ViewportRender.sync`: the exporter reads
again only what changed and says what did, export.exporter) and ``view_draw`` on every redraw,
navigation included (:meth:`ViewportRender.update`: the view and the settings, compared by value with the
last, add what changed to the exporter's ``tracer.Change``, and the session acts on that; then
:meth:`ViewportRender.advance`). Every view renders on the viewport renderer (renderers.py), never the one
F12 and material previews use from their job threads. Drawing (:class:`FrameTexture`) uses only the
``gpu`` module, so it is the same on OpenGL, Vulkan and Metal.
"""

from __future__ import annotations

import copy
import time
from typing import NamedTuple

import numpy as np

from . import export, pixels as blender_pixels, renderers, view as view_math
from .export import camera as export_camera, settings as export_settings
from .tracer_link import tracer

VIEWPORT_TILE = 32         # pixels per tile side: a tile's GPU call is a fraction of a view_draw slice
KEEP_REFINING = 65536      # samples for Viewport Samples 0
DRAW_BUDGET_MS = 20.0      # rendering per view_draw; the frame's conversion and upload come on top
FRAME_INTERVAL_MS = 100.0  # a pass's partial image is shown at most this often (each costs a copy)
HALF_FLOAT_MAX = 65504.0   # Blender draws the frame from a half-float texture: larger values draw black
MOVED = tracer.Change.SPHERES | tracer.Change.TRANSFORMS   # changes that move spheres: the clip range, the BVH
# From this many spheres a moved scene's BVH is built (or refitted) off the main thread while the view shows
# its last frame: at a million spheres a build takes seconds, a refit half of one.
BACKGROUND_BVH_SPHERES = 100_000


def for_session(scene: "tracer.Scene", camera: "tracer.Camera") -> "tracer.Scene":
    """The exported ``scene`` seen by ``camera``, copied for the session, whose validation (it normalises
    directions) then leaves the export and the view as they were made: the next ones are compared with
    them by value."""
    return tracer.Scene(camera=copy.copy(camera), spheres=copy.copy(scene.spheres),
                        materials=[copy.copy(material) for material in scene.materials],
                        lights=[copy.copy(light) for light in scene.lights], world=copy.copy(scene.world))


class ViewportFrame(NamedTuple):
    pixels: np.ndarray        # (height, width, 4) float32, premultiplied, bottom row first, finite
    origin: tuple[int, int]   # the frame region's bottom-left corner in the view region's pixels
    pixel_size: int
    samples: int
    converged: bool


class ViewportRender:
    """One 3D view's Rendered mode, without Blender's drawing (tested headless)."""

    def __init__(self):
        self.session = None
        self._transparent = False
        self._version = 0               # counts the updates that changed the image
        self._moves = 0                 # counts the syncs that moved spheres
        self._bvh_job, self._bvh_job_moves = None, 0   # the BVH being prepared, and for which move
        self._shown, self._shown_at = None, 0.0   # the state of the last frame handed out, and when
        self._forget_scene()

    def _forget_scene(self) -> None:
        self.exporter = export.SceneExporter()
        self._changed = tracer.Change.ALL   # what the session has not been told yet
        self._camera = self._settings = None   # as the session was last updated with
        self._clip_inputs, self._clip = None, (0.0, None)   # see _clip_range

    def close(self) -> None:
        """Release the session and forget the export: the next sync reads the scene again."""
        if self.session is not None and not self.session.renderer.closed:
            self.session.close()
        self.session = None
        self._bvh_job = None   # a build under way finishes unseen
        self._forget_scene()

    @property
    def synced(self) -> bool:
        """Whether the scene has been read (sync) since the render was made or closed."""
        return self.exporter.exported is not None

    @property
    def waiting_to_draw(self) -> bool:
        """Whether a change that sync saw has not reached the session yet (no view_draw since)."""
        return bool(self._changed)

    # ---- view_update ------------------------------------------------------------------------------

    def sync(self, depsgraph) -> "tracer.Change":
        """Bring the export up to date with ``depsgraph`` (from ``view_update``); what changed in what
        the tracer models (falsy, Change.NONE, where nothing did)."""
        change = self.exporter.sync(depsgraph)
        self._changed |= change
        self._moves += bool(change & MOVED)
        return change

    # ---- view_draw --------------------------------------------------------------------------------

    def update(self, scene, view: view_math.ViewParameters, camera_object=None) -> "tracer.Change":
        """Hand the session the scene seen from ``view`` (``camera_object``: the scene camera, evaluated,
        in camera view: its depth of field and clip range apply) with the scene's viewport settings, and
        what changed since the last update, which it returns."""
        settings = viewport_settings(scene, view)
        camera = view_math.view_camera(view)
        if view.in_camera and camera_object is not None:   # as F12 sees it: depth of field, the clip range
            export_camera.apply_depth_of_field(camera_object, camera, [])
            camera.clip_start, camera.clip_end = self._clip_range(camera_object, camera, settings.width,
                                                                  settings.height)
        change = self._changed
        if camera != self._camera:
            change |= tracer.Change.CAMERA
        if settings != self._settings:
            change |= tracer.Change.SETTINGS
        transparent = bool(scene.render.film_transparent)
        if transparent != self._transparent:   # only the drawing changes: the frame is shown again
            self._transparent = transparent
            self._version += 1
        if not change:
            return change
        renderer = renderers.viewport_renderer()
        if change & MOVED and not self._bvh_prepared(renderer, camera):
            return tracer.Change.NONE   # told once the BVH is ready

        if self.session is None:
            self.session = renderer.session()
        self.session.update(for_session(self.exporter.exported.scene, camera), copy.copy(settings), change)
        self._camera, self._settings, self._changed = camera, settings, tracer.Change.NONE
        self._version += 1
        return change

    def _bvh_prepared(self, renderer, camera) -> bool:
        """Whether the session may be told of moved spheres now: a small scene at once; a large one when
        its BVH, built on the worker thread, is ready for the spheres as they are (a job for spheres that
        moved again meanwhile is followed by another)."""
        scene = self.exporter.exported.scene
        if len(scene.spheres) < BACKGROUND_BVH_SPHERES:
            return True
        if self._bvh_job is not None and self._bvh_job.done() and self._bvh_job_moves == self._moves:
            job, self._bvh_job = self._bvh_job, None
            job.result()   # a failed build raises here, on the main thread
            return True
        if self._bvh_job is None or self._bvh_job.done():
            self._bvh_job = renderers.in_background(renderer.prepare_bvh, for_session(scene, camera))
            self._bvh_job_moves = self._moves
        return False

    @property
    def building(self) -> bool:
        """Whether a BVH is being built for spheres the view does not show yet."""
        return self._bvh_job is not None

    def _clip_range(self, camera_object, camera, width: int, height: int) -> tuple[float, float | None]:
        """The camera's clip range as F12 exports it (export.camera.clip_range), worked out again only
        where the camera, its clip range, the frame or the spheres changed (the count of moves: a move
        stays pending over the redraws that wait for its BVH): it looks at every sphere, and update() runs
        at every redraw."""
        data = camera_object.data
        inputs = (copy.copy(camera), data.clip_start, data.clip_end, width, height, self._moves)
        if inputs != self._clip_inputs:
            self._clip = export_camera.clip_range(data, camera, width, height, self.exporter.exported.scene.spheres)
            self._clip_inputs = inputs
        return self._clip

    @property
    def refining(self) -> bool:
        """More samples to add (the engine keeps asking for redraws), or a frame still to show."""
        if self.building:   # redraws look for the BVH
            return True
        return self.session is not None and (not self.session.converged or self._shown != self._state())

    def _state(self) -> tuple:
        return self._version, self.session.samples

    def advance(self, view: view_math.ViewParameters, budget_ms: float = DRAW_BUDGET_MS) -> ViewportFrame | None:
        """Refine for ``budget_ms``; a new frame to draw when a pass completed (or FRAME_INTERVAL_MS
        passed since the last one, so that long passes show their progress), else None."""
        session = self.session
        if session is None:   # a large scene's first BVH is still being built
            return None
        if not session.converged:
            session.step(budget_ms)
        now = time.perf_counter()
        if self._shown == self._state() and (session.converged or now - self._shown_at < FRAME_INTERVAL_MS / 1000.0):
            return None
        self._shown, self._shown_at = self._state(), now
        settings = session.settings
        x, y, width, height = settings.window()
        pixels = blender_pixels.to_blender_pixels(session.image, session.scene.world.background, self._transparent)
        np.nan_to_num(pixels, copy=False, nan=0.0, posinf=HALF_FLOAT_MAX)   # NaN: not rendered yet
        np.clip(pixels, -HALF_FLOAT_MAX, HALF_FLOAT_MAX, out=pixels)
        origin = (x * view.pixel_size, (settings.height - y - height) * view.pixel_size)
        return ViewportFrame(pixels, origin, view.pixel_size, session.samples, session.converged)


def viewport_settings(scene, view: view_math.ViewParameters) -> "tracer.RenderSettings":
    """The scene's render settings for this view: its frame and border, Viewport Samples, no adaptive
    pass (progressive refinement takes its place), tiles small enough for a time slice."""
    width, height = view.frame_size()
    samples = int(scene.whitted_gl.viewport_samples) or KEEP_REFINING
    return tracer.with_settings(export_settings.render_settings(scene, width, height), spp=samples, adaptive_spp=0,
                                tile_size=VIEWPORT_TILE, region=view_math.border_region(view))


def view_parameters(context, scene, pixel_size: int) -> view_math.ViewParameters:
    """The view of ``context``'s 3D view region."""
    region, rv3d, space = context.region, context.region_data, context.space_data
    in_camera = rv3d.view_perspective == "CAMERA" and scene.camera is not None
    view = view_math.ViewParameters(
        view_matrix=np.array(rv3d.view_matrix, dtype=np.float64),
        window_matrix=np.array(rv3d.window_matrix, dtype=np.float64),
        is_perspective=bool(rv3d.is_perspective), in_camera=in_camera,
        region_size=(int(region.width), int(region.height)), pixel_size=max(int(pixel_size), 1), border=None)
    render = scene.render
    if in_camera and render.use_border:
        camera = scene.camera
        corners = np.array([tuple(camera.matrix_world @ corner) for corner in camera.data.view_frame(scene=scene)])
        border = (render.border_min_x, render.border_min_y, render.border_max_x, render.border_max_y)
        return view._replace(border=view_math.camera_frame_border(view, corners, border))
    if not in_camera and space.use_render_border:
        return view._replace(border=(space.render_border_min_x, space.render_border_min_y,
                                     space.render_border_max_x, space.render_border_max_y))
    return view


class FrameTexture:
    """The latest frame as a Blender GPU texture, drawn through the display transform."""

    def __init__(self, frame: ViewportFrame):
        import gpu
        height, width = frame.pixels.shape[:2]
        data = gpu.types.Buffer("FLOAT", width * height * 4, frame.pixels.ravel())
        self.texture = gpu.types.GPUTexture((width, height), format="RGBA16F", data=data)
        self.frame = frame

    def draw(self, engine, scene) -> None:
        import gpu
        from gpu_extras.presets import draw_texture_2d
        frame = self.frame
        height, width = frame.pixels.shape[:2]
        gpu.state.blend_set("ALPHA_PREMULT")
        engine.bind_display_space_shader(scene)
        draw_texture_2d(self.texture, frame.origin, width * frame.pixel_size, height * frame.pixel_size)
        engine.unbind_display_space_shader()
        gpu.state.blend_set("NONE")
