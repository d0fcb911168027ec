"""The cost planner that sizes every GPU call, of the one-shot render and of progressive refinement."""

from tracer.planner import FIRST_PIECE, MEASURED_PIXELS, CostPlanner

SAMPLE_MS = 2.0 ** -10   # per pixel and sample: exact in binary, so the sizes below are exact too


def measured(batch: int, pixels: int) -> CostPlanner:
    planner = CostPlanner()
    planner.measure(SAMPLE_MS * (batch + 1) * pixels, batch, pixels)   # a call pays one sample's fixed cost
    return planner


def test_before_any_call_a_small_piece_takes_one_sample():
    planner = CostPlanner()
    assert planner.call_batch(64 * 64, first_of_piece=True) == 1
    assert planner.needs_cutting((0, 0, FIRST_PIECE + 1, 8), (FIRST_PIECE + 1) * 8)
    assert not planner.needs_cutting((0, 0, FIRST_PIECE, FIRST_PIECE), FIRST_PIECE ** 2)


def test_a_call_takes_what_fits_its_budget_at_most_doubling():
    assert measured(1, 64).call_batch(256, first_of_piece=False) == 2        # twice the last batch
    assert measured(255, 64).call_batch(256, first_of_piece=False) == 256    # MAX_BATCH
    # 100 ms at 0.25 ms a sample is 400 samples' worth, one of them the fixed cost; a piece's first call
    # plans for pixels four times dearer.
    assert measured(255, 64).call_batch(256, first_of_piece=True) == 99
    assert measured(1, 64).needs_cutting((0, 0, 256, 256), 256 * 256)         # 65,536 px x 2 samples > 100 ms
    assert not measured(1, 64).needs_cutting((0, 0, 200, 200), 200 * 200)
    assert not measured(1, 64).needs_cutting((0, 0, 256, 256), 40_000)       # a refine pass's marked pixels


def test_a_pass_sizes_the_next_from_its_dearest_tile_and_is_forgotten():
    planner = measured(3, 64)
    planner.measure(SAMPLE_MS * 4 * 16, 3, 16)   # a cheaper tile of the same pass: the dearest counts
    planner.measure(SAMPLE_MS / 2 * 4 * 64, 3, 64)
    planner.end_pass(50.0, 256)                   # 0.25 ms a sample of a full tile: 199 fit, at most 2 x 3
    assert planner.next_pass_batch == 6 and planner.peak_sample_ms is None


def test_a_call_over_a_few_pixels_does_not_make_every_pixel_dear():
    """A refine pass's piece with one marked pixel costs its call's fixed cost: were that taken as the
    pixel's, the next tiles would be cut into thousands of calls."""
    planner = measured(1, 64 * 64)
    planner.measure(2.0, 1, 1)                      # 1 ms a pixel-sample, if it were all the pixel's
    assert planner.peak_sample_ms == SAMPLE_MS
    planner.measure(SAMPLE_MS * 2 * 2 * MEASURED_PIXELS, 1, MEASURED_PIXELS)   # twice as dear, and large enough
    assert planner.peak_sample_ms == 2 * SAMPLE_MS
