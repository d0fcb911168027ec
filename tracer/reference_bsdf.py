"""The float64 reference's surface terms: Fresnel, the GGX lobe and Smith's masking, and the albedo that
Principled's layering takes from the base; with the row-wise vector helpers the reference shares."""

from __future__ import annotations

import math

import numpy as np

SINGULAR_ALPHA2 = 2e-10  # Cycles' BSDF_ROUGHNESS_SQ_THRESH: alpha_x * alpha_y at or under it is a delta lobe


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def smoothstep(x: np.ndarray) -> np.ndarray:
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def fresnel_dielectric(cos_i: np.ndarray, eta: np.ndarray) -> np.ndarray:
    c = np.abs(cos_i)
    g2 = eta * eta - 1.0 + c * c
    g = np.sqrt(np.maximum(g2, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (g - c) / (g + c)
        b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
        f = 0.5 * a * a * (1.0 + b * b)
    return np.where(g2 <= 0.0, 1.0, f)


def fresnel_schlick(f0: np.ndarray, cos_i: np.ndarray) -> np.ndarray:
    m = np.clip(1.0 - cos_i, 0.0, 1.0)[:, None]
    return f0 + (1.0 - f0) * m ** 5


def is_singular(roughness: np.ndarray) -> np.ndarray:
    """A lobe Cycles treats as a delta: it evaluates no highlight from a light sample."""
    return roughness ** 4 <= SINGULAR_ALPHA2


def ggx_d(cos_h: np.ndarray, a2: np.ndarray) -> np.ndarray:
    """Trowbridge-Reitz (GGX) distribution of normals at cos(n, h), alpha squared a2."""
    denominator = cos_h * cos_h * (a2 - 1.0) + 1.0
    return a2 / (math.pi * denominator * denominator)


def smith_g1(cos_w: np.ndarray, a2: np.ndarray) -> np.ndarray:
    """Smith's masking of one direction at cos(n, w), separable: G = G1(l) G1(v)."""
    return 2.0 * cos_w / (cos_w + np.sqrt(a2 + (1.0 - a2) * cos_w * cos_w))


def specular_albedo(cos_v: np.ndarray, roughness: np.ndarray, ior: np.ndarray) -> np.ndarray:
    """Directional albedo of a dielectric GGX layer seen from cos_v (Karis' fit of the split-sum table,
    Schlick Fresnel with F0 from the IOR): the part of the base that Principled's layering takes away."""
    f0 = ((ior - 1.0) / (ior + 1.0)) ** 2
    r = roughness[:, None] * np.array([-1.0, -0.0275, -0.572, 0.022]) + np.array([1.0, 0.0425, 1.04, -0.04])
    a004 = np.minimum(r[:, 0] ** 2, np.exp2(-9.28 * cos_v)) * r[:, 0] + r[:, 1]
    return np.clip(f0 * (-1.04 * a004 + r[:, 2]) + (1.04 * a004 + r[:, 3]), 0.0, 1.0)

