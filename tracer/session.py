"""A render session: one scene kept on the GPU between frames, refined sample by sample.

``update(scene, settings, changed)`` re-sends what the changed parts of the scene feed (the scene's
residency, tracer/residency.py) and starts the samples over when anything changed. ``step(budget_ms)``
adds passes of samples that continue the same stratified sequence, so a session run to N samples equals
a one-shot render of N samples bit for bit. ``render`` is the one-shot render, tile by tile with progress
and cancel: ``Renderer.render``. One cost planner (tracer/planner.py) sizes the GPU calls of both; the
frames they fill are tracer/tiled_frame.py's.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import replace
from typing import Callable

import numpy as np

from . import program
from .changes import Change
from .planner import CostPlanner, quarters
from .residency import SceneResidency
from .results import RenderError, RenderResult, check_loop_limit
from .scene import FIRST_SAMPLE_PASSES, RenderSettings, Scene
from .tiled_frame import Region, TiledFrame

ProgressCallback = Callable[[int, int, Region, np.ndarray], None]


class _TileProgress:
    """A one-shot render's tiles done of ``total``, told to ``callback`` after each piece."""

    def __init__(self, callback: ProgressCallback | None, total: int):
        self.callback, self.total, self.done = callback, total, 0

    def piece_done(self, piece: Region, window: np.ndarray, tile_done: bool) -> None:
        self.done += tile_done
        if self.callback is not None:
            self.callback(self.done, self.total, piece, window.copy())


class RenderSession:
    """Owns the GL objects of one scene on one renderer's context; close it (or use ``with``)."""

    def __init__(self, renderer):
        self.renderer = renderer
        self.uploads: Counter = Counter()   # what update() sent, by name: "program", "spheres", ...
        self.samples = 0                    # samples per pixel accumulated since the last change
        self.rays = 0
        self.calls: list[tuple[Region, int, float]] = []   # a one-shot render's GPU calls: (tile, samples, ms)
        self._residency = SceneResidency(renderer)
        self._planner = CostPlanner()
        self._frame: TiledFrame | None = None
        self._frame_key = None
        self._pending: list[Region] = []   # tiles of the progressive pass in progress still to render
        self._pass_batch = 1               # the samples that pass adds

    def __enter__(self) -> "RenderSession":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        if self.renderer.closed:
            return
        with self.renderer.current():
            self._release_frame()
            self._residency.release()

    def update(self, scene: Scene, settings: RenderSettings, changed: Change = Change.ALL) -> set[str]:
        """Make the GPU hold ``scene`` with ``settings``, of which ``changed`` changed since the last
        update; returns what was sent ("program", texture names, "frame"). Unless nothing changed, the
        accumulated samples start over."""
        if changed == Change.NONE and self._residency.spec is not None:
            return set()
        scene.validate()
        settings.validate()
        if len(scene.spheres) == 0:
            raise RenderError("nothing to render: the scene has no spheres")
        sent = self._residency.update(scene, settings, changed)
        spec = self._residency.spec
        frame_key = (settings.window(), settings.tile_size, settings.adaptive_spp > 0, spec)
        if frame_key != self._frame_key:
            with self.renderer.current():
                self._release_frame()
                self._frame = TiledFrame(self.renderer.ctx, self._residency.program, spec.path, settings)
            self._frame_key = frame_key
            sent.add("frame")
        self.samples = self.rays = 0
        self._pending = []
        self._planner = CostPlanner()   # a changed scene costs anew
        self.uploads.update(sent)
        return sent

    def _release_frame(self) -> None:
        if self._frame is not None:
            self._frame.release()
            self._frame = None
            self._frame_key = None

    def _bind(self, compiled, frame: TiledFrame) -> None:
        """The scene and ``frame`` for ``compiled``: another session may have used the context."""
        self._residency.bind(compiled)
        frame.bind()

    def _check_loop_limit(self, frame: TiledFrame) -> None:
        check_loop_limit(frame.take_truncated(), frame.pixels, self.renderer.device, self._residency.spec.accel)

    # ---- progressive refinement -------------------------------------------------------------------

    @property
    def scene(self) -> Scene | None:
        """The scene of the last update."""
        return self._residency.scene

    @property
    def settings(self) -> RenderSettings | None:
        """The settings of the last update."""
        return self._residency.settings

    @property
    def converged(self) -> bool:
        """Every pixel has ``settings.spp`` samples: :meth:`step` has nothing left to add."""
        return self.settings is not None and self.samples >= self.settings.spp and not self._pending

    @property
    def image(self) -> np.ndarray:
        """The region's image as it stands (read it, do not keep it: the next pass writes into it):
        each pixel the average of its samples so far, NaN where none were taken yet."""
        return self._frame.image

    def step(self, budget_ms: float) -> int:
        """Render tiles of passes over the region until ``budget_ms`` is spent (at least one tile) or
        ``settings.spp`` samples are reached; a pass left unfinished goes on at the next call, so no
        call runs much past its budget. Each pass adds a batch of samples sized so that one tile's GPU
        call takes at most half the budget. Returns the number of tiles rendered."""
        settings, frame, planner = self.settings, self._frame, self._planner
        if frame.per_tile:
            raise RenderError(f"progressive refinement needs the {settings.window()[2]}x{settings.window()[3]} "
                              "region in one texture; render it in one go (render())")
        start = time.perf_counter()
        rendered = 0
        with self.renderer.current():
            self._bind(self._residency.program, frame)
            while not self.converged:
                if not self._pending:
                    self._pass_batch = min(planner.next_pass_batch, settings.spp - self.samples)
                    frame.begin_pass(self.samples, self._pass_batch, self.samples + self._pass_batch,
                                     continue_sums=self.samples > 0)
                    self._pending = list(frame.tiles)
                tile, tiles = self._next_call(budget_ms / 2.0)
                tile_start = time.perf_counter()
                frame.render_tile(tile)
                rendered += tiles
                planner.measure((time.perf_counter() - tile_start) * 1000.0, self._pass_batch, tile[2] * tile[3])
                if not self._pending:
                    frame.end_pass()
                    self.samples += self._pass_batch
                    planner.end_pass(budget_ms / 2.0, frame.tile_pixels)   # a slice may run one call past it
                if (time.perf_counter() - start) * 1000.0 >= budget_ms:
                    break
        self._check_loop_limit(frame)
        self.rays += frame.take_rays()
        return rendered

    def _next_call(self, budget_ms: float) -> tuple[Region, int]:
        """The next call of the pass in progress: its first pending tile, joined with the pending tiles after
        it in its row, then (a whole row) with the rows below, while the planner expects the call to fit
        ``budget_ms``: each call costs llvmpipe a dispatch and a read-back besides its pixels, and a small
        one leaves its threads idle. The region and the tiles it joins."""
        x, y, w, h = self._pending.pop(0)
        tiles = 1
        while self._pending:
            next_x, next_y, next_w, _ = self._pending[0]
            if next_y != y or next_x != x + w or not self._planner.fits(budget_ms, self._pass_batch, (w + next_w) * h):
                break
            self._pending.pop(0)
            w, tiles = w + next_w, tiles + 1
        columns, width = self._frame.tiles.columns, self._frame.tiles.width
        while w == width and len(self._pending) >= columns:   # whole rows: the next row's tiles come next
            below = self._pending[columns - 1][3]
            if not self._planner.fits(budget_ms, self._pass_batch, w * (h + below)):
                break
            del self._pending[:columns]
            h, tiles = h + below, tiles + columns
        return (x, y, w, h), tiles

    def advance(self, budget_ms: float) -> RenderResult:
        """:meth:`step`, then a copy of the image and the samples and rays so far."""
        self.step(budget_ms)
        return RenderResult(image=self.image.copy(), stats={"samples": self.samples, "rays": self.rays})

    # ---- the one-shot render ----------------------------------------------------------------------

    def render(self, progress: ProgressCallback | None = None,
               should_cancel: Callable[[], bool] | None = None) -> RenderResult:
        """The one-shot render of ``settings.spp`` samples (and adaptive supersampling), tile by tile."""
        settings, frame, renderer = self.settings, self._frame, self.renderer
        self.calls = []
        with renderer.current():
            self._bind(self._residency.program, frame)
            compile_ms = self._residency.compile_ms
            if compile_ms > 0:  # just compiled; drivers such as llvmpipe compile at the first draw: count it
                start = time.perf_counter()
                frame.dispatch((0, 0, 1, 1))
                renderer.ctx.finish()
                compile_ms += (time.perf_counter() - start) * 1000.0
            cpu_start, wall_start = time.process_time(), time.perf_counter()
            tiles = frame.tiles
            adaptive = settings.adaptive_spp > 0
            tiles_done = _TileProgress(progress, 2 * len(tiles) if adaptive else len(tiles))
            completed = self._render_tiles(frame, tiles, 0, settings.spp, tiles_done, should_cancel)
            if adaptive and completed:
                refine = frame.mark_for_refinement(settings.adaptive_threshold)
                tiles_done.total = len(tiles) + len(refine)
                completed = self._render_tiles(frame, refine, settings.spp, settings.adaptive_spp, tiles_done,
                                               should_cancel)
            passes = {}
            if completed and settings.passes:
                passes = self._render_passes(should_cancel)
                completed = passes is not None
        frame.blank_unrendered(tiles_done.done)
        self._check_loop_limit(frame)
        self.samples = 0   # the frame now holds a one-shot image, not sums a session could continue
        self._pending = []
        render_ms = (time.perf_counter() - wall_start) * 1000.0
        cpu_ms = (time.process_time() - cpu_start) * 1000.0
        return RenderResult(image=frame.image, cancelled=not completed, passes=passes or {},
                            stats=self._stats(frame, compile_ms, render_ms, cpu_ms))

    def _render_passes(self, should_cancel: Callable[[], bool] | None) -> dict | None:
        """The settings' render passes, program by program (program.AUX_PROGRAMS), each into a frame of
        its own, over the image's camera samples and in the same bounded calls; None if cancelled."""
        settings, wanted, passes = self.settings, set(self.settings.passes), {}
        for aux, channels in program.AUX_PROGRAMS.items():
            if not wanted & set(channels):
                continue
            samples = 1 if set(channels) <= set(FIRST_SAMPLE_PASSES) else settings.spp
            compiled = self._residency.pass_program(aux)
            frame = TiledFrame(self.renderer.ctx, compiled, self._residency.spec.path,
                               replace(settings, adaptive_spp=0))
            try:
                self._bind(compiled, frame)
                if not self._render_tiles(frame, frame.tiles, 0, samples, _TileProgress(None, len(frame.tiles)),
                                          should_cancel):
                    return None
                self._check_loop_limit(frame)
                passes.update({name: frame.image[..., first:last].copy()
                               for name, (first, last) in channels.items() if name in wanted})
            finally:
                frame.release()
        return {name: passes[name] for name in settings.passes}

    def _render_tiles(self, frame: TiledFrame, tiles: list[Region], base: int, count: int,
                      tiles_done: _TileProgress, should_cancel: Callable[[], bool] | None) -> bool:
        """Each tile's ``count`` samples from sample ``base`` into ``frame``, in GPU calls the planner
        keeps within its budget, so that no call runs long at any spp or tile size and ``should_cancel``
        is asked before every call: a tile where even one sample would overrun is rendered in pieces.
        ``tiles_done`` hears each piece, its count rising when a tile's last piece is done. A truncated
        pixel (llvmpipe's loop limit) stops the render at its first call. False if cancelled."""
        for tile in tiles:
            pending = [tile]
            while pending:
                piece = pending.pop()
                if self._planner.needs_cutting(piece, frame.work_pixels(piece, refining=base > 0)):
                    pending += reversed(quarters(piece))
                    continue
                window = self._render_piece(frame, piece, base, count, should_cancel)
                if window is None:
                    return False
                tiles_done.piece_done(piece, window, tile_done=not pending)
        return True

    def _render_piece(self, frame: TiledFrame, piece: Region, base: int, count: int,
                      should_cancel: Callable[[], bool] | None) -> np.ndarray | None:
        """``count`` samples of ``piece`` in calls of a batch each; its image pixels, or None if cancelled."""
        done = 0
        pixels = max(frame.work_pixels(piece, refining=base > 0), 1)
        while done < count:
            if should_cancel is not None and should_cancel():
                return None
            batch = min(self._planner.call_batch(pixels, first_of_piece=done == 0), count - done)
            frame.begin_pass(base + done, batch, done + batch, continue_sums=done > 0, base=base)
            start = time.perf_counter()
            window = frame.render_tile(piece)
            frame.end_pass()
            elapsed_ms = (time.perf_counter() - start) * 1000.0
            self.calls.append((piece, batch, elapsed_ms))
            self._check_loop_limit(frame)
            done += batch
            self._planner.measure(elapsed_ms, batch, pixels)
        return window

    def _stats(self, frame: TiledFrame, compile_ms: float, render_ms: float, cpu_ms: float) -> dict:
        settings, scene = self.settings, self.scene
        height, width = frame.image.shape[:2]
        rays = frame.take_rays()
        return {
            "width": width, "height": height, "spp": settings.spp, "max_depth": settings.max_depth,
            "min_contribution": settings.min_contribution, "shadow_samples": settings.shadow_samples,
            "specular": settings.specular, "spheres": len(scene.spheres), "lights": len(scene.lights),
            "path": frame.path, "device": self.renderer.device, "compile_ms": round(compile_ms, 3),
            "render_ms": round(render_ms, 3), "cpu_ms": round(cpu_ms, 3), "rays": rays,
            "rays_per_s": round(rays / max(render_ms / 1000.0, 1e-9), 1), "tiles": len(frame.tiles),
            "adaptive_spp": settings.adaptive_spp, "passes": list(settings.passes), **self._residency.stats,
        }
