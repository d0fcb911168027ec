"""A region's GPU targets and its host image, filled tile by tile in passes of samples (TiledFrame), the
tiles it is cut into (TileGrid) and what it allocates (frame_bytes)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from contextlib import ExitStack

import moderngl
import numpy as np

from . import memory, program
from .results import RenderError, differs_from_neighbours
from .scene import PASSES, RenderSettings

Region = tuple[int, int, int, int]
FRAME_TARGET_BYTES = 1 << 30   # the two region-sized sum targets at most; larger regions get tile-sized ones
LOOP_LIMIT_FLAG = np.uint32(program.LOOP_LIMIT_FLAG)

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


class TiledFrame:
    """A region's GPU targets and its host image, filled tile by tile in passes of samples. Two sum
    targets take turns: a pass that continues the sums reads one and writes the other. The second pass
    of adaptive supersampling renders only the pixels its mask marks."""

    def __init__(self, ctx: moderngl.Context, compiled, path: str, settings: RenderSettings):
        _, _, width, height = settings.window()
        self.ctx, self.compiled, self.path = ctx, compiled, path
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
        self._rays = self._truncated = 0   # since they were last taken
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
        self._truncated += int((rays >= LOOP_LIMIT_FLAG).sum())
        self._rays += int((rays & ~LOOP_LIMIT_FLAG).sum(dtype=np.uint64))
        return rgba

    @property
    def pixels(self) -> int:
        return self.image.shape[0] * self.image.shape[1]

    def take_rays(self) -> int:
        rays, self._rays = self._rays, 0
        return rays

    def take_truncated(self) -> int:
        """The pixels whose loops the driver cut short since the last call (LOOP_LIMIT_FLAG)."""
        truncated, self._truncated = self._truncated, 0
        return truncated

    def begin_pass(self, first_sample: int, samples: int, divisor: int, continue_sums: bool, base: int = 0) -> None:
        """Start a pass of ``samples`` samples from ``first_sample``: its tiles' image pixels get the
        sums over ``divisor``; ``continue_sums`` adds them to the sums of the earlier passes. ``base`` is
        where the sums began: 0, or for adaptive refinement the samples of the first pass (settings.spp),
        with whose image its average is blended, weighted by samples, where the mask marks a pixel."""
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
            blended = (first * base + rgba * divisor) / (base + divisor)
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

    def blank_unrendered(self, tiles_done: int) -> None:
        """Tiles a cancelled first pass never rendered (those after its first ``tiles_done``) come back
        black and transparent."""
        for x, y, w, h in self.tiles[tiles_done:]:
            self.image[y:y + h, x:x + w] = 0.0
