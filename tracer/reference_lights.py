"""The float64 reference's light sampling: per light, a function of a sample giving the direction, distance
and irradiance of a light sample at shaded points."""

from __future__ import annotations

import math

import numpy as np

from . import sampling
from .reference_bsdf import dot, normalize, smoothstep
from .scene import AreaLight, PointLight, SpotLight, SunLight


def is_sized(light) -> bool:
    """Whether the light has a size, and so takes shadow_samples samples."""
    return (isinstance(light, (PointLight, SpotLight)) and light.radius > 0
            or isinstance(light, SunLight) and light.angle_deg > 0 or isinstance(light, AreaLight))


def light_sampler(light, p: np.ndarray):
    """A function of a sample u (None for a light without a size) giving, at points p, the direction to
    the light sample, its distance, its irradiance on a surface facing it, and where it counts."""
    power = light.color * light.strength
    if isinstance(light, SunLight):
        return _sun_sampler(light, p, power)
    if isinstance(light, AreaLight):
        return _area_sampler(light, p, power)
    return _disk_sampler(light, p, power)


def _sun_sampler(light: SunLight, p: np.ndarray, power: np.ndarray):
    to_sun = np.broadcast_to(-light.direction, p.shape)
    spread = math.tan(math.radians(light.angle_deg) / 2)

    def sample(u):
        l, irradiance = to_sun, np.broadcast_to(power, p.shape)
        if u is not None:
            t, b = sampling.orthonormal_basis(to_sun)
            dx, dy = sampling.concentric_disk(*u)
            l = normalize(to_sun + (dx * spread)[:, None] * t + (dy * spread)[:, None] * b)
            # Uniform radiance over the disk, as Cycles' sun: a direction's weight for its density on the
            # tangent plane, so that a surface facing the sun gets the light's irradiance (shaders/lights.glsl).
            cos_axis = dot(l, to_sun)
            irradiance = irradiance * (cos_axis ** 3 * (1.0 + spread * spread))[:, None]
        return l, np.full(len(p), np.inf), irradiance, np.ones(len(p), dtype=bool)
    return sample


def _disk_sampler(light: PointLight | SpotLight, p: np.ndarray, power: np.ndarray):
    """Point and spot lights: a disk of the light's radius facing each point; a spot's cone as a mask."""
    mask = np.ones(len(p))
    if isinstance(light, SpotLight):
        cos_half = math.cos(math.radians(light.spot_angle_deg) / 2)
        smooth = light.blend * (1.0 - cos_half)
        cos_axis = dot(normalize(p - light.position), np.broadcast_to(light.direction, p.shape))
        mask = (smoothstep((cos_axis - cos_half) / smooth) if smooth > 0
                else (cos_axis > cos_half).astype(np.float64))

    def sample(u):
        if u is None:
            q = np.broadcast_to(light.position, p.shape)
        else:
            t, b = sampling.orthonormal_basis(normalize(p - light.position))
            dx, dy = sampling.concentric_disk(*u)
            q = light.position + (dx * light.radius)[:, None] * t + (dy * light.radius)[:, None] * b
        to_light = q - p
        dist = np.linalg.norm(to_light, axis=1)
        return to_light / dist[:, None], dist, power * (mask / dist ** 2)[:, None], mask > 0.0
    return sample


def _area_sampler(light: AreaLight, p: np.ndarray, power: np.ndarray):
    """A one-sided rectangle or disk (ellipse) emitting along its direction."""
    sx, sy = light.size
    area = sx * sy * (math.pi / 4 if light.shape == "disk" else 1.0)

    def sample(u):
        dx, dy = sampling.concentric_disk(*u)
        lx, ly = (0.5 * dx, 0.5 * dy) if light.shape == "disk" else (u[0] - 0.5, u[1] - 0.5)
        q = (light.position + (lx * light.size[0])[:, None] * light.axis_u
             + (ly * light.size[1])[:, None] * light.axis_v())
        to_light = q - p
        dist = np.linalg.norm(to_light, axis=1)
        l = to_light / dist[:, None]
        cos_light = -(l @ light.direction)
        return l, dist, power * (area * cos_light / dist ** 2)[:, None], cos_light > 0.0
    return sample


def world_sampler(radiance: np.ndarray, n: np.ndarray):
    """The world's light at points of normal n: a function of a sample u giving a direction cosine-weighted
    around n (Malley's method on the concentric disk), no distance, and the irradiance pi L / cos that a
    sample of radiance L stands for at that density (shaders/world.glsl)."""
    t, b = sampling.orthonormal_basis(n)

    def sample(u):
        dx, dy = sampling.concentric_disk(*u)
        lift = np.sqrt(np.maximum(1.0 - dx * dx - dy * dy, 0.0))
        l = normalize(dx[:, None] * t + dy[:, None] * b + lift[:, None] * n)
        cos_l = dot(n, l)
        with np.errstate(divide="ignore"):
            irradiance = radiance * np.where(cos_l > 0.0, math.pi / cos_l, 0.0)[:, None]
        return l, np.full(len(n), np.inf), irradiance, cos_l > 0.0
    return sample
