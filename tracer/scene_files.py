"""Scene files: a scene and its render settings read from and written to JSON, or to .npz for big scenes.

Both are read and written in time linear in the sphere count; the suffix picks the format (``.npz``: the
arrays below; anything else: JSON). Either is one self-contained file.

* **JSON** (human-readable): one object with the sections ``camera``, ``materials``, ``spheres``, ``lights``,
  ``world`` and, optionally, ``render`` (tracer/scene_types.py and tracer/settings.py give every field and
  unit). Each sphere is a record ``{"center": [x, y, z], "radius": r, "material": index or name}``, with
  ``"hidden_from": [ray kinds]``, ``"holdout": true`` and ``"object_index": n`` where not the default, and
  ``"color": [r, g, b]`` (its own base colour; spheres without take their material's); save_scene writes one
  record a line. A level-6 sphereflake (597,871 spheres) takes 76 MB.
* **.npz** (numpy's zip of .npy arrays, readable by ``numpy.load``): the member ``scene.json``, the JSON
  object above without ``spheres`` (UTF-8), and the spheres as the arrays of tracer.scene.Spheres:
  ``centers.npy`` (N, 3) and ``radii.npy`` (N,) numbers, ``materials.npy`` (N,) material indices, and,
  where a sphere differs from the default, ``visibility.npy`` (N,) sums of VISIBILITY_BITS, ``holdout.npy``
  (N,) bools, ``object_index.npy`` (N,) pass indices and ``color.npy`` (N, 3) base colours. Written
  uncompressed (numpy.savez's layout; a compressed archive is read too), integers in the smallest unsigned
  type that holds them (any integer type is read); no pickled objects. 33 bytes a sphere with one material: 178 MB for the level-7 sphereflake.

Both go through the same checks, and a bad sphere is named by its index (``spheres[i]``) in either; arrays
that all hold the default (every sphere visible to every ray, no holdout, object index 0) load as None in
both. A file whose contents would not fit in the memory available is refused in one line before it is read
(an .npz's from its arrays' headers)."""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from . import memory
from .scene_checks import SceneError
from .scene_dicts import scene_from_dict, scene_from_sections, scene_sections, sphere_records
from .scene_types import VISIBLE_TO_ALL, Scene, Spheres, sphere_tags_or_none
from .settings import RenderSettings

# Python objects per byte of JSON text, at most (a list of short numbers: a float object and a pointer for
# every 4-5 characters): what reading a file can cost, checked before it is read.
JSON_MEMORY_PER_BYTE = 8
NPZ_SCENE = "scene.json"
# The .npz's sphere arrays: the dtype kinds each may have, its shape after N, and whether it must be there.
NPZ_ARRAYS = {"centers": ("iuf", (3,), True), "radii": ("iuf", (), True), "materials": ("iu", (), True),
              "visibility": ("iu", (), False), "holdout": ("b", (), False), "object_index": ("iu", (), False),
              "color": ("iuf", (3,), False)}
KIND_WORDS = {"iuf": "numbers", "iu": "integers", "b": "bools"}
NPY_HEADERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
# What a damaged or foreign archive raises while it is read (SceneError, a ValueError, is let through).
ARCHIVE_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError, ValueError)


def _refuse_beyond_memory(need: int, path, size: int) -> None:
    refused = memory.shortfall(need, f"{path} ({memory.gib(size)})")
    if refused:
        raise SceneError(f"{refused}: too large to read")


def _decoded(data: bytes, where: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b"\n") + 1
        raise SceneError(f"{where}:{line}: not UTF-8 text (byte 0x{data[error.start]:02x})") from None


def read_text_file(path: str | Path, memory_per_byte: int) -> str:
    """A scene file's text: refused in one line naming the file where it cannot be read, is not UTF-8, or
    would take more memory to read than the machine has."""
    try:
        size = Path(path).stat().st_size
        _refuse_beyond_memory(size * memory_per_byte, path, size)
        data = Path(path).read_bytes()
    except OSError as error:
        raise SceneError(f"{path}: cannot read ({error.strerror})") from None
    return _decoded(data, str(path))


def _parsed(text: str, where: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise SceneError(f"{where}: invalid JSON at line {error.lineno}: {error.msg}") from None
    except RecursionError:   # Python's parser recurses once per level: no scene nests like this
        raise SceneError(f"{where}: JSON nested too deeply: not a scene file") from None


def _npy_header(archive: zipfile.ZipFile, name: str, path) -> tuple[tuple, np.dtype]:
    """An array's shape and dtype, read from its header and checked against NPZ_ARRAYS before its data."""
    with archive.open(f"{name}.npy") as member:
        version = np.lib.format.read_magic(member)
        if version not in NPY_HEADERS:
            raise SceneError(f"{path}: {name}.npy: .npy format version {version} is not read")
        shape, _, dtype = NPY_HEADERS[version](member)
    kinds, tail, _ = NPZ_ARRAYS[name]
    if dtype.kind not in kinds or dtype.hasobject or tuple(shape[1:]) != tail or len(shape) != 1 + len(tail):
        wanted = f"({', '.join(['N'] + [str(n) for n in tail])}{',' if not tail else ''})"
        raise SceneError(f"{path}: {name}.npy: expected {wanted} {KIND_WORDS[kinds]}, got {dtype} {shape}")
    if int(np.prod(shape)) * dtype.itemsize > archive.getinfo(f"{name}.npy").file_size:
        raise SceneError(f"{path}: {name}.npy: {dtype} {shape} is more than the member holds: the file is damaged")
    return shape, dtype


def _npz_members(archive: zipfile.ZipFile, path) -> dict[str, tuple]:
    """The sphere arrays' shapes and dtypes by name: every member known, the required ones there, one length."""
    names = set(archive.namelist())
    unknown = names - {NPZ_SCENE} - {f"{name}.npy" for name in NPZ_ARRAYS}
    if unknown:
        raise SceneError(f"{path}: unknown member(s) {sorted(unknown)} (an .npz scene holds {NPZ_SCENE} and "
                         f"the arrays {', '.join(NPZ_ARRAYS)})")
    required = [NPZ_SCENE] + [f"{name}.npy" for name, (_, _, needed) in NPZ_ARRAYS.items() if needed]
    missing = [member for member in required if member not in names]
    if missing:
        raise SceneError(f"{path}: no {', '.join(missing)} in the archive")
    headers = {name: _npy_header(archive, name, path) for name in NPZ_ARRAYS if f"{name}.npy" in names}
    lengths = {name: shape[0] for name, (shape, _) in headers.items()}
    if len(set(lengths.values())) > 1:
        raise SceneError(f"{path}: one length for every sphere array, got {lengths}")
    return headers


def _read_npz(path) -> tuple[object, Spheres]:
    """The scene.json's data and the spheres of an .npz file; errors name the file."""
    try:
        size = Path(path).stat().st_size
        with zipfile.ZipFile(path) as archive:
            headers = _npz_members(archive, path)
            need = sum(int(np.prod(shape)) * (dtype.itemsize + 8) for shape, dtype in headers.values())
            _refuse_beyond_memory(need + archive.getinfo(NPZ_SCENE).file_size * JSON_MEMORY_PER_BYTE, path, size)
            data = _parsed(_decoded(archive.read(NPZ_SCENE), f"{path}:{NPZ_SCENE}"), f"{path}:{NPZ_SCENE}")
            arrays = {name: np.lib.format.read_array(archive.open(f"{name}.npy"), allow_pickle=False)
                      for name in headers}
    except OSError as error:
        raise SceneError(f"{path}: cannot read ({error.strerror or error})") from None
    except SceneError:
        raise
    except ARCHIVE_ERRORS as error:
        raise SceneError(f"{path}: not a readable .npz scene ({error})") from None
    tags = sphere_tags_or_none(arrays.get("visibility", VISIBLE_TO_ALL), arrays.get("holdout", False),
                               arrays.get("object_index", 0))
    return data, Spheres(arrays["centers"], arrays["radii"], arrays["materials"], *tags, color=arrays.get("color"))


def _is_npz(path) -> bool:
    return Path(path).suffix.lower() == ".npz"


def load_scene(path: str | Path) -> tuple[Scene, RenderSettings]:
    """Load a scene file (.npz: arrays, otherwise JSON); raises :class:`SceneError` naming the file for
    unreadable or invalid files."""
    if _is_npz(path):
        data, spheres = _read_npz(path)
    else:
        data, spheres = _parsed(read_text_file(path, JSON_MEMORY_PER_BYTE), str(path)), None
    try:
        if spheres is None:
            return scene_from_dict(data)
        if isinstance(data, dict) and "spheres" in data:
            raise SceneError(f"{NPZ_SCENE}: the spheres belong in the arrays ({', '.join(NPZ_ARRAYS)}), not here")
        return scene_from_sections(data, lambda materials: spheres)
    except SceneError as error:
        raise SceneError(f"{path}: {error}") from None


def _json_text(scene: Scene, settings: RenderSettings | None) -> str:
    head = json.dumps(scene_sections(scene, settings), indent=1)[:-2]   # without its closing "\n}"
    records = ",\n  ".join(map(json.dumps, sphere_records(scene.spheres)))
    return f'{head},\n "spheres": [\n  {records}\n ]\n}}\n'


def _compact(array: np.ndarray) -> np.ndarray:
    """Integers >= 0 in the smallest unsigned type that holds them (material indices mostly fit a byte)."""
    if array.dtype.kind not in "iu" or (array.size and array.min() < 0):
        return array
    return array.astype(np.min_scalar_type(array.max(initial=0)))


def _save_npz(path, scene: Scene, settings: RenderSettings | None) -> None:
    spheres = scene.spheres
    arrays = {"centers": spheres.centers, "radii": spheres.radii, "materials": spheres.materials,
              "visibility": spheres.visibility, "holdout": spheres.holdout, "object_index": spheres.object_index,
              "color": spheres.color}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
        archive.writestr(NPZ_SCENE, json.dumps(scene_sections(scene, settings), indent=1) + "\n")
        for name, array in arrays.items():
            if array is not None:
                with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, _compact(np.asarray(array)), allow_pickle=False)


def save_scene(path: str | Path, scene: Scene, settings: RenderSettings | None = None) -> None:
    """Write a scene (and its settings) to ``path``: .npz as arrays, otherwise JSON."""
    if _is_npz(path):
        _save_npz(path, scene, settings)
    else:
        Path(path).write_text(_json_text(scene, settings))
