"""The GPU renderer: one moderngl standalone context, programs cached by specialisation, BVHs cached by
geometry, and the textures scene data goes in; it knows no scene's layout. Renders go through a
RenderSession (tracer/session.py), which keeps a scene on the GPU (tracer/residency.py).

The same tracing code runs as a compute shader (GL 4.3+) or as a fragment shader (GL 3.3+, e.g. macOS),
writing per-pixel sums into an RGBA32F texture and ray counts into an R32UI texture the size of the
rendered region. A tile's samples go in GPU calls of bounded cost, each followed by its read-back, so no
call runs long; a caller sees progress after each tile and can cancel between calls.
"""

from __future__ import annotations

import hashlib
import sys
import threading
import time
from contextlib import contextmanager
from typing import Callable, NamedTuple

import moderngl
import numpy as np

from . import program
from .bvh import BVH, refit_bvh
from .bvh_build import build_bvh
from .glstate import preserve_host_context
from .results import RenderError, RenderResult
from .scene import RenderSettings, Scene
from .session import ProgressCallback, RenderSession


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
        self._bvh_lock = threading.Lock()   # prepare_bvh may run on another thread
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

    def bvh(self, centers: np.ndarray, radii: np.ndarray) -> tuple[BVH, float]:
        """The BVH over these spheres and its build time (0 when the geometry is unchanged). With
        ``refit_bvh``, spheres that only moved refit the last tree while it stays within REFIT_COST_LIMIT
        of the cost it was built with."""
        hasher = hashlib.blake2b(digest_size=16)
        for array in (centers, radii):   # hashed in place: no copy of millions of spheres
            hasher.update(np.ascontiguousarray(array).data)
        digest = hasher.digest()
        with self._bvh_lock:
            cached = self._bvh_cache
            if cached is not None and cached.digest == digest:
                return cached.bvh, 0.0
            return self._built_bvh(digest, cached, centers, radii)

    def _built_bvh(self, digest: bytes, cached: "_CachedBVH | None", centers: np.ndarray,
                   radii: np.ndarray) -> tuple[BVH, float]:
        """A tree refitted from ``cached`` where that may be done, else built, and cached under ``digest``."""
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

    def prepare_bvh(self, scene: Scene) -> None:
        """Build (or refit) the BVH that the next update of ``scene`` will use, records and all: most of a
        large scene's update, and no GL call, so a front end may run it on another thread. ``scene`` is
        validated here (in place, as an update validates it)."""
        self.bvh(*program.split_spheres(scene.validate()).table_spheres(scene.spheres))

    def texture(self, texels: np.ndarray, width: int, dtype: str, what: str) -> moderngl.Texture:
        """A texture of ``texels`` (n, channels) laid out ``width`` to a row (``what``: for the error
        when they need more rows than the GPU allows); call with the context current."""
        rows = program.as_texture_rows(texels, width)
        if rows.shape[0] > self.max_texture_size:
            raise RenderError(f"{what}: {len(texels)} entries need a {width}x{rows.shape[0]} "
                              f"texture, over this GPU's GL_MAX_TEXTURE_SIZE of {self.max_texture_size}")
        texture = self.ctx.texture((width, rows.shape[0]), rows.shape[2], rows.tobytes(), dtype=dtype)
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return texture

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

