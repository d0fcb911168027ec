"""Scenes to and from JSON-like data (the objects of tracer/scene_files.py's files): validated as they are
built, every error naming the element; sphere records read column by column in bulk where all are well-formed."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from .scene_checks import FLOAT32_MAX, MAX_PASS_INDEX, SceneError, checked_color, checked_number, checked_vector
from .scene_types import (LIGHT_TYPES, VISIBILITY_BITS, VISIBLE_TO_ALL, Camera, Material, Scene, Spheres, World,
                          sphere_tags_or_none)
from .settings import RenderSettings

SPHERE_FIELDS = {"center", "radius", "material", "hidden_from", "holdout", "object_index", "color"}
SECTIONS = {"camera", "materials", "spheres", "lights", "world", "render"}


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def _record(obj) -> dict:
    return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}


def _build(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise SceneError(f"{where}: expected an object, got {type(data).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = set(data) - known
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}")
    try:
        return cls(**data)
    except TypeError as error:  # a required field is missing
        raise SceneError(f"{where}: {error}") from None


def _list(data: dict, section: str) -> list:
    value = data.get(section, [])
    if not isinstance(value, list):
        raise SceneError(f"{section}: expected a list, got {type(value).__name__}")
    return value


def scene_from_dict(data: dict) -> tuple[Scene, RenderSettings]:
    """Build and validate a scene (and its optional ``render`` section) from JSON-like data."""
    return scene_from_sections(data, lambda materials: _spheres_from(_list(data, "spheres"), materials))


def scene_from_sections(data: dict, spheres_for) -> tuple[Scene, RenderSettings]:
    """The scene of ``data`` with the spheres ``spheres_for(its materials)`` gives."""
    if not isinstance(data, dict):
        raise SceneError("scene file: top level must be an object")
    unknown = set(data) - SECTIONS
    if unknown:
        raise SceneError(f"scene file: unknown section(s) {sorted(unknown)}")
    camera_data = data.get("camera")
    camera = None
    if camera_data is not None:
        if not isinstance(camera_data, dict):
            raise SceneError(f"camera: expected an object, got {type(camera_data).__name__}")
        camera_data = dict(camera_data)
        if "look_at" in camera_data:
            if "forward" in camera_data:
                raise SceneError("camera: give either look_at or forward, not both")
            target = checked_vector(camera_data.pop("look_at"), 3, "camera.look_at")
            camera_data["forward"] = target - checked_vector(camera_data.get("position"), 3, "camera.position")
        camera = _build(Camera, camera_data, "camera")
    materials = [_build(Material, m, f"materials[{i}]") for i, m in enumerate(_list(data, "materials"))]
    for i, material in enumerate(materials):
        if not isinstance(material.name, str):
            raise SceneError(f"materials[{i}].name: expected a string, got {material.name!r}")
    spheres = spheres_for(materials)
    lights = []
    for i, light in enumerate(_list(data, "lights")):
        kind = light.get("type") if isinstance(light, dict) else None
        if not isinstance(kind, str) or kind not in LIGHT_TYPES:
            raise SceneError(f"lights[{i}]: unknown type {kind!r} (one of {sorted(LIGHT_TYPES)})")
        lights.append(_build(LIGHT_TYPES[kind], light, f"lights[{i}] ({kind})"))
    world = _build(World, data.get("world", {}), "world")
    settings = _build(RenderSettings, data.get("render", {}), "render")
    scene = Scene(camera, spheres, materials, lights, world).validate()
    settings.validate()
    return scene, settings


def _spheres_from(records: list, materials: list[Material]) -> Spheres:
    """The JSON's sphere records (materials by index or by name) as Spheres: read column by column where
    every record is well-formed, otherwise record by record, which names the first that is not."""
    columns = _sphere_columns(records, materials)
    return columns if columns is not None else _spheres_one_by_one(records, materials)


def _sphere_columns(records: list, materials: list[Material]) -> Spheres | None:
    """The spheres, or None where a record breaks a rule _spheres_one_by_one checks (it is never more lenient)."""
    if not all(type(sphere) is dict and sphere.keys() <= SPHERE_FIELDS for sphere in records):
        return None
    names = {m.name: i for i, m in enumerate(materials)}
    indices = [sphere.get("material", 0) for sphere in records]
    indices = [names.get(m, m) if type(m) is str else m for m in indices]   # an unknown name stays a str
    holdout = [sphere.get("holdout", False) for sphere in records]
    object_index = [sphere.get("object_index", 0) for sphere in records]
    if not (all(type(m) is int for m in indices) and all(type(h) is bool for h in holdout)
            and all(type(k) is int for k in object_index)):
        return None
    try:
        visibility = [_visibility(sphere["hidden_from"], "") if "hidden_from" in sphere else VISIBLE_TO_ALL
                      for sphere in records]
        centers, radii = np.array([s.get("center") for s in records]), np.array([s.get("radius") for s in records])
        indices, object_index = np.array(indices, dtype=np.int64), np.array(object_index, dtype=np.int64)
        colors = _bulk_colors(records, indices, materials)
    except (SceneError, TypeError, ValueError, OverflowError):
        return None
    if centers.shape != (len(records), 3) or radii.shape != (len(records),) \
            or centers.dtype.kind not in "iuf" or radii.dtype.kind not in "iuf":
        return None
    centers, radii = centers.astype(np.float64), radii.astype(np.float64)
    numbers = np.concatenate([centers.reshape(-1), radii])
    if not np.isfinite(numbers).all() or (np.abs(numbers) > FLOAT32_MAX).any() \
            or ((object_index < 0) | (object_index > MAX_PASS_INDEX)).any():
        return None
    return Spheres(centers, radii, indices, *sphere_tags_or_none(visibility, holdout, object_index), color=colors)


def _bulk_colors(records: list, indices: np.ndarray, materials: list[Material]) -> np.ndarray | None:
    """_sphere_colors in bulk: ValueError where a record's colour breaks a rule (record by record names it)."""
    given = [i for i, sphere in enumerate(records) if "color" in sphere]
    if not given:
        return None
    colors = np.array([records[i]["color"] for i in given])
    if colors.shape != (len(given), 3) or colors.dtype.kind not in "iuf" or not np.isfinite(colors).all() \
            or (colors < 0).any() or (colors > FLOAT32_MAX).any():
        raise ValueError("a colour to be checked record by record")
    table = np.array([np.asarray(m.color, dtype=np.float64).reshape(3) for m in materials]).reshape(-1, 3)
    known = (indices >= 0) & (indices < len(materials))
    result = np.zeros((len(records), 3))
    result[known] = table[indices[known]]
    result[given] = colors
    return result


def _spheres_one_by_one(records: list, materials: list[Material]) -> Spheres:
    names = {m.name: i for i, m in enumerate(materials)}
    centers, radii, indices, visibility, holdout, object_index, colors = [], [], [], [], [], [], []
    for i, sphere in enumerate(records):
        if not isinstance(sphere, dict) or set(sphere) - SPHERE_FIELDS:
            raise SceneError(f"spheres[{i}]: expected {{center, radius, material[, hidden_from, holdout, "
                             f"object_index, color]}}, got {sphere!r}")
        material = sphere.get("material", 0)
        if isinstance(material, str):
            if material not in names:
                raise SceneError(f"spheres[{i}]: unknown material {material!r}")
            material = names[material]
        if not isinstance(material, int) or isinstance(material, bool):
            raise SceneError(f"spheres[{i}].material: expected an index or a name, got {material!r}")
        centers.append(checked_vector(sphere.get("center"), 3, f"spheres[{i}].center"))
        radii.append(checked_number(sphere.get("radius"), f"spheres[{i}].radius"))
        indices.append(material)
        visibility.append(_visibility(sphere.get("hidden_from", []), f"spheres[{i}].hidden_from"))
        holdout.append(sphere.get("holdout", False))
        if not isinstance(holdout[-1], bool):
            raise SceneError(f"spheres[{i}].holdout: expected true or false, got {holdout[-1]!r}")
        object_index.append(sphere.get("object_index", 0))
        if not isinstance(object_index[-1], int) or isinstance(object_index[-1], bool) \
                or not 0 <= object_index[-1] <= MAX_PASS_INDEX:
            raise SceneError(f"spheres[{i}].object_index: an integer from 0 to {MAX_PASS_INDEX}, "
                             f"got {object_index[-1]!r}")
        # A per-sphere base colour; spheres without one take their material's (a material index checked below).
        colors.append(None if "color" not in sphere else checked_color(sphere["color"], f"spheres[{i}].color"))
    return Spheres(np.array(centers).reshape(-1, 3), np.array(radii, dtype=np.float64),
                   np.array(indices, dtype=np.int64), *sphere_tags_or_none(visibility, holdout, object_index),
                   color=_sphere_colors(colors, indices, materials))


def _sphere_colors(colors: list, indices: list, materials: list) -> np.ndarray | None:
    """The records' colours, their materials' for records without one; None where no record has one."""
    if all(color is None for color in colors):
        return None
    fallback = [materials[m].color if 0 <= m < len(materials) else np.zeros(3) for m in indices]
    return np.array([fallback[i] if color is None else color for i, color in enumerate(colors)])


def _visibility(hidden_from, where: str) -> int:
    if not isinstance(hidden_from, list) or not all(isinstance(kind, str) and kind in VISIBILITY_BITS
                                                    for kind in hidden_from):
        raise SceneError(f"{where}: expected a list of {', '.join(VISIBILITY_BITS)}, got {hidden_from!r}")
    return VISIBLE_TO_ALL - sum(VISIBILITY_BITS[kind] for kind in set(hidden_from))


def sphere_records(spheres: Spheres) -> list[dict]:
    """The spheres as JSON records, the defaults left out; each array read once."""
    records = [{"center": center, "radius": radius, "material": material} for center, radius, material
               in zip(spheres.centers.tolist(), spheres.radii.tolist(), spheres.materials.tolist())]
    hidden = [[kind for kind, bit in VISIBILITY_BITS.items() if not bits & bit] for bits in range(VISIBLE_TO_ALL + 1)]
    for i in np.flatnonzero(spheres.visibility_bits() != VISIBLE_TO_ALL):
        records[i]["hidden_from"] = list(hidden[spheres.visibility[i]])
    for i in np.flatnonzero(spheres.holdouts()):
        records[i]["holdout"] = True
    for i in np.flatnonzero(spheres.object_indices()):
        records[i]["object_index"] = int(spheres.object_index[i])
    if spheres.color is not None:
        for record, color in zip(records, np.asarray(spheres.color).tolist()):
            record["color"] = color
    return records


def _world_record(world: World) -> dict:
    """The world's fields; its light only where it lights (files of worlds that light nothing unchanged)."""
    record = _record(world)
    if not np.any(world.light > 0):
        del record["light"]
    return record


def scene_sections(scene: Scene, settings: RenderSettings | None) -> dict:
    """Every section of the scene's JSON but its spheres."""
    data = {"camera": _record(scene.camera), "materials": [_record(m) for m in scene.materials],
            "lights": [_record(light) for light in scene.lights], "world": _world_record(scene.world)}
    if settings is not None:
        data["render"] = _plain(_record(settings))
        if settings.region is not None:
            data["render"]["region"] = list(settings.region)
    return data


def scene_to_dict(scene: Scene, settings: RenderSettings | None = None) -> dict:
    return {**scene_sections(scene, settings), "spheres": sphere_records(scene.spheres)}
