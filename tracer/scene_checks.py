"""Validation shared by the scene model's types: the error they raise, the limits they keep to, and
numbers, vectors and colours checked and converted to float64."""

from __future__ import annotations

import math

import numpy as np


class SceneError(ValueError):
    """A scene (or render settings) that the tracer cannot render; the message names the element."""


# Positions reach at most this far from the origin, so that the BVH's slab distances (min - o) / d stay
# finite with |1/d| clamped to 1e20 (shaders/bvh.glsl, visit_record); float32 resolves nothing
# useful out there anyway (its spacing at 1e15 is 6e7).
MAX_COORDINATE = 1e15
FLOAT32_MAX = float(np.finfo(np.float32).max)
MAX_PASS_INDEX = 2 ** 24 - 1   # object and material pass indices: exact in float32


def checked_vector(value, n: int, where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: expected {n} numbers, got {value!r}") from None
    if array.shape != (n,):
        raise SceneError(f"{where}: expected {n} numbers, got {value!r}")
    if not np.all(np.isfinite(array)):
        raise SceneError(f"{where}: NaN or Inf in {array.tolist()}")
    if np.any(np.abs(array) > FLOAT32_MAX):
        raise SceneError(f"{where}: {array.tolist()} is beyond the GPU's float32 range (±{FLOAT32_MAX:.3g})")
    return array


def checked_number(value, where: str, low: float | None = None, high: float | None = None,
         low_open: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise SceneError(f"{where}: NaN or Inf ({number})")
    if abs(number) > FLOAT32_MAX:
        raise SceneError(f"{where}: {number:g} is beyond the GPU's float32 range (±{FLOAT32_MAX:.3g})")
    if low is not None and (number < low or (low_open and number == low)):
        raise SceneError(f"{where}: must be {'>' if low_open else '>='} {low}, got {number}")
    if high is not None and number > high:
        raise SceneError(f"{where}: must be <= {high}, got {number}")
    return number


def checked_direction(value, where: str) -> np.ndarray:
    vector = checked_vector(value, 3, where)
    length = np.linalg.norm(vector)
    if length < 1e-12:
        raise SceneError(f"{where}: zero-length direction")
    return vector / length


def checked_color(value, where: str) -> np.ndarray:
    color = checked_vector(value, 3, where)
    if np.any(color < 0):
        raise SceneError(f"{where}: negative colour {color.tolist()}")
    return color
