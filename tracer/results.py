"""What the GPU renderer and the float64 reference share: a render's result or its error, and the pixels
adaptive supersampling refines."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class RenderError(RuntimeError):
    """The GPU could not render (no context, a shader that does not compile, a scene over a limit)."""


class LoopLimitError(RenderError):
    """The OpenGL driver cut ``truncated`` of ``pixels`` pixels' loops short (llvmpipe: after 65,535
    iterations), so the image would be incomplete. The message names the tracer's options; a front end
    (the add-on) names its own from the fields."""

    def __init__(self, truncated: int, pixels: int, device: str, accel: str):
        self.truncated, self.pixels, self.device, self.accel = truncated, pixels, device, accel
        bvh = "" if accel == "bvh" else ", use the BVH (--accel bvh)"
        super().__init__(f"{self.cut_short()}; lower the samples per pixel, shadow samples or depth, or raise "
                         f"the minimum contribution{bvh}, or use a hardware GPU")

    def cut_short(self) -> str:
        return (f"{self.truncated} of {self.pixels} pixels needed more loop iterations than this OpenGL "
                f"driver allows one pixel ({self.device}: llvmpipe stops after 65,535), so the image would "
                f"be incomplete")


def check_loop_limit(truncated: int, pixels: int, device: str, accel: str) -> None:
    """Raise LoopLimitError if the driver cut ``truncated`` pixels' loops short (``accel``: the scene's
    "bvh" or "none")."""
    if truncated:
        raise LoopLimitError(truncated, pixels, device, accel)


@dataclass
class RenderResult:
    image: np.ndarray            # (height, width, 4) linear RGBA, row 0 at the top
    stats: dict = field(default_factory=dict)
    cancelled: bool = False
    passes: dict = field(default_factory=dict)   # name (scene.PASSES) -> (height, width, channels) float32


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
