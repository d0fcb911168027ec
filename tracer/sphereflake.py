"""The sphereflake of Eric Haines' Standard Procedural Databases ("balls"): the spheres balls.c writes, sphere for
sphere (tests/scenes/spd/balls*.nff hold its output), listed level by level (the root, its 9 children, their 81,
...): sum of 9^n spheres for n = 0..level. The root has radius 0.5 at the origin; each sphere has nine children at
a third of its radius, touching it, in nine fixed directions about +z (three trios 120 degrees apart, each one
54.7 degrees up and two on the equator) turned by balls.c's rotation from +z to the direction in which the sphere
lies from its own parent. Material, eye, lights and background are those balls.c writes, read as tracer.nff
reads them; the SPD floor polygon is left out: the tracer models spheres only."""

from __future__ import annotations

import math

import numpy as np

from .nff import fill_material, nff_camera, nff_lights
from .scene import RenderSettings, Scene, Spheres, World

FLOOR_NOTE = "the SPD floor polygon is left out (the tracer models spheres only)"
SPHERE_FILL = [1.0, 0.9, 0.7, 0.5, 0.5, 3.0827, 0.0, 1.0]  # balls.c's `f` line for the spheres
LIGHTS = ((4.0, 3.0, 2.0), (1.0, -4.0, 4.0), (-3.0, 1.0, 5.0))
EYE, AT, UP, ANGLE_DEG, RESOLUTION = (2.1, 1.3, 1.7), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 45.0, 512
HITHER = 0.01
BACKGROUND = (0.078, 0.361, 0.753)
MAX_LEVEL = 8       # Haines' largest: 48,427,561 spheres (about 3 GB of scene arrays)
NEAR_POLE = 0.9999  # balls.c turns directions this close to +z or -z by a fixed rotation


def _rotated(vectors: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation of ``vectors`` by ``angle`` (radians) about the unit ``axis``; all broadcast."""
    cos, sin = np.cos(angle)[..., None], np.sin(angle)[..., None]
    along = np.sum(axis * vectors, axis=-1, keepdims=True)
    return vectors * cos + np.cross(axis, vectors) * sin + axis * along * (1.0 - cos)


def _child_directions() -> np.ndarray:
    """balls.c's nine unit directions about +z: a trio (one up, two on the equator) made by tilting three
    45-degree diagonals by asin(2/sqrt 6) about (1, -1, 0), and that trio turned 120 and 240 degrees about +z."""
    d = 1.0 / math.sqrt(2.0)
    trio = np.array([[d, d, 0.0], [d, 0.0, -d], [0.0, d, -d]])
    trio = _rotated(trio, np.array([d, -d, 0.0]), np.array(math.asin(2.0 / math.sqrt(6.0))))
    z_axis = np.array([0.0, 0.0, 1.0])
    return np.concatenate([_rotated(trio, z_axis, np.array(k * 2.0 * math.pi / 3.0)) for k in range(3)])


def _turned(local: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """``local`` (9, 3) turned for each of ``directions`` (n, 3) as balls.c turns +z onto it: not at all near +z,
    half a turn about y near -z, else about z x direction. Returns (n, 9, 3)."""
    z = directions[:, 2]
    axis = np.column_stack([-directions[:, 1], directions[:, 0], np.zeros(len(z))])  # z x direction
    angle = np.arccos(np.clip(z, -1.0, 1.0))
    up, down = z >= NEAR_POLE, z <= -NEAR_POLE
    axis[up | down] = (0.0, 1.0, 0.0)
    angle[up], angle[down] = 0.0, math.pi
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return _rotated(local[None], axis[:, None], angle[:, None])


def sphereflake(level: int) -> tuple[Scene, RenderSettings]:
    if not 0 <= level <= MAX_LEVEL:
        raise ValueError(f"sphereflake level must be 0..{MAX_LEVEL}, got {level}")
    local = _child_directions()
    centers, radii = [np.zeros((1, 3))], [np.array([0.5])]
    directions = np.array([[0.0, 0.0, 1.0]])
    for _ in range(level):
        turned = _turned(local, directions)                          # (parents, 9, 3)
        reach = radii[-1] * (1.0 + 1.0 / 3.0)                        # touching: parent radius + child radius
        centers.append((centers[-1][:, None] + turned * reach[:, None, None]).reshape(-1, 3))
        radii.append(np.repeat(radii[-1] / 3.0, 9))
        directions = turned.reshape(-1, 3)
    centers, radii = np.concatenate(centers), np.concatenate(radii)
    camera = nff_camera(EYE, AT, UP, ANGLE_DEG, RESOLUTION, HITHER)
    lights = nff_lights(LIGHTS, [(1.0, 1.0, 1.0)] * len(LIGHTS), EYE, AT)
    scene = Scene(camera, Spheres(centers, radii, np.zeros(len(radii), dtype=np.int64)),
                  [fill_material(SPHERE_FILL, "flake")], lights, World(background=np.array(BACKGROUND)))
    return scene.validate(), RenderSettings(width=RESOLUTION, height=RESOLUTION, max_depth=5, specular="phong")
