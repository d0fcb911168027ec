"""Scene files: a scene and its render settings read from and written to JSON."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np

from . import memory
from .scene_checks import MAX_PASS_INDEX, SceneError, checked_color, checked_number, checked_vector
from .scene_types import (LIGHT_TYPES, VISIBILITY_BITS, VISIBLE_TO_ALL, Camera, Material, Scene, Spheres, World,
                          sphere_tags_or_none)
from .settings import RenderSettings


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
    if not isinstance(data, dict):
        raise SceneError("scene file: top level must be an object")
    unknown = set(data) - {"camera", "materials", "spheres", "lights", "world", "render"}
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
    spheres = _spheres_from(_list(data, "spheres"), materials)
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
    """The JSON's sphere records (materials by index or by name) as Spheres."""
    names = {m.name: i for i, m in enumerate(materials)}
    centers, radii, indices, visibility, holdout, object_index, colors = [], [], [], [], [], [], []
    for i, sphere in enumerate(records):
        if not isinstance(sphere, dict) or set(sphere) - {"center", "radius", "material", "hidden_from", "holdout",
                                                          "object_index", "color"}:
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
    if not isinstance(hidden_from, list) or not all(kind in VISIBILITY_BITS for kind in hidden_from):
        raise SceneError(f"{where}: expected a list of {', '.join(VISIBILITY_BITS)}, got {hidden_from!r}")
    return VISIBLE_TO_ALL - sum(VISIBILITY_BITS[kind] for kind in set(hidden_from))


def _sphere_record(spheres: Spheres, i: int) -> dict:
    record = {"center": spheres.centers[i].tolist(), "radius": float(spheres.radii[i]),
              "material": int(spheres.materials[i])}
    hidden = [kind for kind, bit in VISIBILITY_BITS.items() if not spheres.visibility_bits()[i] & bit]
    if hidden:
        record["hidden_from"] = hidden
    if spheres.holdouts()[i]:
        record["holdout"] = True
    if spheres.object_indices()[i]:
        record["object_index"] = int(spheres.object_indices()[i])
    if spheres.color is not None:
        record["color"] = spheres.color[i].tolist()
    return record


def _world_record(world: World) -> dict:
    """The world's fields; its light only where it lights (files of worlds that light nothing unchanged)."""
    record = _record(world)
    if not np.any(world.light > 0):
        del record["light"]
    return record


def scene_to_dict(scene: Scene, settings: RenderSettings | None = None) -> dict:
    data = {
        "camera": _record(scene.camera),
        "materials": [_record(m) for m in scene.materials],
        "spheres": [_sphere_record(scene.spheres, i) for i in range(len(scene.spheres))],
        "lights": [_record(light) for light in scene.lights],
        "world": _world_record(scene.world),
    }
    if settings is not None:
        data["render"] = _plain(_record(settings))
        if settings.region is not None:
            data["render"]["region"] = list(settings.region)
    return data


# Python objects per byte of JSON text, at most (a list of short numbers: a float object and a pointer for
# every 4-5 characters): what reading a file can cost, checked before it is read.
JSON_MEMORY_PER_BYTE = 8


def read_text_file(path: str | Path, memory_per_byte: int) -> str:
    """A scene file's text: refused in one line naming the file where it cannot be read, is not UTF-8, or
    would take more memory to read than the machine has."""
    try:
        size = Path(path).stat().st_size
        refused = memory.shortfall(size * memory_per_byte, f"{path} ({memory.gib(size)})")
        if refused:
            raise SceneError(f"{refused}: too large to read")
        data = Path(path).read_bytes()
    except OSError as error:
        raise SceneError(f"{path}: cannot read ({error.strerror})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b"\n") + 1
        raise SceneError(f"{path}:{line}: not UTF-8 text (byte 0x{data[error.start]:02x})") from None


def load_scene(path: str | Path) -> tuple[Scene, RenderSettings]:
    """Load a scene JSON file; raises :class:`SceneError` for unreadable or invalid files."""
    text = read_text_file(path, JSON_MEMORY_PER_BYTE)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise SceneError(f"{path}: invalid JSON at line {error.lineno}: {error.msg}") from None
    except RecursionError:   # Python's parser recurses once per level: no scene nests like this
        raise SceneError(f"{path}: JSON nested too deeply: not a scene file") from None
    try:
        return scene_from_dict(data)
    except SceneError as error:
        raise SceneError(f"{path}: {error}") from None


def save_scene(path: str | Path, scene: Scene, settings: RenderSettings | None = None) -> None:
    Path(path).write_text(json.dumps(scene_to_dict(scene, settings), indent=1) + "\n")
