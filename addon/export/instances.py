"""Geometry-nodes instances read in bulk: an object's instance transforms and reference indices as arrays
from its evaluated GeometrySet (Blender 4.3 on), instead of one Python visit per instance through
``depsgraph.object_instances`` (597,871 instances of the level-6 sphereflake: 9.5 s of a 10.7 s render).
Where the instances cannot all be read so, the object's instances are read one by one as before."""

from __future__ import annotations

from collections import deque
from itertools import islice
from typing import NamedTuple

import numpy as np

from .meshes import read
from .objects import matrix_of


class MeshReference:
    """An instanced mesh seen as the object Blender makes of each of its instances: no slots of its own (its
    mesh's materials serve), its instancer's colour and properties (Object Info, Object attributes)."""

    material_slots = ()

    def __init__(self, reference, instancer):
        self.reference = reference   # the GeometrySet: its mesh lives as long as it is held
        self.data, self.instancer = reference.mesh, instancer
        self.color = instancer.color

    def as_pointer(self) -> int:
        return self.data.as_pointer()

    def get(self, key, default=None):
        return self.instancer.get(key, default)

    def path_resolve(self, path: str):
        return self.instancer.path_resolve(path)


class GeometryInstances(NamedTuple):
    """An object's geometry-nodes instances: world matrices (n, 4, 4), each one's reference (n,), the
    referenced meshes as MeshReferences, and the point cloud of their attributes (one point an instance),
    which lives as long as its GeometrySet is held."""
    matrices: np.ndarray
    references: np.ndarray
    meshes: list[MeshReference]
    points: object
    geometry: object


def geometry_instances(obj) -> GeometryInstances | None:
    """The instances of evaluated ``obj`` in bulk; None where some of them would be missed or read
    differently: no GeometrySet API (Blender 4.2), no instances, particle systems or dupli instancing
    (their instances are not in the geometry), slots linked to the object (they override the instanced
    meshes' materials), or a reference that is not a mesh alone (objects, collections, nested instances)."""
    if not hasattr(obj, "evaluated_geometry") or obj.instance_type != "NONE" or len(obj.particle_systems):
        return None
    if any(slot.link == "OBJECT" for slot in obj.material_slots):
        return None
    geometry = obj.evaluated_geometry()
    points = geometry.instances_pointcloud()
    if points is None or len(points.points) == 0:
        return None
    meshes = []
    for reference in geometry.instance_references():
        if not _mesh_only(reference):
            return None
        meshes.append(MeshReference(reference, obj))
    transforms = read(points.attributes["instance_transform"].data, "value", np.float32, 16)
    local = transforms.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)   # stored column by column
    indices = points.attributes.get(".reference_index")   # absent, all instances are of the first
    references = np.zeros(len(local), np.int64) if indices is None else read(indices.data, "value", np.int32)
    return GeometryInstances(matrix_of(obj.matrix_world) @ local, references.astype(np.int64), meshes, points,
                             geometry)


def _mesh_only(reference) -> bool:
    """Whether an instance reference is a geometry holding a mesh and nothing else."""
    if type(reference).__name__ != "GeometrySet" or reference.mesh is None:
        return False
    others = (reference.pointcloud, reference.curves, reference.volume, getattr(reference, "grease_pencil", None))
    return all(other is None for other in others) and reference.instances_pointcloud() is None


class UnexpectedInstances(Exception):
    """The depsgraph did not list an instancer's instances read in bulk as one run of their number."""


def pass_over(instances, first, count: int, name: str) -> None:
    """Consume the rest of the run of ``count`` instances of instancer ``name`` that ``first`` begins, in C
    (islice), and check that its last one is still one of them."""
    last = first
    if count > 1:
        deque(islice(instances, count - 2), maxlen=0)
        last = next(instances, None)
    if last is None or not last.is_instance or last.parent.original.name != name:
        raise UnexpectedInstances(name)
