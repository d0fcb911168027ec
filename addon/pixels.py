"""The tracer's RGBA -> Blender's pixels, for the render result (F12) and the viewport alike."""

import numpy as np


def to_blender_pixels(rgba: np.ndarray, background: np.ndarray, transparent: bool) -> np.ndarray:
    """Tracer RGBA (row 0 at the top, background in RGB, alpha = coverage) -> Blender's Combined
    (row 0 at the bottom; opaque, or premultiplied over a transparent film)."""
    pixels = np.array(rgba[::-1], dtype=np.float32, copy=True)   # the one copy: the rest is in place
    if transparent:
        # Camera samples that missed every sphere added exactly the background: take it out again.
        pixels[..., :3] -= (1.0 - pixels[..., 3:4]) * background.astype(np.float32)
        np.maximum(pixels[..., :3], 0.0, out=pixels[..., :3])
    else:
        pixels[..., 3] = 1.0
    return pixels
