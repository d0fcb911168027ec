"""Helpers shared by the tracer tests."""

import numpy as np


def relative_error(gpu: np.ndarray, reference: np.ndarray, floor: float = 1e-2) -> np.ndarray:
    """Per-pixel worst channel of |gpu - ref| / (|ref| + floor): relative for bright pixels, absolute
    (in units of `floor`) for dark ones."""
    gpu = np.asarray(gpu, dtype=np.float64)
    return (np.abs(gpu - reference) / (np.abs(reference) + floor)).max(axis=2)
