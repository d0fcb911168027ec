"""The GPU renderer: one moderngl standalone context, programs cached by specialisation, tiled renders.

The same tracing code runs as a compute shader (GL 4.3+) or as a fragment shader (GL 3.3+, e.g. macOS),
writing into an RGBA32F colour texture and an R32UI ray-count texture the size of the rendered region.
Each tile is one GPU call followed by its read-back, so no call runs long, a caller sees progress and
can cancel between tiles.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import sys
import time
from contextlib import ExitStack, contextmanager
from typing import Callable, NamedTuple

import moderngl
import numpy as np

from . import program
from .bvh import BVH, build_bvh
from .frame import RenderResult, differs_from_neighbours
from .glstate import preserve_host_context
from .sampling import filter_table
from .scene import RenderSettings, Scene

Region = tuple[int, int, int, int]
ProgressCallback = Callable[[int, int, Region, np.ndarray], None]
LOOP_LIMIT_FLAG = np.uint32(program.LOOP_LIMIT_FLAG)


class RenderError(RuntimeError):
    """The GPU could not render (no context, a shader that does not compile, a scene over a limit)."""


class SceneTexture(NamedTuple):
    """Scene data for one sampler: its texels laid out ``width`` to a row."""
    texels: np.ndarray
    width: int
    what: str                 # for error messages
    dtype: str                # moderngl's: "f4", "i4", "u4"
    sampler: str              # the uniform; its texture unit is program.TEXTURE_UNITS[sampler]
    image_unit: str | None    # where the compute path reads it with imageLoad (program.IMAGE_UNITS)


def _create_context() -> moderngl.Context:
    attempts = []
    if sys.platform.startswith("linux"):
        attempts.append({"backend": "egl"})  # works without a display, and beside Blender's EGL
    attempts.append({})
    errors = []
    for kwargs in attempts:
        try:
            return moderngl.create_standalone_context(require=330, **kwargs)
        except Exception as error:  # glcontext raises plain Exception
            errors.append(f"{kwargs.get('backend', 'default')}: {error}")
    raise RenderError("cannot create an OpenGL 3.3 context (" + "; ".join(errors) + ")")


class Renderer:
    """Owns one OpenGL context; it is current only inside :meth:`render`, and whatever context the
    host had current before is current again afterwards. Use it as a context manager (``with
    Renderer() as renderer:``) or call :meth:`close`; a closed renderer refuses work."""

    def __init__(self, path: str = "auto"):
        if path not in ("auto", "compute", "fragment"):
            raise ValueError(f"path must be auto, compute or fragment, got {path!r}")
        with preserve_host_context():
            self.ctx = _create_context()
            try:
                version = self.ctx.version_code
                if path == "compute" and version < 430:
                    raise RenderError(f"compute shaders need OpenGL 4.3; this context is {version}")
                self.path = path if path != "auto" else ("compute" if version >= 430 else "fragment")
                self.max_texture_size = self.ctx.info["GL_MAX_TEXTURE_SIZE"]
                self.device = f"{self.ctx.info['GL_RENDERER']} ({self.ctx.info['GL_VERSION']})"
            finally:
                self.ctx.__exit__(None, None, None)
        self._programs: dict[tuple, moderngl.ComputeShader | moderngl.Program] = {}
        self._bvh_cache: tuple[bytes, BVH] | None = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self.ctx is None

    @contextmanager
    def _current(self):
        if self.ctx is None:
            raise RenderError("renderer is closed")
        with preserve_host_context():
            with self.ctx:
                yield

    def close(self) -> None:
        """Release the programs and the context; a second close, or a render after it, raises."""
        with self._current():
            for compiled in self._programs.values():
                compiled.release()
            self._programs.clear()
        with preserve_host_context():
            self.ctx.release()
        self.ctx = None

    # ---- programs ---------------------------------------------------------------------------------

    def _program(self, spec: program.Specialisation):
        """The compiled program for ``spec`` and the milliseconds spent compiling it (0 if cached)."""
        key = spec.key()
        if key in self._programs:
            return self._programs[key], 0.0
        source = program.shader_source(spec)
        start = time.perf_counter()
        try:
            if spec.path == "compute":
                compiled = self.ctx.compute_shader(source)
            else:
                vertex = (program.SHADER_DIR / "fullscreen.vert").read_text()
                compiled = self.ctx.program(vertex_shader=vertex, fragment_shader=source)
        except moderngl.Error as error:
            raise RenderError(f"shader does not compile for this scene: {error}") from None
        elapsed = (time.perf_counter() - start) * 1000.0
        self._programs[key] = compiled
        return compiled, elapsed

    # ---- data -------------------------------------------------------------------------------------

    def _bvh(self, scene: Scene) -> tuple[BVH, float]:
        """The BVH for the scene's spheres and its build time (0 when the geometry is unchanged)."""
        spheres = scene.spheres
        digest = hashlib.blake2b(spheres.centers.tobytes() + spheres.radii.tobytes(), digest_size=16).digest()
        if self._bvh_cache is not None and self._bvh_cache[0] == digest:
            return self._bvh_cache[1], 0.0
        try:
            bvh = build_bvh(spheres.centers, spheres.radii)
            bvh.records  # laid out once per geometry, like the tree
        except ValueError as error:
            raise RenderError(f"cannot build a BVH over {len(spheres)} spheres: {error}") from None
        self._bvh_cache = (digest, bvh)
        return bvh, bvh.build_ms

    def _scene_textures(self, scene: Scene, spec: program.Specialisation) -> tuple[list[SceneTexture], dict]:
        """What the program reads, and the stats of the acceleration structure."""
        bvh, bvh_build_ms = self._bvh(scene) if spec.accel == "bvh" else (None, 0.0)
        geometry, sphere_materials = program.pack_spheres(scene, None if bvh is None else bvh.order)
        textures = [
            SceneTexture(sphere_materials, spec.sphere_texture_width, "sphere materials", "i4",
                         "u_sphere_material", None),
            SceneTexture(program.pack_materials(scene), spec.material_texture_width, "materials", "f4",
                         "u_materials", None),
            SceneTexture(program.pack_lights(scene), spec.light_texture_width, "lights", "f4", "u_lights", None),
            SceneTexture(geometry, spec.sphere_texture_width, "spheres", "f4", "u_spheres", "SPHERE_IMAGE_UNIT")]
        if bvh is not None:
            textures.append(SceneTexture(bvh.records, program.MAX_TEXTURE_WIDTH, "BVH nodes", "u4", "u_bvh",
                                         "BVH_IMAGE_UNIT"))
        stats = {"accel": spec.accel, "bvh_build_ms": round(bvh_build_ms, 3),
                 "bvh_nodes": 0 if bvh is None else bvh.node_count,
                 "gpu_scene_bytes": sum(texture.texels.nbytes for texture in textures)}
        return textures, stats

    def _texture(self, data: SceneTexture, owned: ExitStack) -> moderngl.Texture:
        rows = program.as_texture_rows(data.texels, data.width)
        if rows.shape[0] > self.max_texture_size:
            raise RenderError(f"{data.what}: {len(data.texels)} entries need a {data.width}x{rows.shape[0]} "
                              f"texture, over this GPU's GL_MAX_TEXTURE_SIZE of {self.max_texture_size}")
        texture = self.ctx.texture((data.width, rows.shape[0]), rows.shape[2], rows.tobytes(), dtype=data.dtype)
        owned.callback(texture.release)
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return texture

    def _set_uniforms(self, compiled, scene: Scene, settings: RenderSettings) -> None:
        camera = scene.camera
        right, up, forward = camera.basis()
        half = np.array(camera.half_extent(settings.width, settings.height))
        values = {
            "u_image_size": (settings.width, settings.height),
            "u_region_origin": settings.window()[:2],
            "u_shadow_samples": settings.shadow_samples,
            "u_min_contribution": settings.min_contribution,
            "u_background": tuple(scene.world.background),
            "u_ambient": tuple(scene.world.ambient),
            "u_cam_position": tuple(camera.position),
            "u_cam_right": tuple(right),
            "u_cam_up": tuple(up),
            "u_cam_forward": tuple(forward),
            "u_cam_half_extent": tuple(half),
            "u_cam_shift": tuple(camera.shift * 2.0 * half.max()),
            "u_aperture_radius": camera.aperture_radius,
            "u_focus_distance": camera.focus_distance,
            "u_filter_table": tuple(filter_table(settings.pixel_filter, settings.filter_width)),
            "u_sentinel_iterations": 2,
            "u_refine_only": False,  # set per pass; a cached program keeps the last render's value
            **program.TEXTURE_UNITS,
        }
        for name, value in values.items():
            if name in compiled:  # the compiler drops uniforms a specialisation does not use
                compiled[name].value = value

    # ---- rendering --------------------------------------------------------------------------------

    def render(self, scene: Scene, settings: RenderSettings, progress: ProgressCallback | None = None,
               should_cancel: Callable[[], bool] | None = None) -> RenderResult:
        """Render ``scene`` (validated) with ``settings``; returns the region's float32 linear RGBA.
        ``progress(done, total, tile, tile_rgba)`` is called after each tile; ``should_cancel()`` is
        asked before each tile and a True stops the render (the result is then marked cancelled)."""
        if self.ctx is None:
            raise RenderError("renderer is closed")
        scene.validate()
        settings.validate()
        if len(scene.spheres) == 0:
            raise RenderError("nothing to render: the scene has no spheres")
        spec = program.specialise(scene, settings, self.path)
        textures, scene_stats = self._scene_textures(scene, spec)
        with self._current(), ExitStack() as owned:  # every GL object made here is released on the way out
            compiled, compile_ms = self._program(spec)
            # Create everything before binding: moderngl creates a texture on the active unit.
            scene_textures = [self._texture(data, owned) for data in textures]
            frame = _TiledFrame(self.ctx, compiled, spec.path, settings, owned)
            for texture, data in zip(scene_textures, textures):
                texture.use(program.TEXTURE_UNITS[data.sampler])
                if data.image_unit is not None and spec.path == "compute":
                    texture.bind_to_image(program.IMAGE_UNITS[data.image_unit], read=True, write=False)
            self._set_uniforms(compiled, scene, settings)
            result = self._render_frame(frame, compile_ms, scene, settings, progress, should_cancel)
        result.stats.update(scene_stats)
        return result

    def _render_frame(self, frame: "_TiledFrame", compile_ms: float, scene: Scene, settings: RenderSettings,
                      progress: ProgressCallback | None, should_cancel: Callable[[], bool] | None) -> RenderResult:
        if compile_ms > 0:  # just compiled; drivers such as llvmpipe compile at the first draw: count it
            start = time.perf_counter()
            frame.dispatch((0, 0, 1, 1))
            self.ctx.finish()
            compile_ms += (time.perf_counter() - start) * 1000.0
        cpu_start, wall_start = time.process_time(), time.perf_counter()
        adaptive = settings.adaptive_spp > 0
        tiles = frame.tiles
        total = 2 * len(tiles) if adaptive else len(tiles)
        completed = frame.run_pass(tiles, 0, settings.spp, total, progress, should_cancel)
        if adaptive and completed:
            refine = frame.mark_for_refinement(settings.adaptive_threshold)
            completed = frame.run_pass(refine, settings.spp, settings.adaptive_spp, len(tiles) + len(refine),
                                       progress, should_cancel)
        frame.blank_unrendered()
        if frame.truncated:
            raise RenderError(
                f"{frame.truncated} of {frame.image.shape[0] * frame.image.shape[1]} pixels needed more loop "
                f"iterations than this OpenGL driver allows one pixel ({self.device}: llvmpipe stops after "
                "65,535), so the image would be incomplete; lower the samples per pixel, shadow samples or "
                "depth, or use the BVH (--accel bvh) or a hardware GPU")
        render_ms = (time.perf_counter() - wall_start) * 1000.0
        cpu_ms = (time.process_time() - cpu_start) * 1000.0
        height, width = frame.image.shape[:2]
        stats = {
            "width": width, "height": height, "spp": settings.spp, "max_depth": settings.max_depth,
            "min_contribution": settings.min_contribution, "shadow_samples": settings.shadow_samples,
            "specular": settings.specular, "spheres": len(scene.spheres), "lights": len(scene.lights),
            "path": frame.path, "device": self.device, "compile_ms": round(compile_ms, 3),
            "render_ms": round(render_ms, 3), "cpu_ms": round(cpu_ms, 3), "rays": frame.rays,
            "rays_per_s": round(frame.rays / max(render_ms / 1000.0, 1e-9), 1), "tiles": len(tiles),
            "adaptive_spp": settings.adaptive_spp,
        }
        return RenderResult(image=frame.image, stats=stats, cancelled=not completed)


class _TiledFrame:
    """One render's GPU targets and its host image, filled tile by tile in passes of samples; the second
    pass of adaptive supersampling renders only the pixels its mask marks."""

    def __init__(self, ctx: moderngl.Context, compiled, path: str, settings: RenderSettings, owned: ExitStack):
        _, _, width, height = settings.window()
        self.ctx, self.compiled, self.path, self.spp = ctx, compiled, path, settings.spp
        size = settings.tile_size
        self.tiles = [(x, y, min(size, width - x), min(size, height - y))
                      for y in range(0, height, size) for x in range(0, width, size)]
        self.image = np.full((height, width, 4), np.nan, dtype=np.float32)  # poison: every pixel gets written
        self.marked = None     # adaptive sampling's refine mask, once the first pass is done
        self.rays = self.truncated = self.done = 0

        def own(resource):
            owned.callback(resource.release)
            return resource

        color = own(ctx.texture((width, height), 4, dtype="f4"))
        ray_counts = own(ctx.texture((width, height), 1, dtype="u4"))
        self.framebuffer = own(ctx.framebuffer(color_attachments=[color, ray_counts]))
        # The refine mask of the second pass (a placeholder texel when there is none).
        self.mask = own(ctx.texture((width, height) if settings.adaptive_spp > 0 else (1, 1), 1, dtype="u1"))
        self.mask.use(program.TEXTURE_UNITS["u_refine_mask"])
        if path == "compute":
            color.bind_to_image(program.IMAGE_UNITS["COLOR_IMAGE_UNIT"], read=False, write=True)
            ray_counts.bind_to_image(program.IMAGE_UNITS["RAYS_IMAGE_UNIT"], read=False, write=True)
        else:
            self.framebuffer.use()
            self.vao = own(ctx.vertex_array(compiled, []))

    def dispatch(self, tile: Region) -> None:
        x, y, w, h = tile
        if self.path == "compute":
            self.compiled["u_tile_origin"].value = (x, y)
            self.compiled["u_tile_size"].value = (w, h)
            self.compiled.run((w + 7) // 8, (h + 7) // 8, 1)
            self.ctx.memory_barrier(moderngl.FRAMEBUFFER_BARRIER_BIT)
        else:
            self.framebuffer.viewport = tile
            self.vao.render(moderngl.TRIANGLES, vertices=3)

    def _read(self, tile: Region) -> np.ndarray:
        """The tile's RGBA; its ray counts go into the totals."""
        x, y, w, h = tile
        rgba = np.frombuffer(self.framebuffer.read(viewport=tile, components=4, dtype="f4", attachment=0),
                             dtype=np.float32).reshape(h, w, 4)
        rays = np.frombuffer(self.framebuffer.read(viewport=tile, components=1, dtype="u4", attachment=1),
                             dtype=np.uint32).reshape(h, w)
        self.truncated += int((rays >= LOOP_LIMIT_FLAG).sum())
        self.rays += int((rays & ~LOOP_LIMIT_FLAG).sum(dtype=np.uint64))
        return rgba

    def run_pass(self, tiles: list[Region], first_sample: int, samples: int, total: int,
                 progress: ProgressCallback | None, should_cancel: Callable[[], bool] | None) -> bool:
        """Render ``tiles`` with ``samples`` samples from ``first_sample`` into the image; False if cancelled."""
        self.compiled["u_first_sample"].value = first_sample
        self.compiled["u_spp"].value = samples
        for tile in tiles:
            if should_cancel is not None and should_cancel():
                return False
            self.dispatch(tile)
            rgba = self._read(tile)
            x, y, w, h = tile
            window = self.image[y:y + h, x:x + w]
            if first_sample == 0:
                window[...] = rgba
            else:  # a sample-weighted average with the first pass, where the mask asked for more
                refined = self.marked[y:y + h, x:x + w, None]
                blended = (window * self.spp + rgba * samples) / (self.spp + samples)
                window[...] = np.where(refined, blended, window)
            self.done += 1
            if progress is not None:
                progress(self.done, total, tile, window.copy())
        return True

    def mark_for_refinement(self, threshold: float) -> list[Region]:
        """Mark the pixels that differ from a neighbour, for the second pass; the tiles holding any."""
        self.marked = differs_from_neighbours(self.image, threshold)
        self.mask.write(np.ascontiguousarray(self.marked, dtype=np.uint8).tobytes())
        self.compiled["u_refine_only"].value = True
        return [(x, y, w, h) for x, y, w, h in self.tiles if self.marked[y:y + h, x:x + w].any()]

    def blank_unrendered(self) -> None:
        """Tiles a cancelled first pass never rendered come back black and transparent."""
        for x, y, w, h in self.tiles[self.done:]:
            self.image[y:y + h, x:x + w] = 0.0


_shared: Renderer | None = None


def shared_renderer() -> Renderer:
    """A process-wide renderer, so that programs compiled for one frame serve the next; released by
    :func:`release_shared_renderer` or at exit."""
    global _shared
    if _shared is None:
        _shared = Renderer(os.environ.get("WHITTED_GL_PATH", "auto"))
    return _shared


@atexit.register
def release_shared_renderer() -> None:
    """Close the process-wide renderer, if there is one (the add-on's unregister, and at exit)."""
    global _shared
    if _shared is not None:
        renderer, _shared = _shared, None
        renderer.close()
