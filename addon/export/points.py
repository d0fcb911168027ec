"""Point clouds and metaballs: each point of a cloud is a sphere of its radius, each positive ball of a
metaball family the sphere its isolated field's surface would be."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .meshes import read
from .objects import ObjectTags, object_material

POINT_RADIUS = 0.01          # Cycles' radius for a point cloud without a radius attribute


def point_cloud_points(cloud) -> tuple[np.ndarray, np.ndarray]:
    """A point cloud's (n, 3) positions and (n,) radii (POINT_RADIUS without a radius attribute, as in
    Cycles), each read in one foreach_get (n > 0: an empty point cloud has no position attribute)."""
    positions = read(cloud.attributes["position"].data, "vector", np.float32, 3)
    radius = cloud.attributes.get("radius")
    if radius is None or radius.domain != "POINT" or radius.data_type != "FLOAT":
        return positions.astype(np.float64), np.full(len(positions), POINT_RADIUS)
    return positions.astype(np.float64), read(radius.data, "value", np.float32).astype(np.float64)


def metaball_family(name: str) -> tuple[str, int]:
    """A metaball object's family and number, as Blender splits its name ("Ball.003" -> ("Ball", 3)).
    Blender draws a family as one surface through its lowest-numbered object, the basis, with the
    basis's threshold and material; each object adds its own elements under its own transform."""
    base, dot, number = name.rpartition(".")
    return (base, int(number)) if dot and number.isdigit() else (name, 0)


@dataclass
class MetaballObject:
    """What one metaball object adds to its family, read while its depsgraph instance is valid."""
    name: str
    matrix: np.ndarray
    balls: list              # (centre (3,), radius, stiffness) of each positive ball
    others: list             # the kinds of its other elements ("cube", "negative ball"): not modelled
    threshold: float
    material: object         # its first Blender material
    tags: ObjectTags

    @classmethod
    def read(cls, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> "MetaballObject":
        elements = obj.data.elements
        balls = [(np.array(e.co, dtype=np.float64), float(e.radius), float(e.stiffness)) for e in elements
                 if e.type == "BALL" and not e.use_negative]
        others = [f"negative {e.type.lower()}" if e.use_negative else e.type.lower() for e in elements
                  if e.type != "BALL" or e.use_negative]
        return cls(name, matrix, balls, others, float(obj.data.threshold), object_material(obj), tags)

