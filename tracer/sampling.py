"""Sampling shared by the GPU tracer and the float64 reference.

The integer functions mirror ``shaders/sampling.glsl`` bit for bit (uint32 arithmetic), so both renderers
use the same sample positions; the pixel filter's inverse-CDF table is built here and uploaded.
"""

from __future__ import annotations

import numpy as np

FILTER_TABLE_SIZE = 256
U32 = np.uint32


def _u32(value) -> np.ndarray:
    return np.asarray(value).astype(U32)


def pcg_hash(v) -> np.ndarray:
    v = _u32(v)
    with np.errstate(over="ignore"):
        state = v * U32(747796405) + U32(2891336453)
        word = ((state >> ((state >> U32(28)) + U32(4))) ^ state) * U32(277803737)
    return (word >> U32(22)) ^ word


def hash_pair(a, b) -> np.ndarray:
    return pcg_hash(_u32(a) ^ pcg_hash(b))


def reverse_bits(v) -> np.ndarray:
    v = _u32(v)
    v = ((v >> U32(1)) & U32(0x55555555)) | ((v & U32(0x55555555)) << U32(1))
    v = ((v >> U32(2)) & U32(0x33333333)) | ((v & U32(0x33333333)) << U32(2))
    v = ((v >> U32(4)) & U32(0x0F0F0F0F)) | ((v & U32(0x0F0F0F0F)) << U32(4))
    v = ((v >> U32(8)) & U32(0x00FF00FF)) | ((v & U32(0x00FF00FF)) << U32(8))
    return (v >> U32(16)) | (v << U32(16))


def sobol_second_dimension(index) -> np.ndarray:
    index = _u32(index).copy()
    result = np.zeros_like(index)
    v = U32(0x80000000)
    for _ in range(32):
        result ^= np.where(index & U32(1), v, U32(0)).astype(U32)
        index >>= U32(1)
        v ^= v >> U32(1)
    return result


def unit_float(bits) -> np.ndarray:
    return (_u32(bits) >> U32(8)).astype(np.float64) * (1.0 / 16777216.0)


def sobol_2d(index, scramble) -> tuple[np.ndarray, np.ndarray]:
    """Point ``index`` of the XOR-scrambled 2D Sobol' (0,2)-sequence, as two arrays in [0, 1)."""
    scramble = _u32(scramble)
    return (unit_float(reverse_bits(index) ^ scramble),
            unit_float(sobol_second_dimension(index) ^ pcg_hash(scramble)))


def concentric_disk(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shirley-Chiu map of the unit square to the unit disk."""
    px, py = 2.0 * u - 1.0, 2.0 * v - 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        x_major = np.abs(px) > np.abs(py)
        r = np.where(x_major, px, py)
        phi = np.where(x_major, (np.pi / 4) * (py / px), np.pi / 2 - (np.pi / 4) * (px / py))
    phi = np.where((px == 0) & (py == 0), 0.0, phi)
    return r * np.cos(phi), r * np.sin(phi)


def pixel_seed(x, y) -> np.ndarray:
    return hash_pair(x, y)


def light_scramble(seed, path_code, light_index) -> np.ndarray:
    with np.errstate(over="ignore"):
        return hash_pair(hash_pair(seed, _u32(path_code) + U32(2)), light_index)


def blackman_harris(x: np.ndarray, width: float) -> np.ndarray:
    phase = 2.0 * np.pi * (x / width + 0.5)
    return 0.35875 - 0.48829 * np.cos(phase) + 0.14128 * np.cos(2 * phase) - 0.01168 * np.cos(3 * phase)


def filter_cdf(kind: str, width: float) -> tuple[np.ndarray, np.ndarray]:
    """The CDF of the separable 1D pixel filter, tabulated: offsets from the pixel centre in pixels, and
    the filter's integral up to each. Blackman-Harris is given twice the width, as in Cycles, so
    ``width`` means the same as Blender's ``filter_size``."""
    if kind == "box":
        return np.array([-width / 2, width / 2]), np.array([0.0, 1.0])
    support = 2.0 * width
    x = np.linspace(-support / 2, support / 2, 4097)
    density = blackman_harris(x, support)
    cdf = np.concatenate([[0.0], np.cumsum((density[1:] + density[:-1]) * 0.5 * np.diff(x))])
    return x, cdf / cdf[-1]


def filter_table(kind: str, width: float) -> np.ndarray:
    """Inverse CDF of the separable 1D pixel filter: u in [0, 1] -> offset from the pixel centre in
    pixels, tabulated at FILTER_TABLE_SIZE points. Filtering by importance sampling (as Cycles does),
    every sample then carries the same weight."""
    u = np.linspace(0.0, 1.0, FILTER_TABLE_SIZE)
    if kind == "box":
        return (u - 0.5) * width
    x, cdf = filter_cdf(kind, width)
    return np.interp(u, cdf, x)


def filter_offset(table: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Linear interpolation in the table, exactly as the shader does it."""
    position = u * (FILTER_TABLE_SIZE - 1)
    i = np.minimum(position.astype(np.int64), FILTER_TABLE_SIZE - 2)
    f = position - i
    return table[i] * (1 - f) + table[i + 1] * f


def orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing unit vectors n (rows) to right-handed frames, as the shader's
    orthonormal_basis (Duff et al. 2017)."""
    s = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + s * n[:, 0] ** 2 * a, s * b, -s * n[:, 0]], axis=1)
    bitangent = np.stack([b, s + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, bitangent
