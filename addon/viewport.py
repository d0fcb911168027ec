"""Rendered mode in a 3D view: a :class:`ViewportRender` per view region keeps the exported scene and a
render session between redraws and refines the image a time slice per ``view_draw``.

Blender calls ``view_update`` after depsgraph changes (:meth:`ViewportRender.sync`: only what changed is
read again, see :func:`needed_export`) and ``view_draw`` on every redraw, navigation included
(:meth:`ViewportRender.advance`: the view, the settings and the scene go to the session, which sends the
GPU only what differs and starts the samples over only when something the tracer models changed).
Every view renders on one renderer of its own (its own OpenGL context, used on the main thread only),
never the one F12 and material previews use from their job threads. Drawing (:class:`FrameTexture`)
uses only the ``gpu`` module, so it is the same on OpenGL, Vulkan and Metal.
"""

from __future__ import annotations

import copy
import os
import pickle
import threading
import time
from typing import NamedTuple

import numpy as np

from . import export, pixels as blender_pixels, view as view_math
from .tracer_link import tracer

VIEWPORT_TILE = 32         # pixels per tile side: a tile's GPU call is a fraction of a view_draw slice
KEEP_REFINING = 65536      # samples for Viewport Samples 0
DRAW_BUDGET_MS = 20.0      # rendering per view_draw; the frame's conversion and upload come on top
FRAME_INTERVAL_MS = 100.0  # a pass's partial image is shown at most this often (each costs a copy)
HALF_FLOAT_MAX = 65504.0   # Blender draws the frame from a half-float texture: larger values draw black

# Updated IDs that change nothing the tracer models, or only what every sync reads again anyway
# (the scene's settings and world, the camera): they need no export.
NO_EXPORT_TYPES = {"Scene", "World", "Camera", "Screen", "WindowManager", "Workspace", "Image", "Text"}


def needed_export(updates) -> tuple[bool, set[str]]:
    """From ``depsgraph.updates``: (whether every object must be read again, the names of objects
    whose transform alone changed). A Scene update with no flags is a selection or a visibility
    change: :meth:`ViewportRender.sync` compares the set of objects to tell them apart."""
    moved, full = set(), False
    types = {update.id.__class__.__name__ for update in updates}
    for update in updates:
        kind = update.id.__class__.__name__
        if kind == "Object":
            if update.is_updated_geometry or update.is_updated_shading:
                full = True
            elif update.is_updated_transform:
                moved.add(update.id.original.name if update.id.original is not None else update.id.name)
        elif kind == "Scene":
            full = full or update.is_updated_geometry
        elif kind == "ShaderNodeTree":   # a node group's edit, unless a material's or world's own tree
            full = full or not types & {"Material", "World"}
        elif kind not in NO_EXPORT_TYPES:
            full = True
    return full, moved


_renderer = None


def viewport_renderer():
    """The renderer all 3D views share (main thread only); it refits the BVH when spheres move."""
    global _renderer
    if _renderer is None or _renderer.closed:
        _renderer = tracer.Renderer(os.environ.get("WHITTED_GL_PATH", "auto"), refit_bvh=True)
    return _renderer


def release_viewport_renderer() -> None:
    global _renderer
    release_pending()
    if _renderer is not None and not _renderer.closed:
        _renderer.close()
    _renderer = None


_pending_release: list = []


def release_later(render: "ViewportRender") -> None:
    """Close a view's render (from its engine's ``__del__``, which may run on any thread): at once on
    the main thread, else at the next main-thread use of the viewport renderer, whose context must not
    be current on two threads."""
    if threading.current_thread() is threading.main_thread():
        render.close()
    else:
        _pending_release.append(render)


def release_pending() -> None:
    while _pending_release:
        _pending_release.pop().close()


def same_placement(a: export.SceneContent, b: export.SceneContent) -> bool:
    """Whether two exports of the same objects place their spheres and lights alike."""
    return (np.array_equal(a.spheres.centers, b.spheres.centers) and np.array_equal(a.spheres.radii, b.spheres.radii)
            and pickle.dumps(a.lights) == pickle.dumps(b.lights))


class ViewportFrame(NamedTuple):
    pixels: np.ndarray        # (height, width, 4) float32, premultiplied, bottom row first, finite
    origin: tuple[int, int]   # the frame region's bottom-left corner in the view region's pixels
    pixel_size: int
    samples: int
    converged: bool


class ViewportRender:
    """One 3D view's Rendered mode, without Blender's drawing (tested headless)."""

    def __init__(self):
        self.exporter: export.SceneExporter | None = None
        self.content: export.SceneContent | None = None
        self.object_names: frozenset = frozenset()
        self.session = None
        self.exports = 0            # full exports, for tests and the benchmark
        self.content_version = 0    # counts the changes sync() saw; view_draw notes the one it drew
        self.drawn_version = 0
        self._inputs = None         # what the session was last updated with
        self._clip_key, self._clip = None, (0.0, None)   # see _clip_range
        self._transparent = False
        self._shown, self._shown_at = None, 0.0   # the state of the last frame handed out, and when

    def close(self) -> None:
        if self.session is not None and not self.session.renderer.closed:
            self.session.close()
        self.session = None

    # ---- view_update ------------------------------------------------------------------------------

    def sync(self, depsgraph) -> bool:
        """Bring the exported scene up to date with ``depsgraph`` (from ``view_update``); whether
        anything the tracer models changed."""
        full, moved = needed_export(depsgraph.updates) if self.exporter is not None else (True, set())
        names = frozenset(obj.name for obj in depsgraph.objects)
        unexplained = not full and not moved and self.content is not None
        if unexplained:
            # A selection, or an edit whose update flags another evaluation took (F12 started just after
            # it): look at every object seen as itself, and go on only if something moved.
            moved = set(self.exporter.own_spheres) | set(self.exporter.own_light)
        if full or names != self.object_names or (moved and not self.exporter.move(depsgraph, moved)):
            self.exporter = export.SceneExporter()
            self.exporter.collect(depsgraph)
            self.exports += 1
        content = self.exporter.content(depsgraph.scene)
        if unexplained and names == self.object_names and same_placement(content, self.content):
            return False
        self.object_names, self.content = names, content
        self.content_version += 1
        return True

    # ---- view_draw --------------------------------------------------------------------------------

    def update(self, scene, view: view_math.ViewParameters, camera_object=None) -> None:
        """Hand the session the scene seen from ``view`` (``camera_object``: the scene camera, evaluated,
        in camera view: its depth of field and clip range apply) with the scene's viewport settings."""
        camera = view_math.view_camera(view)
        settings = viewport_settings(scene, view)
        if view.in_camera and camera_object is not None:   # as F12 sees it: depth of field, the clip range
            if camera_object.data.dof.use_dof and camera.projection == "perspective":
                forward = camera.basis()[2]
                camera.aperture_radius, camera.focus_distance = export.depth_of_field(
                    camera_object, camera.position, forward, [])
            camera.clip_start, camera.clip_end = self._clip_range(camera_object, camera, settings.width,
                                                                  settings.height)
        self._transparent = bool(scene.render.film_transparent)
        inputs = (self.content_version, self._transparent, pickle.dumps((vars(camera), vars(settings))))
        if inputs == self._inputs:
            return
        content = self.content
        release_pending()
        if self.session is None:
            self.session = viewport_renderer().session()
        self.session.update(tracer.Scene(camera=camera, spheres=content.spheres, materials=content.materials,
                                         lights=content.lights, world=content.world), settings)
        self._inputs = inputs

    def _clip_range(self, camera_object, camera, width: int, height: int) -> tuple[float, float | None]:
        """The camera's clip range as F12 exports it (export.clip_where_it_cuts), worked out once per scene
        version and view: it looks at every sphere, and update() runs at every redraw."""
        data = camera_object.data
        key = (self.content_version, pickle.dumps(vars(camera)), data.clip_start, data.clip_end, width, height)
        if key != self._clip_key:
            probe = copy.copy(camera)
            export.clip_where_it_cuts(data, probe, width, height, self.content.spheres)
            self._clip_key, self._clip = key, (probe.clip_start, probe.clip_end)
        return self._clip

    @property
    def refining(self) -> bool:
        """More samples to add (the engine keeps asking for redraws), or a frame still to show."""
        return self.session is not None and (not self.session.converged or self._shown != self._state())

    def _state(self) -> tuple:
        return self._inputs, self.session.samples

    def advance(self, view: view_math.ViewParameters, budget_ms: float = DRAW_BUDGET_MS) -> ViewportFrame | None:
        """Refine for ``budget_ms``; a new frame to draw when a pass completed (or FRAME_INTERVAL_MS
        passed since the last one, so that long passes show their progress), else None."""
        session = self.session
        if not session.converged:
            session.step(budget_ms)
        now = time.perf_counter()
        if self._shown == self._state() and (session.converged or now - self._shown_at < FRAME_INTERVAL_MS / 1000.0):
            return None
        self._shown, self._shown_at = self._state(), now
        settings = session.settings
        x, y, width, height = settings.window()
        pixels = blender_pixels.to_blender_pixels(session.image, self.content.world.background, self._transparent)
        np.nan_to_num(pixels, copy=False, nan=0.0, posinf=HALF_FLOAT_MAX)   # NaN: not rendered yet
        np.clip(pixels, -HALF_FLOAT_MAX, HALF_FLOAT_MAX, out=pixels)
        origin = (x * view.pixel_size, (settings.height - y - height) * view.pixel_size)
        return ViewportFrame(pixels, origin, view.pixel_size, session.samples, session.converged)


def viewport_settings(scene, view: view_math.ViewParameters) -> "tracer.RenderSettings":
    """The scene's render settings for this view: its frame and border, Viewport Samples, no adaptive
    pass (progressive refinement takes its place), tiles small enough for a time slice."""
    width, height = view.frame_size()
    samples = int(scene.whitted_gl.viewport_samples) or KEEP_REFINING
    return tracer.with_settings(export.render_settings(scene, width, height), spp=samples, adaptive_spp=0,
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
