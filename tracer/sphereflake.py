"""Sphereflake scene after Eric Haines' Standard Procedural Databases "balls": a root sphere of radius
0.5, nine children per sphere at 1/3 of its radius touching it (six around its equator, three above,
in the frame of the direction from its parent), sum of 9^n spheres for n = 0..level. Three point lights,
eye (2.1, 1.3, 1.7) looking at the origin with a 45 degree field of view, Kd = Ks = 0.5.
The SPD floor polygon is left out: the tracer models spheres only."""

from __future__ import annotations

import math

import numpy as np

from .sampling import orthonormal_basis
from .scene import Camera, Material, PointLight, RenderSettings, Scene, Spheres, World

FLOOR_NOTE = "the SPD floor polygon is left out (the tracer models spheres only)"
LIGHTS = ((4.0, 3.0, 2.0), (1.0, -4.0, 4.0), (-3.0, 1.0, 5.0))
ABOVE_ELEVATION_DEG = 55.0  # the three upper children; the equator ring holds the other six


def _child_directions() -> np.ndarray:
    """Nine unit directions in a frame whose z axis points away from the parent."""
    ring = [(math.cos(a), math.sin(a), 0.0) for a in np.arange(6) * (2 * math.pi / 6)]
    e = math.radians(ABOVE_ELEVATION_DEG)
    above = [(math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))
             for a in np.arange(3) * (2 * math.pi / 3) + math.pi / 6]
    return np.array(ring + above)


def sphereflake(level: int) -> tuple[Scene, RenderSettings]:
    if not 0 <= level <= 7:
        raise ValueError(f"sphereflake level must be 0..7, got {level}")
    local = _child_directions()
    centers, radii = [np.zeros((1, 3))], [np.array([0.5])]
    axes = np.array([[0.0, 0.0, 1.0]])
    for _ in range(level):
        parent_c, parent_r = centers[-1], radii[-1]
        x, y = orthonormal_basis(axes)
        world = (local[None, :, 0, None] * x[:, None] + local[None, :, 1, None] * y[:, None]
                 + local[None, :, 2, None] * axes[:, None])                      # (parents, 9, 3)
        child_r = parent_r / 3.0
        child_c = parent_c[:, None] + world * (parent_r + child_r)[:, None, None]
        centers.append(child_c.reshape(-1, 3))
        radii.append(np.repeat(child_r, 9))
        axes = world.reshape(-1, 3)
    centers, radii = np.concatenate(centers), np.concatenate(radii)
    material = Material(name="flake", color=np.array([1.0, 0.75, 0.33]), kd=0.5, ks=0.5, kr=0.5,
                        shininess=40.0, roughness=0.3, fresnel="none")
    eye = np.array([2.1, 1.3, 1.7])
    camera = Camera(position=eye, forward=-eye, up=np.array([0.0, 0.0, 1.0]), fov_deg=45.0, fov_axis="vertical")
    lights = [PointLight(position=np.array(p), strength=float(np.dot(p, p)) * math.pi / len(LIGHTS))
              for p in LIGHTS]
    scene = Scene(camera, Spheres(centers, radii, np.zeros(len(radii), dtype=np.int64)), [material], lights,
                  World(background=np.array([0.078, 0.361, 0.753])))
    return scene.validate(), RenderSettings(width=512, height=512, max_depth=5, specular="phong")
