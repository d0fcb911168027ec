"""How much work a GPU call takes: one cost planner for the one-shot render and progressive refinement.

Every call is measured (its cost per pixel and sample); the dearest so far sizes the next calls. The
one-shot render sizes each call's batch of samples to CALL_BUDGET_MS and cuts a tile where one sample
would overrun into pieces; progressive refinement sizes each pass's batch so that its dearest tile's
call takes the caller's budget. Either way a batch at most doubles from one call to the next, since a
frame's regions cost differently (glass after sky).
"""

from __future__ import annotations

Region = tuple[int, int, int, int]
MAX_BATCH = 256   # samples per GPU call at most (a batch grows while its calls stay cheap)
CALL_BUDGET_MS = 100.0
FIRST_PIECE = 128   # pixels a side the first call of a render takes at most, to learn the cost
MIN_PIECE = 8       # pieces no narrower than this
# A piece's first call plans for pixels this many times dearer than the dearest measured so far: a new
# region of the frame may cost several times what the calls before it saw.
UNSEEN_COST_FACTOR = 4.0
# A call over fewer pixels costs mostly the call itself (its dispatch and read-back): a refine pass's piece
# with a few marked pixels would make every pixel look dear and cut the frame into thousands of calls.
MEASURED_PIXELS = 1024


class CostPlanner:
    """The measured costs of one scene's GPU calls and the sizes they give the next calls."""

    def __init__(self):
        self.peak_sample_ms: float | None = None   # the dearest call measured, per pixel and sample
        self.last_batch = 1                        # the samples of the last call measured
        self.next_pass_batch = 1                   # the samples of progressive refinement's next pass

    def measure(self, elapsed_ms: float, batch: int, pixels: int) -> None:
        """Learn from a call of ``batch`` samples over ``pixels`` pixels that took ``elapsed_ms`` (a call over
        fewer than MEASURED_PIXELS only while nothing else is measured)."""
        if pixels >= MEASURED_PIXELS or self.peak_sample_ms is None:
            self.peak_sample_ms = max(self.peak_sample_ms or 0.0, pixel_sample_ms(elapsed_ms, batch, pixels))
        self.last_batch = batch

    # ---- the one-shot render: each call within CALL_BUDGET_MS ----------------------------------------

    def needs_cutting(self, piece: Region, pixels: int) -> bool:
        """Whether one sample of the ``pixels`` a call over ``piece`` renders (a refine pass's: the marked
        ones) might overrun a call's budget (before any call: whether the piece is larger than FIRST_PIECE
        pixels a side, so the first call measures a small piece)."""
        w, h = piece[2], piece[3]
        if max(w, h) < 2 * MIN_PIECE:
            return False
        if self.peak_sample_ms is None:
            return max(w, h) > FIRST_PIECE
        return self.peak_sample_ms * pixels * 2 > CALL_BUDGET_MS   # one sample and the fixed cost

    def call_batch(self, pixels: int, first_of_piece: bool) -> int:
        """The samples of the next call over ``pixels`` pixels (the first call of a piece plans for
        pixels UNSEEN_COST_FACTOR times dearer than the dearest seen)."""
        if self.peak_sample_ms is None:
            return 1
        unseen = UNSEEN_COST_FACTOR if first_of_piece else 1.0
        return batch_within(CALL_BUDGET_MS, unseen * self.peak_sample_ms * pixels, self.last_batch)

    # ---- progressive refinement: each pass's tiles within the caller's budget -------------------------

    def fits(self, budget_ms: float, batch: int, pixels: int) -> bool:
        """Whether a call of ``batch`` samples over ``pixels`` pixels is expected to take at most ``budget_ms``
        (never before a call of the pass has been measured)."""
        return self.peak_sample_ms is not None and self.peak_sample_ms * (batch + 1) * pixels <= budget_ms

    def end_pass(self, budget_ms: float, tile_pixels: int) -> None:
        """Size the next pass's batch from the dearest tile of the pass just ended (its calls of
        ``tile_pixels`` pixels at most), so that its calls take ``budget_ms``; the next pass is measured
        afresh."""
        self.next_pass_batch = batch_within(budget_ms, self.peak_sample_ms * tile_pixels, self.last_batch)
        self.peak_sample_ms = None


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
