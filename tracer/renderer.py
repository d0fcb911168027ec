"""The GPU renderer: one moderngl standalone context, programs cached by specialisation, BVHs cached by
geometry; renders go through a RenderSession (tracer/session.py).

The same tracing code runs as a compute shader (GL 4.3+) or as a fragment shader (GL 3.3+, e.g. macOS),
writing per-pixel sums into an RGBA32F texture and ray counts into an R32UI texture the size of the
rendered region. A tile's samples go in GPU calls of bounded cost, each followed by its read-back, so no
call runs long; a caller sees progress after each tile and can cancel between calls.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import sys
import time
from contextlib import contextmanager
from typing import Callable, NamedTuple

import moderngl
import numpy as np

from . import program
from .bvh import BVH, build_bvh, refit_bvh
from .frame import LoopLimitError, RenderError, RenderResult
from .glstate import preserve_host_context
from .scene import RenderSettings, Scene
from .session import ProgressCallback, RenderSession, SceneTexture


# A refitted tree is kept while its surface-area cost stays within this factor of the cost its tree
# was built with; past it the spheres moved too far from where the tree was built, and it is rebuilt.
REFIT_COST_LIMIT = 1.25


class _CachedBVH(NamedTuple):
    digest: bytes        # of the sphere centres and radii it bounds
    bvh: BVH
    built_cost: float    # BVH.cost when its tree was built (a refit keeps the tree)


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

    def __init__(self, path: str = "auto", refit_bvh: bool = False):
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
        self._bvh_cache: _CachedBVH | None = None
        self.refit_bvh = refit_bvh   # spheres that moved refit the last BVH (interactive sessions)

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self.ctx is None

    @contextmanager
    def current(self):
        """The renderer's context current for the block; the host's is current again afterwards."""
        if self.ctx is None:
            raise RenderError("renderer is closed")
        with preserve_host_context():
            with self.ctx:
                yield

    def close(self) -> None:
        """Release the programs and the context; a second close, or a render after it, raises."""
        with self.current():
            for compiled in self._programs.values():
                compiled.release()
            self._programs.clear()
        with preserve_host_context():
            self.ctx.release()
        self.ctx = None

    # ---- programs ---------------------------------------------------------------------------------

    def program_for(self, spec: program.Specialisation):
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

    def _bvh(self, centers: np.ndarray, radii: np.ndarray) -> tuple[BVH, float]:
        """The BVH over these spheres and its build time (0 when the geometry is unchanged). With
        ``refit_bvh``, spheres that only moved refit the last tree while it stays within REFIT_COST_LIMIT
        of the cost it was built with."""
        digest = hashlib.blake2b(centers.tobytes() + radii.tobytes(), digest_size=16).digest()
        cached = self._bvh_cache
        if cached is not None and cached.digest == digest:
            return cached.bvh, 0.0
        try:
            bvh = None
            if self.refit_bvh and cached is not None and len(cached.bvh.order) == len(radii):
                bvh = refit_bvh(cached.bvh, centers, radii)
                built_cost = cached.built_cost
                if bvh.cost > REFIT_COST_LIMIT * built_cost:
                    bvh = None
            if bvh is None:
                bvh = build_bvh(centers, radii)
                built_cost = bvh.cost
            bvh.records  # laid out once per geometry, like the tree
        except ValueError as error:
            raise RenderError(f"cannot build a BVH over {len(radii)} spheres: {error}") from None
        self._bvh_cache = _CachedBVH(digest, bvh, built_cost)
        return bvh, bvh.build_ms

    def scene_textures(self, scene: Scene, spec: program.Specialisation, split: program.SphereSplit,
                       object_indices: bool = False) -> tuple[list[SceneTexture], dict]:
        """What the program reads (``object_indices``: the object_index pass's too), and the stats of the
        acceleration structure."""
        table = split.table
        bvh, bvh_build_ms = (self._bvh(scene.spheres.centers[table], scene.spheres.radii[table])
                             if spec.accel == "bvh" else (None, 0.0))
        order = table if bvh is None else table[bvh.order]   # the spheres in the table's texel order
        geometry, sphere_materials = program.pack_spheres(scene, spec, order)
        textures = [
            SceneTexture(sphere_materials, spec.sphere_texture_width, "sphere materials", "i4",
                         "u_sphere_material", "SPHERE_MATERIAL_IMAGE_UNIT"),
            SceneTexture(program.pack_materials(scene), spec.material_texture_width, "materials", "f4",
                         "u_materials", "MATERIAL_IMAGE_UNIT"),
            SceneTexture(program.pack_lights(scene), spec.light_texture_width, "lights", "f4", "u_lights",
                         "LIGHT_IMAGE_UNIT"),
            SceneTexture(geometry, spec.sphere_texture_width, "spheres", "f4", "u_spheres", "SPHERE_IMAGE_UNIT")]
        if object_indices:
            textures.append(SceneTexture(scene.spheres.object_indices()[order].astype(np.int32)[:, None],
                                         spec.sphere_texture_width, "object indices", "i4", "u_object_index", None))
        if spec.large:
            textures.append(SceneTexture(program.pack_large_spheres(scene, spec, split),
                                         program.LARGE_TEXELS * spec.large,
                                         "large spheres", "f4", "u_large_spheres", None))
        if bvh is not None:
            textures.append(SceneTexture(bvh.records, program.MAX_TEXTURE_WIDTH, "BVH nodes", "u4", "u_bvh",
                                         "BVH_IMAGE_UNIT"))
        stats = {"accel": spec.accel, "large_spheres": spec.large, "bvh_build_ms": round(bvh_build_ms, 3),
                 "bvh_nodes": 0 if bvh is None else bvh.node_count,
                 "gpu_scene_bytes": sum(texture.texels.nbytes for texture in textures)}
        return textures, stats

    def texture(self, data: SceneTexture) -> moderngl.Texture:
        rows = program.as_texture_rows(data.texels, data.width)
        if rows.shape[0] > self.max_texture_size:
            raise RenderError(f"{data.what}: {len(data.texels)} entries need a {data.width}x{rows.shape[0]} "
                              f"texture, over this GPU's GL_MAX_TEXTURE_SIZE of {self.max_texture_size}")
        texture = self.ctx.texture((data.width, rows.shape[0]), rows.shape[2], rows.tobytes(), dtype=data.dtype)
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return texture

    def check_loop_limit(self, frame, accel: str) -> None:
        """Raise if llvmpipe cut a pixel's loops short in what ``frame`` rendered (``accel``: the scene's
        "bvh" or "none")."""
        truncated, frame.truncated = frame.truncated, 0
        if truncated:
            raise LoopLimitError(truncated, frame.image.shape[0] * frame.image.shape[1], self.device, accel)

    # ---- rendering --------------------------------------------------------------------------------

    def render(self, scene: Scene, settings: RenderSettings, progress: ProgressCallback | None = None,
               should_cancel: Callable[[], bool] | None = None) -> RenderResult:
        """Render ``scene`` (validated) with ``settings``; returns the region's float32 linear RGBA.
        ``progress(done, total, tile, tile_rgba)`` is called after each tile; ``should_cancel()`` is
        asked before each GPU call and a True stops the render (the result is then marked cancelled)."""
        with self.session() as session:
            session.update(scene, settings)
            return session.render(progress, should_cancel)

    def session(self) -> RenderSession:
        """A session that keeps a scene on this renderer's GPU between frames (tracer/session.py)."""
        if self.ctx is None:
            raise RenderError("renderer is closed")
        return RenderSession(self)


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
