"""Per-sphere base colours read from Blender, where a material takes them per sphere
(materials.base_color_source): its expression (node_values) evaluated over an object's spheres, its reads
a point cloud's point attributes, an object's colour or an object's property. What cannot be read is named
in a warning, and those spheres keep the Base Color's default (their material's colour)."""

from __future__ import annotations

import numpy as np

from ..node_values import evaluate
from .meshes import read

# A point attribute's type -> the property foreach_get reads, its width and the type it reads into. Colours
# are scene linear (a byte colour's ``color`` too); a float, integer or boolean is a grey (0 or 1 for a
# boolean, as Cycles reads Molecular Nodes' is_instanced).
ATTRIBUTE_VALUES = {"FLOAT_COLOR": ("color", 4, np.float32), "BYTE_COLOR": ("color", 4, np.float32),
                    "FLOAT_VECTOR": ("vector", 3, np.float32), "FLOAT": ("value", 1, np.float32),
                    "INT": ("value", 1, np.int32), "BOOLEAN": ("value", 1, bool)}


def object_color(obj) -> np.ndarray:
    """Object Info's Color: the object's colour (Object Properties > Viewport Display > Color)."""
    return np.array(obj.color[:3], dtype=np.float64)


def attribute_output(values: np.ndarray, output: str) -> np.ndarray:
    """An Attribute node's output from (..., 4) RGBA values: Color, Fac (the mean of RGB, as Cycles takes
    it) or Alpha, each as RGB."""
    if output == "Alpha":
        return np.repeat(values[..., 3:4], 3, axis=-1)
    if output == "Fac":
        return np.repeat(values[..., :3].mean(axis=-1, keepdims=True), 3, axis=-1)
    return values[..., :3]


def object_attribute(obj, read_node) -> np.ndarray | None:
    """An Object attribute as Cycles reads it: the object's custom property or property path, else its
    data's; a number or a vector of 3 or 4 (RGBA). None where neither has it."""
    for owner in (obj, getattr(obj, "data", None)):
        for value in (owner.get(read_node.attribute) if hasattr(owner, "get") else None,
                      _resolved(owner, read_node.attribute)):
            values = np.atleast_1d(np.array(value, dtype=np.float64)) if value is not None else None
            if values is not None and values.ndim == 1 and len(values) in (1, 3, 4):
                rgba = np.concatenate([np.resize(values, 3) if len(values) > 1 else np.repeat(values, 3),
                                       values[3:4] if len(values) == 4 else [1.0]])
                return attribute_output(rgba, read_node.output)
    return None


def _resolved(owner, path: str):
    try:
        return owner.path_resolve(path) if owner is not None else None
    except (ValueError, TypeError):
        return None


def domain_attribute(attributes, read_node) -> tuple[np.ndarray | None, str]:
    """A point attribute of ``attributes`` (a point cloud's, or geometry-nodes instances') as (n, 3), or None
    and why."""
    attribute = attributes.get(read_node.attribute)
    if attribute is None or attribute.domain != "POINT" or attribute.data_type not in ATTRIBUTE_VALUES:
        found = "not found" if attribute is None else f"a {attribute.data_type} on {attribute.domain}"
        return None, (f"which is {found} (a point attribute of type {', '.join(ATTRIBUTE_VALUES)} is read); "
                      f"the Base Color's default is used (Cycles renders a missing one black)")
    prop, width, dtype = ATTRIBUTE_VALUES[attribute.data_type]
    values = read(attribute.data, prop, dtype, width).reshape(-1, width).astype(np.float64)
    rgba = np.repeat(values, 3, axis=1) if width == 1 else values
    rgba = np.concatenate([rgba[:, :3], rgba[:, 3:4] if width == 4 else np.ones((len(rgba), 1))], axis=1)
    return attribute_output(rgba, read_node.output), ""


def point_colors(cloud, expression, name: str, material_name: str, warnings: list[str]) -> np.ndarray | None:
    """Each point's base colour (n, 3) from ``expression``, or None with a warning where it cannot be read."""
    colors = evaluate(expression, _reader(cloud, f"point cloud {name!r}: material {material_name!r}", warnings,
                                          points=True))
    return None if colors is None else np.broadcast_to(colors, (len(cloud.data.points), 3))


def sphere_color(obj, expression, name: str, material_name: str, warnings: list[str]) -> np.ndarray | None:
    """A mesh sphere's (or an instance's) base colour from ``expression``, or None with a warning (a mesh's
    attributes are not read)."""
    return evaluate(expression, _reader(obj, f"object {name!r}: material {material_name!r}", warnings,
                                        points=False))


def instance_colors(reference, instance_points, rows: np.ndarray, expression, name: str, material_name: str,
                    warnings: list[str]) -> np.ndarray | None:
    """The base colours (len(rows), 3) of geometry-nodes instances ``rows`` of mesh ``reference``
    (instances.MeshReference), whose Instancer attributes are the instances' own (``instance_points``' point
    attributes), or None with a warning."""
    colors = evaluate(expression, _reader(reference, f"object {name!r}: material {material_name!r}", warnings,
                                          points=False, instances=(instance_points, rows)))
    return None if colors is None else np.broadcast_to(colors, (len(rows), 3))


def _reader(obj, where: str, warnings: list[str], points: bool, instances: tuple | None = None):
    """The reads of an object's spheres: Object Info's Color; an Object attribute; an Instancer attribute:
    the ``instances``' own (their point cloud and the rows read) where given and found, else as Cycles looks
    it up where nothing instances the object (its Object attribute), else 0 (as Cycles renders one missing);
    a point cloud's Geometry attribute. Values are clamped as Cycles' closures take them (not negative)."""
    def read_value(read_node):
        said = f"{where} reads {read_node.describe()}"
        if not read_node.attribute:
            return object_color(obj)
        if read_node.attribute_type == "INSTANCER" and instances is not None:
            value, _ = domain_attribute(instances[0].attributes, read_node)
            if value is not None:
                return np.maximum(np.nan_to_num(value[instances[1]]), 0.0)
        if read_node.attribute_type in ("OBJECT", "INSTANCER"):
            value = object_attribute(obj, read_node)
            if value is None and read_node.attribute_type == "INSTANCER":
                missing = "the instances have no such attribute" if instances is not None else \
                    "instance attributes are read for geometry-nodes instances of meshes, from Blender 4.3"
                warnings.append(f"{said} as an Instancer attribute: {missing}, and the object has no such "
                                f"property; taken as 0 (as Cycles renders one missing)")
                return np.zeros(3)
            if value is None:
                warnings.append(f"{said} as an Object attribute, which the object has not (a custom property "
                                f"or property path of it or its data is read); the Base Color's default is used")
            return value
        if not points:
            warnings.append(f"{said}, a mesh attribute (not read); the Base Color's default is used")
            return None
        value, why = domain_attribute(obj.data.attributes, read_node)
        if value is None:
            warnings.append(f"{said}, {why}")
        return None if value is None else np.maximum(np.nan_to_num(value), 0.0)

    return read_value
