"""A render session: one scene kept on the GPU between frames, refined sample by sample.

``update(scene, settings)`` sends only what differs from the last update (the program, and each scene
texture whose texels differ from those the GPU holds; the camera, world and settings are uniforms) and
starts the samples over when anything differs. ``advance(budget_ms)`` adds passes of samples that continue the
same stratified sequence, so a session run to N samples equals a one-shot render of N samples bit for
bit. ``render`` is the one-shot render, tile by tile with progress and cancel: ``Renderer.render``.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections import Counter
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import replace
from typing import Callable, NamedTuple

import moderngl
import numpy as np

from . import memory, program
from .changes import Change
from .frame import RenderError, RenderResult, differs_from_neighbours
from .layouts import ordered_lights
from .sampling import filter_table
from .scene import FIRST_SAMPLE_PASSES, FLOAT32_MAX, PASSES, RenderSettings, Scene

Region = tuple[int, int, int, int]
ProgressCallback = Callable[[int, int, Region, np.ndarray], None]
MAX_BATCH = 256   # samples per GPU call at most (a batch grows while its calls stay cheap)
FRAME_TARGET_BYTES = 1 << 30   # the two region-sized sum targets at most; larger regions get tile-sized ones
CALL_BUDGET_MS = 100.0
FIRST_PIECE = 128   # pixels a side the first call of a render takes at most, to learn the cost
MIN_PIECE = 8       # pieces no narrower than this
# A piece's first call plans for pixels this many times dearer than the dearest measured so far: a new
# region of the frame (glass after sky) may cost several times what the calls before it saw.
UNSEEN_COST_FACTOR = 4.0
LOOP_LIMIT_FLAG = np.uint32(program.LOOP_LIMIT_FLAG)


class SceneTexture(NamedTuple):
    """Scene data for one sampler: its texels laid out ``width`` to a row."""
    texels: np.ndarray
    width: int
    what: str                 # for error messages
    dtype: str                # moderngl's: "f4", "i4", "u4"
    sampler: str              # the uniform; its texture unit is program.TEXTURE_UNITS[sampler]
    image_unit: str | None    # where the compute path reads it with imageLoad (program.IMAGE_UNITS)

    def same_as(self, other: "SceneTexture") -> bool:
        return (self.width, self.dtype) == (other.width, other.dtype) and np.array_equal(self.texels, other.texels)


class RenderSession:
    """Owns the GL objects of one scene on one renderer's context; close it (or use ``with``)."""

    def __init__(self, renderer):
        self.renderer = renderer
        self.uploads: Counter = Counter()   # what update() sent, by name: "program", "spheres", ...
        self.samples = 0                    # samples per pixel accumulated since the last change
        self.rays = 0
        self.compile_ms = 0.0
        self.scene_stats: dict = {}
        self._textures: dict[str, tuple[moderngl.Texture, SceneTexture]] = {}   # by SceneTexture.what
        self._frame: _TiledFrame | None = None
        self._frame_key = None
        self._uniforms = None    # _uniform_inputs of the last update
        self._pending: list[Region] = []   # tiles of the pass in progress still to render
        self._batch = self._next_batch = 1     # samples of the pass in progress, and of the next one
        self._dearest_ms = 0.0                 # the pass's dearest tile so far, per sample
        self._last_call_batch = 1              # the samples of a one-shot render's last GPU call
        self._pixel_sample_ms = None           # the dearest call so far, per pixel and sample (with its fixed cost)
        self.calls: list[tuple[Region, int, float]] = []   # a one-shot render's GPU calls: (tile, samples, ms)
        self._spec = self._compiled = self._scene = self._settings = None

    def __enter__(self) -> "RenderSession":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        if self.renderer.closed:
            return
        with self.renderer.current():
            self._release_frame()
            for texture, _ in self._textures.values():
                texture.release()
        self._textures.clear()

    # ---- what the GPU holds -----------------------------------------------------------------------

    def update(self, scene: Scene, settings: RenderSettings, changed: Change = Change.ALL) -> set[str]:
        """Make the GPU hold ``scene`` with ``settings``, of which ``changed`` changed since the last
        update; returns what was sent ("program", texture names, "frame"); the accumulated samples start
        over when the scene or settings changed."""
        if changed == Change.NONE and self._spec is not None:
            return set()
        renderer = self.renderer
        scene.validate()
        settings.validate()
        if len(scene.spheres) == 0:
            raise RenderError("nothing to render: the scene has no spheres")
        split = program.split_spheres(scene)
        spec = program.specialise(scene, settings, renderer.path, split)
        textures, self.scene_stats = renderer.scene_textures(scene, spec, split, "object_index" in settings.passes)
        sent = set()
        with renderer.current():
            if spec != self._spec:
                self._compiled, self.compile_ms = renderer.program_for(spec)
                self._spec = spec
                sent.add("program")
            else:
                self.compile_ms = 0.0
            for data in textures:
                if self._upload(data):
                    sent.add(data.what)
            for what in set(self._textures) - {data.what for data in textures}:   # e.g. the BVH, now unused
                self._textures.pop(what)[0].release()
            frame_key = (settings.window(), settings.tile_size, settings.adaptive_spp > 0, spec)
            if frame_key != self._frame_key:
                self._release_frame()
                self._frame = _TiledFrame(renderer.ctx, self._compiled, spec.path, settings)
                self._frame_key = frame_key
                sent.add("frame")
        uniforms = _uniform_inputs(scene, settings)
        if sent or uniforms != self._uniforms:   # a new program, texture or frame, or new uniforms
            self.samples = self.rays = 0
            self._pending = []
            self._batch = self._next_batch = 1
            self._dearest_ms = 0.0
            self._uniforms = uniforms
        self._scene, self._settings = scene, settings
        self.uploads.update(sent)
        return sent

    def _upload(self, data: SceneTexture) -> bool:
        """Send ``data`` unless the GPU holds the same texels; whether it was sent."""
        held = self._textures.get(data.what)
        if held is not None and held[1].same_as(data):
            return False
        if held is not None:
            held[0].release()
        self._textures[data.what] = (self.renderer.texture(data), data)
        return True

    def _release_frame(self) -> None:
        if self._frame is not None:
            self._frame.release()
            self._frame = None
            self._frame_key = None

    def _bind(self) -> None:
        """Texture units, images and uniforms for this session: another session may have used the context."""
        path = self._spec.path
        for texture, data in self._textures.values():
            texture.use(program.TEXTURE_UNITS[data.sampler])
            if data.image_unit is not None and path == "compute":
                texture.bind_to_image(program.IMAGE_UNITS[data.image_unit], read=True, write=False)
            if data.sampler == "u_spheres" and "u_sphere_table" in self._compiled:   # brute force's copy
                self._compiled["u_sphere_table"].write(np.ascontiguousarray(data.texels, dtype=np.float32).tobytes())
        _set_uniforms(self._compiled, self._scene, self._settings)
        self._frame.bind()

    # ---- rendering --------------------------------------------------------------------------------

    @property
    def scene(self) -> Scene | None:
        """The scene of the last update."""
        return self._scene

    @property
    def settings(self) -> RenderSettings | None:
        """The settings of the last update."""
        return self._settings

    @property
    def converged(self) -> bool:
        """Every pixel has ``settings.spp`` samples: :meth:`advance` has nothing left to add."""
        return self._settings is not None and self.samples >= self._settings.spp and not self._pending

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
        settings, frame = self._settings, self._frame
        if frame.per_tile:
            raise RenderError(f"progressive refinement needs the {settings.window()[2]}x{settings.window()[3]} "
                              "region in one texture; render it in one go (render())")
        start = time.perf_counter()
        rendered = 0
        with self.renderer.current():
            self._bind()
            while not self.converged:
                if not self._pending:
                    self._batch = min(self._batch, settings.spp - self.samples)
                    frame.begin_pass(self.samples, self._batch, self.samples + self._batch,
                                     continue_sums=self.samples > 0)
                    self._pending = list(frame.tiles)
                tile = self._pending.pop(0)
                tile_start = time.perf_counter()
                frame.render_tile(tile)
                rendered += 1
                self._learn_cost(tile, (time.perf_counter() - tile_start) * 1000.0, budget_ms)
                if not self._pending:
                    frame.end_pass()
                    self.samples += self._batch
                    self._batch = self._next_batch
                if (time.perf_counter() - start) * 1000.0 >= budget_ms:
                    break
        self.renderer.check_loop_limit(frame, self._spec.accel)
        self.rays += frame.take_rays()
        return rendered

    def advance(self, budget_ms: float) -> RenderResult:
        """:meth:`step`, then a copy of the image and the samples and rays so far."""
        self.step(budget_ms)
        return RenderResult(image=self.image.copy(), stats={"samples": self.samples, "rays": self.rays})

    def _learn_cost(self, tile: Region, elapsed_ms: float, budget_ms: float) -> None:
        """Size the next pass's batch from the dearest tile of this one so that its GPU calls take at
        most half the budget (a slice may run one call past it)."""
        full_tile_ms = pixel_sample_ms(elapsed_ms, self._batch, tile[2] * tile[3]) * self._frame.tile_pixels
        self._dearest_ms = max(self._dearest_ms, full_tile_ms)
        if self._pending:
            return
        self._next_batch = batch_within(budget_ms / 2.0, self._dearest_ms, self._batch)
        self._dearest_ms = 0.0

    def render(self, progress: ProgressCallback | None = None,
               should_cancel: Callable[[], bool] | None = None) -> RenderResult:
        """The one-shot render of ``settings.spp`` samples (and adaptive supersampling), tile by tile."""
        settings, frame, renderer = self._settings, self._frame, self.renderer
        self.calls = []
        with renderer.current():
            self._bind()
            frame.done = 0
            compile_ms = self.compile_ms
            if compile_ms > 0:  # just compiled; drivers such as llvmpipe compile at the first draw: count it
                start = time.perf_counter()
                frame.dispatch((0, 0, 1, 1))
                renderer.ctx.finish()
                compile_ms += (time.perf_counter() - start) * 1000.0
            cpu_start, wall_start = time.process_time(), time.perf_counter()
            tiles = frame.tiles
            adaptive = settings.adaptive_spp > 0
            total = 2 * len(tiles) if adaptive else len(tiles)
            completed = self._render_tiles(tiles, 0, settings.spp, total, progress, should_cancel)
            if adaptive and completed:
                refine = frame.mark_for_refinement(settings.adaptive_threshold)
                completed = self._render_tiles(refine, settings.spp, settings.adaptive_spp, len(tiles) + len(refine),
                                               progress, should_cancel)
            passes = {}
            if completed and settings.passes:
                passes = self._render_passes(should_cancel)
                completed = passes is not None
        frame.blank_unrendered()
        renderer.check_loop_limit(frame, self._spec.accel)
        self.samples = 0   # the frame now holds a one-shot image, not sums a session could continue
        self._pending, frame.current_pass = [], None
        render_ms = (time.perf_counter() - wall_start) * 1000.0
        cpu_ms = (time.process_time() - cpu_start) * 1000.0
        return RenderResult(image=frame.image, cancelled=not completed, passes=passes or {},
                            stats=self._stats(frame, compile_ms, render_ms, cpu_ms))

    def _render_passes(self, should_cancel: Callable[[], bool] | None) -> dict | None:
        """The settings' render passes, program by program (program.AUX_PROGRAMS), over the image's camera
        samples and in the same bounded calls; None if cancelled."""
        settings, wanted, passes = self._settings, set(self._settings.passes), {}
        image = self._spec, self._compiled, self._frame
        try:
            for aux, channels in program.AUX_PROGRAMS.items():
                if not wanted & set(channels):
                    continue
                samples = 1 if set(channels) <= set(FIRST_SAMPLE_PASSES) else settings.spp
                self._spec = replace(image[0], aux=aux)
                self._compiled, _ = self.renderer.program_for(self._spec)
                self._frame = _TiledFrame(self.renderer.ctx, self._compiled, self._spec.path,
                                          replace(settings, adaptive_spp=0))
                try:
                    self._bind()
                    if not self._render_tiles(self._frame.tiles, 0, samples, len(self._frame.tiles), None,
                                              should_cancel):
                        return None
                    self.renderer.check_loop_limit(self._frame, self._spec.accel)
                    passes.update({name: self._frame.image[..., first:last].copy()
                                   for name, (first, last) in channels.items() if name in wanted})
                finally:
                    self._frame.release()
        finally:
            self._spec, self._compiled, self._frame = image
            self._bind()
        return {name: passes[name] for name in settings.passes}

    def _render_tiles(self, tiles: list[Region], base: int, count: int, total: int, progress: ProgressCallback | None,
                      should_cancel: Callable[[], bool] | None) -> bool:
        """Each tile's ``count`` samples from sample ``base``, in GPU calls of about CALL_BUDGET_MS at most,
        so that no call runs long at any spp or tile size and ``should_cancel`` is asked before every
        call: a call takes a batch of samples sized from the calls before (continuing the sums), and a
        tile where even one sample would overrun is rendered in pieces. ``progress`` hears each piece, its
        tile's count rising when the tile's last piece is done. A truncated pixel (llvmpipe's loop limit)
        stops the render at its first call. False if cancelled."""
        frame = self._frame
        for tile in tiles:
            pending = [tile]
            while pending:
                piece = pending.pop()
                if self._too_dear(piece):
                    pending += reversed(quarters(piece))
                    continue
                window = self._render_piece(piece, base, count, should_cancel)
                if window is None:
                    return False
                if not pending:
                    frame.done += 1
                if progress is not None:
                    progress(frame.done, total, piece, window.copy())
        return True

    def _too_dear(self, piece: Region) -> bool:
        """Whether one sample of ``piece`` might overrun a call's budget (before any call: whether it is
        larger than FIRST_PIECE pixels a side, so the first call measures a small piece)."""
        w, h = piece[2], piece[3]
        if max(w, h) < 2 * MIN_PIECE:
            return False
        if self._pixel_sample_ms is None:
            return max(w, h) > FIRST_PIECE
        return self._pixel_sample_ms * w * h * 2 > CALL_BUDGET_MS   # one sample and the fixed cost

    def _render_piece(self, piece: Region, base: int, count: int,
                      should_cancel: Callable[[], bool] | None) -> np.ndarray | None:
        """``count`` samples of ``piece`` in calls of a batch each; its image pixels, or None if cancelled."""
        frame, done = self._frame, 0
        pixels = max(frame.work_pixels(piece, refining=base > 0), 1)
        while done < count:
            if should_cancel is not None and should_cancel():
                return None
            unseen = UNSEEN_COST_FACTOR if done == 0 else 1.0
            batch = 1 if self._pixel_sample_ms is None else \
                batch_within(CALL_BUDGET_MS, unseen * self._pixel_sample_ms * pixels, self._last_call_batch)
            batch = min(batch, count - done)
            frame.begin_pass(base + done, batch, done + batch, continue_sums=done > 0, base=base)
            start = time.perf_counter()
            window = frame.render_tile(piece)
            frame.end_pass()
            elapsed_ms = (time.perf_counter() - start) * 1000.0
            self.calls.append((piece, batch, elapsed_ms))
            self.renderer.check_loop_limit(frame, self._spec.accel)
            done += batch
            # The dearest pixels so far size the next calls (pieces and batches, which at most double): a
            # frame's regions cost differently, and a call must fit the budget wherever in the frame it is.
            self._pixel_sample_ms = max(self._pixel_sample_ms or 0.0, pixel_sample_ms(elapsed_ms, batch, pixels))
            self._last_call_batch = batch
        return window

    def _stats(self, frame: "_TiledFrame", compile_ms: float, render_ms: float, cpu_ms: float) -> dict:
        settings, scene = self._settings, self._scene
        height, width = frame.image.shape[:2]
        rays = frame.take_rays()
        return {
            "width": width, "height": height, "spp": settings.spp, "max_depth": settings.max_depth,
            "min_contribution": settings.min_contribution, "shadow_samples": settings.shadow_samples,
            "specular": settings.specular, "spheres": len(scene.spheres), "lights": len(scene.lights),
            "path": frame.path, "device": self.renderer.device, "compile_ms": round(compile_ms, 3),
            "render_ms": round(render_ms, 3), "cpu_ms": round(cpu_ms, 3), "rays": rays,
            "rays_per_s": round(rays / max(render_ms / 1000.0, 1e-9), 1), "tiles": len(frame.tiles),
            "adaptive_spp": settings.adaptive_spp, "passes": list(settings.passes), **self.scene_stats,
        }


def pixel_sample_ms(elapsed_ms: float, batch: int, pixels: int) -> float:
    """A call's cost per pixel and sample. A call pays a fixed cost per pixel besides its samples (on
    llvmpipe about one sample's: a 1-sample pass costs twice a sample in a batch of 16), so a batch of b
    costs about b + 1 samples."""
    return elapsed_ms / ((batch + 1) * pixels)


def quarters(region: Region) -> list[Region]:
    """``region`` cut in four (two where it is too thin to halve both ways), top-left first."""
    x, y, w, h = region
    xs = [(x, (w + 1) // 2), (x + (w + 1) // 2, w // 2)] if w >= 2 * MIN_PIECE else [(x, w)]
    ys = [(y, (h + 1) // 2), (y + (h + 1) // 2, h // 2)] if h >= 2 * MIN_PIECE else [(y, h)]
    return [(px, py, pw, ph) for py, ph in ys for px, pw in xs]


def batch_within(budget_ms: float, sample_ms: float, batch: int) -> int:
    """The samples a call may take to stay within ``budget_ms``: at least 1, at most twice the last batch
    (costs vary from tile to tile) and MAX_BATCH."""
    fits = int(budget_ms / max(sample_ms, 1e-6)) - 1
    return max(1, min(fits, 2 * batch, MAX_BATCH))


def _uniform_inputs(scene: Scene, settings: RenderSettings) -> bytes:
    """A digest of what reaches the shader as uniforms (the one table of :func:`_scene_uniforms`) and of
    the host-side adaptive threshold: a change starts the samples over."""
    values = [value.hex() if isinstance(value, bytes) else np.asarray(value).tolist()
              for value in _scene_uniforms(scene, settings).values()] + [settings.adaptive_threshold]
    return hashlib.blake2b(repr(values).encode(), digest_size=16).digest()


def _clip_length(camera) -> float:
    """From the near plane to the far one; no far plane: FLOAT32_MAX (a t_max that no hit reaches)."""
    return FLOAT32_MAX if camera.clip_end is None else camera.clip_end - camera.clip_start


def _shadowless_words(scene: Scene) -> list[int]:
    """The lights' cast-no-shadow bits in their shader order, 32 to a word."""
    words = [0] * max(1, math.ceil(len(scene.lights) / 32))
    for ordinal, light in enumerate(ordered_lights(scene)):
        if not light.cast_shadow:
            words[ordinal // 32] |= 1 << (ordinal % 32)
    return words


def _scene_uniforms(scene: Scene, settings: RenderSettings) -> dict:
    """The uniforms that the scene and the settings give, by name: what _set_uniforms writes and what
    _uniform_inputs digests, one table for both."""
    camera = scene.camera
    right, up, forward = camera.basis()
    half = np.array(camera.half_extent(settings.width, settings.height))
    return {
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
        "u_clip_start": camera.clip_start,
        "u_clip_length": _clip_length(camera),
        "u_shadowless": np.array(_shadowless_words(scene), dtype=np.uint32).tobytes(),   # an array: written
        "u_mist": (scene.world.mist_start, 1.0 / scene.world.mist_depth, scene.world.mist_falloff),
        "u_filter_table": tuple(filter_table(settings.pixel_filter, settings.filter_width)),
    }


def _set_uniforms(compiled, scene: Scene, settings: RenderSettings) -> None:
    values = {
        **_scene_uniforms(scene, settings),
        "u_sentinel_iterations": 2,
        "u_refine_only": False,  # set per pass; a cached program keeps the last render's value
        **program.TEXTURE_UNITS,
    }
    for name, value in values.items():
        if name in compiled and isinstance(value, bytes):
            compiled[name].write(value)
        elif name in compiled:  # the compiler drops uniforms a specialisation does not use
            compiled[name].value = value


# Host bytes per pixel besides the image: the copy a caller makes of it (Blender's layout, an 8-bit file).
HOST_COPY_BYTES = 16


def frame_bytes(width: int, height: int, settings: RenderSettings, tile_size: int | None) -> int:
    """What a frame allocates: the host image (float32 RGBA) and a copy of it, the passes' channels, and
    the GPU targets (two sum targets and the ray counts; the refine list or mask with adaptive samples),
    region-sized or, with ``tile_size``, tile-sized. On a CPU OpenGL (llvmpipe) these are host memory too."""
    pixels = width * height
    channels = sum(PASSES[name] for name in settings.passes)
    target_pixels = tile_size * tile_size if tile_size else pixels
    targets = target_pixels * (2 * 16 + 4 + (9 if settings.adaptive_spp > 0 else 0))
    return pixels * (16 + HOST_COPY_BYTES + 4 * channels) + targets


class TileGrid(Sequence):
    """The tiles (x, y, width, height) of a region, rows first, computed when asked for: a frame too
    large to render must not cost a list of all its tiles."""

    def __init__(self, width: int, height: int, size: int):
        self.width, self.height, self.size = width, height, size
        self.columns = -(-width // size)

    def __len__(self) -> int:
        return self.columns * -(-self.height // self.size)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if not -len(self) <= index < len(self):
            raise IndexError(index)
        row, column = divmod(index % len(self), self.columns)
        x, y = column * self.size, row * self.size
        return x, y, min(self.size, self.width - x), min(self.size, self.height - y)


class _TiledFrame:
    """A region's GPU targets and its host image, filled tile by tile in passes of samples. Two sum
    targets take turns: a pass that continues the sums reads one and writes the other. The second pass
    of adaptive supersampling renders only the pixels its mask marks."""

    def __init__(self, ctx: moderngl.Context, compiled, path: str, settings: RenderSettings):
        _, _, width, height = settings.window()
        self.ctx, self.compiled, self.path, self.spp = ctx, compiled, path, settings.spp
        size = settings.tile_size
        self.tile_pixels = size * size
        # Targets of the region's size, unless it is too large for one texture: then of a tile's, which a
        # one-shot render needs (a tile's samples continue only its own sums), not progressive refinement.
        limit = ctx.info["GL_MAX_TEXTURE_SIZE"]
        self.per_tile = max(width, height) > limit or 2 * width * height * 16 > FRAME_TARGET_BYTES
        need = frame_bytes(width, height, settings, size if self.per_tile else None)
        passes = f" with {len(settings.passes)} render passes" if settings.passes else ""
        refused = memory.shortfall(need, f"a {width}x{height} region{passes}")
        if refused:
            raise RenderError(f"{refused}: render it smaller, or in parts (a border region)")
        self.tiles = TileGrid(width, height, size)
        self.image = np.full((height, width, 4), np.nan, dtype=np.float32)  # poison: every pixel gets written
        if self.per_tile and settings.adaptive_spp > 0:
            raise RenderError(f"adaptive samples need the {width}x{height} region in one texture (at most "
                              f"{limit} px a side and {FRAME_TARGET_BYTES >> 20} MiB): render without them, "
                              "or in parts (a border region)")
        self.marked = self.first_pass = None   # adaptive sampling: its refine mask, the first pass
        self.rays = self.truncated = self.done = 0
        self._owned = ExitStack()
        try:
            self._create(*((size, size) if self.per_tile else (width, height)), settings.adaptive_spp > 0)
        except BaseException:
            self._owned.close()
            raise
        self.latest = self.writing = 0   # the target holding the latest sums, the one being written
        self.current_pass = None         # (first sample, samples, divisor, continue sums, base) while one runs

    def _create(self, width: int, height: int, adaptive: bool) -> None:
        ctx = self.ctx

        def own(resource):
            self._owned.callback(resource.release)
            return resource

        ray_counts = own(ctx.texture((width, height), 1, dtype="u4"))
        # The compute path's refine pass runs only the marked pixels, from a list (compute.glsl).
        self.compact_refine = adaptive and self.path == "compute"
        rows = math.ceil(width * height / program.REFINE_LIST_WIDTH) if self.compact_refine else 1
        self.refine_list = own(ctx.texture((program.REFINE_LIST_WIDTH if self.compact_refine else 1, rows), 2,
                                           dtype="i4"))
        self.sums = [own(ctx.texture((width, height), 4, dtype="f4")) for _ in range(2)]
        self.framebuffers = [own(ctx.framebuffer(color_attachments=[sums, ray_counts])) for sums in self.sums]
        self.ray_counts = ray_counts
        # The fragment path's refine mask for the second pass (a placeholder texel when there is none).
        masked = adaptive and not self.compact_refine
        self.mask = own(ctx.texture((width, height) if masked else (1, 1), 1, dtype="u1"))
        self.vao = own(ctx.vertex_array(self.compiled, [])) if self.path == "fragment" else None

    def release(self) -> None:
        self._owned.close()

    def bind(self) -> None:
        self.mask.use(program.TEXTURE_UNITS["u_refine_mask"])
        self.refine_list.use(program.TEXTURE_UNITS["u_refine_list"])
        if self.path == "compute":
            self.ray_counts.bind_to_image(program.IMAGE_UNITS["RAYS_IMAGE_UNIT"], read=False, write=True)
        if self.current_pass is not None:   # resume it: another session may have used the program
            self._configure_pass()
        else:
            self._target(self.latest)

    def _target(self, index: int) -> None:
        """Write the next tiles into sum target ``index``; the other one holds the earlier sums."""
        self.sums[1 - index].use(program.TEXTURE_UNITS["u_previous"])
        if self.path == "compute":
            self.sums[1 - index].bind_to_image(program.IMAGE_UNITS["PREVIOUS_IMAGE_UNIT"], read=True, write=False)
            self.sums[index].bind_to_image(program.IMAGE_UNITS["COLOR_IMAGE_UNIT"], read=False, write=True)
        else:
            self.framebuffers[index].use()

    def _in_targets(self, tile: Region) -> Region:
        """Where ``tile`` lies in the targets."""
        x, y, w, h = tile
        return (0, 0, w, h) if self.per_tile else tile

    def listing(self) -> bool:
        """Whether the pass in progress dispatches a list of the pixels it refines."""
        return self.compact_refine and self.current_pass is not None and self.current_pass[4] > 0

    def work_pixels(self, tile: Region, refining: bool) -> int:
        """The pixels a call over ``tile`` renders: in a refine pass that dispatches a list, the marked ones."""
        x, y, w, h = tile
        return int(self.marked[y:y + h, x:x + w].sum()) if refining and self.compact_refine else w * h

    def dispatch(self, tile: Region) -> None:
        x, y, w, h = tile
        if "u_target_origin" in self.compiled:
            self.compiled["u_target_origin"].value = (x, y) if self.per_tile else (0, 0)
        if self.path == "compute" and self.listing():
            rows, columns = np.nonzero(self.marked[y:y + h, x:x + w])
            listed = np.zeros((self.refine_list.height * program.REFINE_LIST_WIDTH, 2), dtype=np.int32)
            listed[:len(rows), 0], listed[:len(rows), 1] = columns + x, rows + y
            self.refine_list.write(listed.tobytes())
            self.compiled["u_refine_count"].value = len(rows)
            if len(rows):
                self.compiled.run((len(rows) + 63) // 64, 1, 1)
                self.ctx.memory_barrier(moderngl.FRAMEBUFFER_BARRIER_BIT | moderngl.TEXTURE_FETCH_BARRIER_BIT)
        elif self.path == "compute":
            if "u_refine_count" in self.compiled:
                self.compiled["u_refine_count"].value = 0
            self.compiled["u_tile_origin"].value = (x, y)
            self.compiled["u_tile_size"].value = (w, h)
            self.compiled.run((w + 7) // 8, (h + 7) // 8, 1)
            self.ctx.memory_barrier(moderngl.FRAMEBUFFER_BARRIER_BIT | moderngl.TEXTURE_FETCH_BARRIER_BIT)
        else:
            self.framebuffers[self.writing].viewport = self._in_targets(tile)
            self.vao.render(moderngl.TRIANGLES, vertices=3)

    def _read(self, tile: Region) -> np.ndarray:
        """The tile's sums; its ray counts go into the totals."""
        x, y, w, h = tile
        framebuffer, where = self.framebuffers[self.writing], self._in_targets(tile)
        rgba = np.frombuffer(framebuffer.read(viewport=where, components=4, dtype="f4", attachment=0),
                             dtype=np.float32).reshape(h, w, 4)
        rays = np.frombuffer(framebuffer.read(viewport=where, components=1, dtype="u4", attachment=1),
                             dtype=np.uint32).reshape(h, w)
        if self.listing():   # the unlisted pixels hold counts of earlier calls
            rays = rays[self.marked[y:y + h, x:x + w]]
        self.truncated += int((rays >= LOOP_LIMIT_FLAG).sum())
        self.rays += int((rays & ~LOOP_LIMIT_FLAG).sum(dtype=np.uint64))
        return rgba

    def take_rays(self) -> int:
        rays, self.rays = self.rays, 0
        return rays

    def begin_pass(self, first_sample: int, samples: int, divisor: int, continue_sums: bool, base: int = 0) -> None:
        """Start a pass of ``samples`` samples from ``first_sample``: its tiles' image pixels get the
        sums over ``divisor``; ``continue_sums`` adds them to the sums of the earlier passes. ``base`` is
        where the sums began: 0, or settings.spp for adaptive refinement, whose average is blended with
        the first pass's image where the mask marks a pixel."""
        self.writing = 1 - self.latest if continue_sums else self.latest
        self.current_pass = (first_sample, samples, divisor, continue_sums, base)
        self._configure_pass()

    def _configure_pass(self) -> None:
        first_sample, samples, _, continue_sums, _ = self.current_pass
        self._target(self.writing)
        self.compiled["u_first_sample"].value = first_sample
        self.compiled["u_spp"].value = samples
        if "u_continue" in self.compiled:
            self.compiled["u_continue"].value = continue_sums

    def render_tile(self, tile: Region) -> np.ndarray:
        """Render one tile of the pass in progress into the image; returns the tile's image pixels."""
        _, _, divisor, _, base = self.current_pass
        self.dispatch(tile)
        rgba = self._read(tile) / np.float32(divisor)
        x, y, w, h = tile
        window = self.image[y:y + h, x:x + w]
        if base == 0:
            window[...] = rgba
        else:  # a sample-weighted average with the first pass, where the mask asked for more
            refined = self.marked[y:y + h, x:x + w, None]
            first = self.first_pass[y:y + h, x:x + w]
            blended = (first * self.spp + rgba * divisor) / (self.spp + divisor)
            window[...] = np.where(refined, blended, first)
        return window

    def end_pass(self) -> None:
        self.latest = self.writing
        self.current_pass = None

    def mark_for_refinement(self, threshold: float) -> list[Region]:
        """Mark the pixels that differ from a neighbour, for the second pass; the tiles holding any."""
        self.marked = differs_from_neighbours(self.image, threshold)
        self.first_pass = self.image.copy()
        if not self.compact_refine:   # the compute path lists the pixels instead (dispatch)
            self.mask.write(np.ascontiguousarray(self.marked, dtype=np.uint8).tobytes())
            self.compiled["u_refine_only"].value = True
        return [(x, y, w, h) for x, y, w, h in self.tiles if self.marked[y:y + h, x:x + w].any()]

    def blank_unrendered(self) -> None:
        """Tiles a cancelled first pass never rendered come back black and transparent."""
        for x, y, w, h in self.tiles[self.done:]:
            self.image[y:y + h, x:x + w] = 0.0
