"""Per-sphere base colours read from Blender, where a material takes them per sphere
(materials.base_color_source): a point cloud's point attribute, an object's colour. What cannot be read
is named in a warning, and those spheres keep the Base Color's default (their material's colour)."""

from __future__ import annotations

import numpy as np

from .meshes import read

# A point attribute's type -> the property foreach_get reads and its width. Colours are scene linear
# (a byte colour's ``color`` too); a float is a grey.
ATTRIBUTE_VALUES = {"FLOAT_COLOR": ("color", 4), "BYTE_COLOR": ("color", 4), "FLOAT_VECTOR": ("vector", 3),
                    "FLOAT": ("value", 1)}


def object_color(obj) -> np.ndarray:
    """Object Info's Color: the object's colour (Object Properties > Viewport Display > Color)."""
    return np.array(obj.color[:3], dtype=np.float64)


def point_colors(cloud, source, name: str, material_name: str, warnings: list[str]) -> np.ndarray | None:
    """Each point's base colour (n, 3) from ``source``, or None with a warning where it cannot be read."""
    if not source.attribute:
        return np.broadcast_to(object_color(cloud), (len(cloud.data.points), 3))
    where = f"point cloud {name!r}: material {material_name!r} reads attribute {source.attribute!r}"
    if source.attribute_type != "GEOMETRY":
        warnings.append(f"{where} as an Instancer attribute of an object nothing instances, which is not "
                        f"modelled; the Base Color's default is used")
        return None
    attribute = cloud.data.attributes.get(source.attribute)
    if attribute is None or attribute.domain != "POINT" or attribute.data_type not in ATTRIBUTE_VALUES:
        found = "not found" if attribute is None else f"a {attribute.data_type} on {attribute.domain}"
        warnings.append(f"{where}, which is {found} (a point attribute of type {', '.join(ATTRIBUTE_VALUES)} "
                        f"is read); the Base Color's default is used (Cycles renders a missing one black)")
        return None
    prop, width = ATTRIBUTE_VALUES[attribute.data_type]
    values = read(attribute.data, prop, np.float32, width).reshape(-1, width)[:, :3].astype(np.float64)
    values = np.maximum(np.nan_to_num(values), 0.0)   # as Cycles' closures take them: not negative
    return np.repeat(values, 3, axis=1) if width == 1 else values


def sphere_color(obj, source, name: str, material_name: str, warnings: list[str]) -> np.ndarray | None:
    """A mesh sphere's (or an instance's) base colour from ``source``, or None with a warning: Blender's
    Python API gives no instance's attributes, and a mesh's attributes are not read."""
    if not source.attribute:
        return object_color(obj)
    kind = "an instance attribute (Blender's Python API does not give them)" \
        if source.attribute_type == "INSTANCER" else "a mesh attribute (not read)"
    warnings.append(f"object {name!r}: material {material_name!r} reads attribute {source.attribute!r}, "
                    f"{kind}; the Base Color's default is used")
    return None
