"""The GPU renderer: one moderngl standalone context, programs cached by specialisation, tiled renders.

The same tracing code runs as a compute shader (GL 4.3+) or as a fragment shader (GL 3.3+, e.g. macOS),
writing into an RGBA32F colour texture and an R32UI ray-count texture the size of the rendered region.
Each tile is one GPU call followed by its read-back, so no call runs long, a caller sees progress and
can cancel between tiles.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import moderngl
import numpy as np

from . import program
from .bvh import BVH, build_bvh
from .glstate import preserve_host_context
from .sampling import filter_table
from .scene import RenderSettings, Scene

Region = tuple[int, int, int, int]
LOOP_LIMIT_FLAG = np.uint32(0x80000000)  # set in a pixel's ray count when its loops were cut short
MASK_UNIT = 5                            # texture unit of adaptive sampling's refine mask
ProgressCallback = Callable[[int, int, Region, np.ndarray], None]


class RenderError(RuntimeError):
    """The GPU could not render (no context, a shader that does not compile, a scene over a limit)."""


@dataclass
class RenderResult:
    image: np.ndarray            # (height, width, 4) float32 linear RGBA, row 0 at the top
    stats: dict = field(default_factory=dict)
    cancelled: bool = False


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
    host had current before is current again afterwards."""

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

    @contextmanager
    def _current(self):
        with preserve_host_context():
            with self.ctx:
                yield

    def close(self) -> None:
        with self._current():
            for compiled in self._programs.values():
                compiled.release()
            self._programs.clear()
        with preserve_host_context():
            self.ctx.release()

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

    def _texture(self, texels: np.ndarray, width: int, what: str, dtype: str) -> moderngl.Texture:
        rows = program.as_texture_rows(texels, width)
        if rows.shape[0] > self.max_texture_size:
            raise RenderError(f"{what}: {len(texels)} entries need a {width}x{rows.shape[0]} texture, over "
                              f"this GPU's GL_MAX_TEXTURE_SIZE of {self.max_texture_size}")
        texture = self.ctx.texture((width, rows.shape[0]), rows.shape[2], rows.tobytes(), dtype=dtype)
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
        }
        for name, value in values.items():
            if name in compiled:  # the compiler drops uniforms a specialisation does not use
                compiled[name].value = value
        units = {"u_spheres": 0, "u_sphere_material": 1, "u_materials": 2, "u_lights": 3, "u_bvh": 4,
                 "u_refine_mask": MASK_UNIT}
        for name, unit in units.items():
            if name in compiled:
                compiled[name].value = unit

    # ---- rendering --------------------------------------------------------------------------------

    def render(self, scene: Scene, settings: RenderSettings, progress: ProgressCallback | None = None,
               should_cancel: Callable[[], bool] | None = None) -> RenderResult:
        """Render ``scene`` (validated) with ``settings``; returns the region's float32 linear RGBA.
        ``progress(done, total, tile, tile_rgba)`` is called after each tile; ``should_cancel()`` is
        asked before each tile and a True stops the render (the result is then marked cancelled)."""
        scene.validate()
        settings.validate()
        if len(scene.spheres) == 0:
            raise RenderError("nothing to render: the scene has no spheres")
        spec = program.specialise(scene, settings, self.path)
        _, _, width, height = settings.window()
        bvh, bvh_build_ms = self._bvh(scene) if spec.accel == "bvh" else (None, 0.0)
        geometry, sphere_materials = program.pack_spheres(scene, None if bvh is None else bvh.order)
        # (texels, texture width, name, dtype, texture unit, image unit on the compute path or None)
        textures = [(sphere_materials, spec.sphere_texture_width, "sphere materials", "i4", 1, None),
                    (program.pack_materials(scene), spec.material_texture_width, "materials", "f4", 2, None),
                    (program.pack_lights(scene), spec.light_texture_width, "lights", "f4", 3, None),
                    (geometry, spec.sphere_texture_width, "spheres", "f4", 0, 2)]
        if bvh is not None:
            textures.append((bvh.records, program.MAX_TEXTURE_WIDTH, "BVH nodes", "u4", 4, 3))
        scene_stats = {"accel": spec.accel, "bvh_build_ms": round(bvh_build_ms, 3),
                       "bvh_nodes": 0 if bvh is None else bvh.node_count,
                       "gpu_scene_bytes": sum(entry[0].nbytes for entry in textures)}
        with self._current():
            compiled, compile_ms = self._program(spec)
            # Create everything before binding: moderngl creates a texture on the active unit.
            resources = [self._texture(texels, width, what, dtype) for texels, width, what, dtype, *_ in textures]
            color = self.ctx.texture((width, height), 4, dtype="f4")
            rays = self.ctx.texture((width, height), 1, dtype="u4")
            for texture, (*_, unit, image_unit) in zip(resources, textures):
                texture.use(unit)
                if image_unit is not None and spec.path == "compute":
                    texture.bind_to_image(image_unit, read=True, write=False)
            framebuffer = self.ctx.framebuffer(color_attachments=[color, rays])
            resources += [color, rays, framebuffer]
            try:
                self._set_uniforms(compiled, scene, settings)
                result = self._render_tiles(compiled, spec, settings, framebuffer, color, rays, compile_ms,
                                            scene, progress, should_cancel)
            finally:
                for resource in resources:
                    resource.release()
        result.stats.update(scene_stats)
        return result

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

    def _render_tiles(self, compiled, spec, settings, framebuffer, color, rays, compile_ms, scene,
                      progress, should_cancel) -> RenderResult:
        _, _, width, height = settings.window()
        tile = settings.tile_size
        tiles = [(x, y, min(tile, width - x), min(tile, height - y))
                 for y in range(0, height, tile) for x in range(0, width, tile)]
        image = np.full((height, width, 4), np.nan, dtype=np.float32)  # poison: every pixel gets written
        ray_total = truncated = 0
        cancelled = False
        if spec.path == "compute":
            color.bind_to_image(0, read=False, write=True)
            rays.bind_to_image(1, read=False, write=True)
        else:
            framebuffer.use()
            vao = self.ctx.vertex_array(compiled, [])

        def dispatch(x: int, y: int, w: int, h: int) -> None:
            if spec.path == "compute":
                compiled["u_tile_origin"].value = (x, y)
                compiled["u_tile_size"].value = (w, h)
                compiled.run((w + 7) // 8, (h + 7) // 8, 1)
                self.ctx.memory_barrier(moderngl.FRAMEBUFFER_BARRIER_BIT)
            else:
                framebuffer.viewport = (x, y, w, h)
                vao.render(moderngl.TRIANGLES, vertices=3)

        if compile_ms > 0:  # just compiled; drivers such as llvmpipe compile at the first draw: count it
            start = time.perf_counter()
            dispatch(0, 0, 1, 1)
            self.ctx.finish()
            compile_ms += (time.perf_counter() - start) * 1000.0
        cpu_start, wall_start = time.process_time(), time.perf_counter()
        adaptive = settings.adaptive_spp > 0
        # The refine mask of adaptive sampling's second pass (a placeholder texel when there is none).
        mask = self.ctx.texture((width, height) if adaptive else (1, 1), 1, dtype="u1")
        mask.use(MASK_UNIT)
        done = 0

        def run_pass(pass_tiles, first_sample: int, samples: int, total: int) -> bool:
            """Render `pass_tiles` with `samples` samples from `first_sample` into `image`; False if cancelled."""
            nonlocal done, ray_total, truncated
            compiled["u_first_sample"].value = first_sample
            compiled["u_spp"].value = samples
            for x, y, w, h in pass_tiles:
                if should_cancel is not None and should_cancel():
                    return False
                dispatch(x, y, w, h)
                tile_rgba = np.frombuffer(framebuffer.read(viewport=(x, y, w, h), components=4, dtype="f4",
                                                           attachment=0), dtype=np.float32).reshape(h, w, 4)
                tile_rays = np.frombuffer(framebuffer.read(viewport=(x, y, w, h), components=1, dtype="u4",
                                                           attachment=1), dtype=np.uint32).reshape(h, w)
                truncated += int((tile_rays >= LOOP_LIMIT_FLAG).sum())
                ray_total += int((tile_rays & ~LOOP_LIMIT_FLAG).sum(dtype=np.uint64))
                if first_sample == 0:
                    image[y:y + h, x:x + w] = tile_rgba
                else:  # a sample-weighted average with the first pass, where the mask asked for more
                    refined = marked[y:y + h, x:x + w, None]
                    blended = (image[y:y + h, x:x + w] * settings.spp + tile_rgba * samples) / (settings.spp + samples)
                    image[y:y + h, x:x + w] = np.where(refined, blended, image[y:y + h, x:x + w])
                done += 1
                if progress is not None:
                    progress(done, total, (x, y, w, h), image[y:y + h, x:x + w].copy())
            return True

        try:
            cancelled = not run_pass(tiles, 0, settings.spp, 2 * len(tiles) if adaptive else len(tiles))
            if adaptive and not cancelled:
                marked = differs_from_neighbours(image, settings.adaptive_threshold)
                mask.write(np.ascontiguousarray(marked, dtype=np.uint8).tobytes())
                compiled["u_refine_only"].value = True
                refine = [t for t in tiles if marked[t[1]:t[1] + t[3], t[0]:t[0] + t[2]].any()]
                cancelled = not run_pass(refine, settings.spp, settings.adaptive_spp, len(tiles) + len(refine))
        finally:
            mask.release()
            if spec.path == "fragment":
                vao.release()
        if cancelled and done < len(tiles):  # tiles never rendered come back black and transparent
            for x, y, w, h in tiles[done:]:
                image[y:y + h, x:x + w] = 0.0
        if truncated:
            raise RenderError(
                f"{truncated} of {width * height} pixels needed more loop iterations than this OpenGL "
                f"driver allows one pixel ({self.device}: llvmpipe stops after 65,535), so the image "
                "would be incomplete; lower the samples per pixel, shadow samples or depth, or use the "
                "BVH (--accel bvh) or a hardware GPU")
        render_ms = (time.perf_counter() - wall_start) * 1000.0
        cpu_ms = (time.process_time() - cpu_start) * 1000.0
        stats = {
            "width": width, "height": height, "spp": settings.spp, "max_depth": settings.max_depth,
            "min_contribution": settings.min_contribution, "shadow_samples": settings.shadow_samples,
            "specular": settings.specular, "spheres": len(scene.spheres), "lights": len(scene.lights),
            "path": spec.path, "device": self.device, "compile_ms": round(compile_ms, 3),
            "render_ms": round(render_ms, 3), "cpu_ms": round(cpu_ms, 3), "rays": ray_total,
            "rays_per_s": round(ray_total / max(render_ms / 1000.0, 1e-9), 1), "tiles": len(tiles),
            "adaptive_spp": settings.adaptive_spp,
        }
        return RenderResult(image=image, stats=stats, cancelled=cancelled)


def differs_from_neighbours(image: np.ndarray, threshold: float) -> np.ndarray:
    """Pixels whose RGBA differs from a 4-neighbour's by more than `threshold` in contrast
    |a - b| / (a + b) (worst channel): where Whitted's adaptive supersampling adds samples."""
    marked = np.zeros(image.shape[:2], dtype=bool)
    for axis in (0, 1):
        a = np.take(image, np.arange(image.shape[axis] - 1), axis=axis)
        b = np.take(image, np.arange(1, image.shape[axis]), axis=axis)
        contrast = (np.abs(a - b) / (np.abs(a) + np.abs(b) + 1e-6)).max(axis=2) > threshold
        lead = [slice(None)] * 2
        lead[axis] = slice(0, -1)
        marked[tuple(lead)] |= contrast
        lead[axis] = slice(1, None)
        marked[tuple(lead)] |= contrast
    return marked


_shared: Renderer | None = None


def shared_renderer() -> Renderer:
    """A process-wide renderer, so that programs compiled for one frame serve the next."""
    global _shared
    if _shared is None:
        _shared = Renderer(os.environ.get("WHITTED_GL_PATH", "auto"))
    return _shared
