"""What a sphere takes from the object it comes from besides its shape: the object's ray visibility,
holdout and pass index, its materials by slot, and its instance matrix, checked for a uniform scale."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tracer_link import tracer

SCALE_TOLERANCE = 1e-4       # relative: how uniform (and orthogonal) an instance's scale must be
# Blender's object Ray Visibility -> the tracer's ray kinds (its mirror reflections are Cycles' glossy
# rays). Diffuse and volume rays do not occur in the tracer's model.
RAY_VISIBILITY = {"visible_camera": "camera", "visible_shadow": "shadow", "visible_glossy": "reflection",
                  "visible_transmission": "transmission"}


@dataclass(frozen=True)
class ObjectTags:
    """What a sphere takes from its object besides geometry and material: ray visibility (the tracer's
    VISIBILITY_BITS), holdout, and the object's pass index (the Object Index pass)."""
    visibility: int = tracer.VISIBLE_TO_ALL
    holdout: bool = False
    pass_index: int = 0

    @classmethod
    def of(cls, obj, *instancers) -> "ObjectTags":
        """The tags of an object seen through its instancers: hidden from a kind of ray where any of them
        is, as Cycles' instances inherit their instancer's visibility; the object's own pass index."""
        objects = (obj, *instancers)
        hidden = {tracer.VISIBILITY_BITS[kind] for o in objects for attribute, kind in RAY_VISIBILITY.items()
                  if not getattr(o, attribute, True)}
        return cls(tracer.VISIBLE_TO_ALL - sum(hidden), any(getattr(o, "is_holdout", False) for o in objects),
                   int(getattr(obj, "pass_index", 0)))


def uniform_scales(matrices: np.ndarray) -> np.ndarray:
    """The uniform scale of each (N, 4, 4) matrix's linear part (0 for a zero matrix); NaN where it is not
    rotation x uniform scale. One numpy pass for all of a scene's instances, since numpy's overhead per call
    is large next to the work for one instance."""
    linear = matrices[:, :3, :3]
    gram = np.matmul(np.swapaxes(linear, 1, 2), linear)   # matmul and one flat max: 2x einsum's speed
    scale2 = np.trace(gram, axis1=1, axis2=2) / 3.0
    diagonal = np.arange(3)
    gram[:, diagonal, diagonal] -= scale2[:, None]
    deviation = np.abs(gram).reshape(-1, 9).max(axis=1)
    uniform = deviation <= 2 * SCALE_TOLERANCE * scale2
    return np.where(uniform, np.sqrt(scale2), np.nan)


def matrix_of(m) -> np.ndarray:
    return np.array(m, dtype=np.float64)


def object_material(obj):
    for slot in obj.material_slots:
        if slot.material is not None:
            return slot.material
    data = getattr(obj, "data", None)
    for material in getattr(data, "materials", []) or []:
        if material is not None:
            return material
    return None


def object_materials(obj) -> list:
    """The object's materials by slot (its data's where it has no slots)."""
    materials = [slot.material for slot in obj.material_slots]
    return materials or list(getattr(getattr(obj, "data", None), "materials", None) or [])


def slot_material(obj, slot: int):
    """The material of faces of material index ``slot``, clamped to the object's slots as
    Cycles clamps it; the object's first material where that slot is empty."""
    materials = object_materials(obj)
    chosen = materials[min(max(slot, 0), len(materials) - 1)] if materials else None
    return chosen if chosen is not None else object_material(obj)

