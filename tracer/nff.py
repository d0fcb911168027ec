"""Reader for Eric Haines' Neutral File Format (NFF), the format of the Standard Procedural Databases (SPD).

Modelled: viewpoint (v: from/at/up/angle/hither/resolution; hither is the camera's near clipping plane),
background (b), point lights (l), fill materials (f r g b Kd Ks Shine T ior), spheres (s). Skipped, and
reported with a count each: cones/cylinders (c, with base and apex on the record's own line as the SPD writes
them, or on the next two as NFF.TXT shows them), polygons (p) and polygonal patches (pp).
``angle`` spans the centres of the outermost pixels (NFF.TXT), taken across the image's width. A ``#`` starts a
comment that runs to the end of its line. Every error names the file and line.
NFF lights carry no intensity: each gets d^2 * pi / (light count) W/sr, d its distance to the look-at point,
so that the lights together give a white Lambertian surface there a radiance of about 1; d is at least the eye's
distance to that point, so that a light placed at it still lights the scene.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from .scene import (MAX_COORDINATE, Camera, Material, PointLight, RenderSettings, Scene, SceneError, Spheres,
                    World, read_text_file)

# The SPD's rules for its reference ray counts (its Readme.txt): 513 x 513 rays, depth 5 counting the eye
# ray, a reflection ray at every reflective hit whatever its weight. One sample per pixel through the
# pixel (the SPD's corners are the centres of an `angle` measured between outer pixel centres).
SPD_RULES = {"width": 513, "height": 513, "spp": 1, "max_depth": 5, "min_contribution": 0.0,
             "pixel_filter": "box", "filter_width": 1.0, "adaptive_spp": 0}
VIEW_KEYS = (("from", 3), ("at", 3), ("up", 3), ("angle", 1), ("hither", 1), ("resolution", 2))
SKIPPED_LABELS = {"c": "cones/cylinders", "p": "polygons", "pp": "polygonal patches"}
VERTEX_NUMBERS = {"p": 3, "pp": 6}  # a patch vertex carries its normal too


def _numbers(fields: list[str], count: int, where: str, optional: int = 0) -> list[float]:
    if not count <= len(fields) <= count + optional:
        raise SceneError(f"{where}: expected {count}{f'-{count + optional}' if optional else ''} numbers, "
                         f"got {len(fields)}")
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise SceneError(f"{where}: not a number in {' '.join(fields)!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise SceneError(f"{where}: NaN or Inf in {' '.join(fields)!r}")
    return values


def _checked(where: str, validate, *args) -> None:
    """Runs a scene element's own validation, naming the NFF line where it fails."""
    try:
        validate(*args)
    except SceneError as error:
        raise SceneError(f"{where}: {error}") from None


def _parallel(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether a and b span no plane (either may be zero), by the test Camera.validate applies to forward/up."""
    scale_a, scale_b = np.abs(a).max(), np.abs(b).max()
    if scale_a == 0 or scale_b == 0:
        return True
    a, b = a / scale_a, b / scale_b  # no overflow for any finite input
    return float(np.linalg.norm(np.cross(a, b))) < 1e-9 * float(np.linalg.norm(a) * np.linalg.norm(b))


def _beyond_limit(values: list[float]) -> bool:
    return max(abs(v) for v in values) > MAX_COORDINATE


# Python objects per byte of NFF text, at most: each line is split into short strings before it is parsed.
NFF_MEMORY_PER_BYTE = 12


def _split_lines(text: str) -> list[str]:
    # One rule for line numbers everywhere, including the line of an undecodable byte (load_nff).
    return re.split(r"\r\n|\r|\n", text)


def fill_material(values: list[float], name: str) -> Material:
    """An NFF fill (r g b Kd Ks Shine T ior) as the tracer's material; Ks also weighs the mirror reflection."""
    r, g, b, kd, ks, shine, t, ior = values
    # ior means nothing where nothing is transmitted: the SPD writes 0 there (gears, rings, tetra, ...).
    return Material(name=name, color=np.array([r, g, b]), kd=kd, ks=ks, kr=ks, kt=t, ior=ior if t > 0 else 1.0,
                    shininess=shine, fresnel="none")


def field_of_view(angle_deg: float, pixels: int) -> float:
    """The tracer's field of view (between the image's edges) for an NFF angle between the centres of the
    outermost of ``pixels`` pixels."""
    half = math.tan(math.radians(angle_deg) / 2.0) * pixels / (pixels - 1)
    return math.degrees(2.0 * math.atan(half))


def nff_camera(eye, at, up, angle_deg: float, width: int, hither: float) -> Camera:
    """The camera of an NFF viewpoint whose angle spans the outer pixel centres of ``width`` pixels across,
    clipping at ``hither``."""
    return Camera(position=np.asarray(eye, dtype=np.float64), forward=np.subtract(at, eye, dtype=np.float64),
                  up=np.asarray(up, dtype=np.float64), fov_deg=field_of_view(angle_deg, width),
                  fov_axis="horizontal", clip_start=hither)


def nff_lights(positions, colors, eye, at) -> list[PointLight]:
    """NFF lights with the strengths the module docstring gives them."""
    eye_distance_squared = float(np.sum(np.subtract(eye, at) ** 2))
    return [PointLight(position=np.asarray(p, dtype=np.float64), color=np.asarray(c, dtype=np.float64),
                       strength=max(float(np.sum(np.subtract(p, at) ** 2)), eye_distance_squared) * math.pi
                       / len(positions))
            for p, c in zip(positions, colors)]


class _Reader:
    """One pass over the lines (each held as its fields, comments cut off): each record kind has a method that
    reads it (and its data lines) and returns the index of its last line."""

    def __init__(self, text: str, name: str):
        self.lines = [line.split("#", 1)[0].split() for line in _split_lines(text)]
        self.name = name
        self.camera: Camera | None = None
        self.view: dict[str, list[float]] = {}
        self.background = np.zeros(3)
        self.light_positions: list[list[float]] = []
        self.light_colors: list[list[float]] = []
        self.materials: list[Material] = []
        self.centers, self.radii, self.indices = [], [], []
        self.skipped = dict.fromkeys(SKIPPED_LABELS, 0)

    def where(self, index: int) -> str:
        return f"{self.name}:{index + 1}"

    def next_line(self, index: int, record: int | None = None) -> int:
        """The first line after ``index`` that is not blank; inside a record (``record``: its line) there must be
        one."""
        index += 1
        while index < len(self.lines) and not self.lines[index]:
            index += 1
        if record is not None and index == len(self.lines):
            raise SceneError(f"{self.where(record)}: file ends inside a record ({self.lines[record][0]})")
        return index

    def read(self) -> None:
        records = {"v": self.viewpoint, "b": self.background_color, "l": self.light, "f": self.fill,
                   "s": self.sphere, "c": self.cone, "p": self.polygon, "pp": self.polygon}
        i = self.next_line(-1)
        while i < len(self.lines):
            kind, *rest = self.lines[i]
            if kind not in records:
                raise SceneError(f"{self.where(i)}: unknown NFF record {kind!r}")
            i = self.next_line(records[kind](i, kind, rest))

    def viewpoint(self, i: int, kind: str, rest: list[str]) -> int:
        record, lines = i, {}
        for key, count in VIEW_KEYS:
            i = self.next_line(i, record)
            fields = self.lines[i]
            if fields[0] != key:
                raise SceneError(f"{self.where(i)}: expected '{key}' in the viewpoint block")
            self.view[key], lines[key] = _numbers(fields[1:], count, self.where(i)), i
        self.camera = self.view_camera(lines)
        _checked(self.where(record), self.camera.validate)
        return i

    def view_camera(self, lines: dict[str, int]) -> Camera:
        """The camera of the viewpoint just read (``lines``: the line of each key), each value checked at its line."""
        eye, at, up = (np.array(self.view[key]) for key in ("from", "at", "up"))
        angle, (width, height) = self.view["angle"][0], self.view["resolution"]
        for key in ("from", "at"):
            if _beyond_limit(self.view[key]):
                raise SceneError(f"{self.where(lines[key])}: '{key}' lies beyond ±{MAX_COORDINATE:g}")
        if np.array_equal(eye, at):
            raise SceneError(f"{self.where(lines['at'])}: 'at' is the same point as 'from'")
        if _parallel(at - eye, up):
            raise SceneError(f"{self.where(lines['up'])}: 'up' {self.view['up']} is zero or parallel to the "
                             f"view direction (from 'from' to 'at')")
        if not 0.0 < angle < 180.0:
            raise SceneError(f"{self.where(lines['angle'])}: angle must lie between 0 and 180 degrees, got {angle:g}")
        if width != int(width) or height != int(height) or width < 2 or height < 1:
            raise SceneError(f"{self.where(lines['resolution'])}: resolution must be whole numbers of pixels, at "
                             f"least 2 across (the angle spans the outer pixel centres), got {width:g} {height:g}")
        hither = self.view["hither"][0]
        if not 0.0 <= hither <= MAX_COORDINATE:
            raise SceneError(f"{self.where(lines['hither'])}: hither must lie between 0 and {MAX_COORDINATE:g}, "
                             f"got {hither:g}")
        return nff_camera(eye, at, up, angle, int(width), hither)

    def background_color(self, i: int, kind: str, rest: list[str]) -> int:
        self.background = np.array(_numbers(rest, 3, self.where(i)))
        _checked(self.where(i), World(background=self.background).validate)
        return i

    def light(self, i: int, kind: str, rest: list[str]) -> int:
        values = _numbers(rest, 3, self.where(i), optional=3)
        if len(values) not in (3, 6):
            raise SceneError(f"{self.where(i)}: a light is 'l x y z [r g b]'")
        if _beyond_limit(values[:3]):
            raise SceneError(f"{self.where(i)}: the light lies beyond ±{MAX_COORDINATE:g}")
        color = values[3:] or [1.0, 1.0, 1.0]
        if min(color) < 0:
            raise SceneError(f"{self.where(i)}: negative light colour {color}")
        self.light_positions.append(values[:3])
        self.light_colors.append(color)
        return i

    def fill(self, i: int, kind: str, rest: list[str]) -> int:
        material = fill_material(_numbers(rest, 8, self.where(i)), f"f{len(self.materials)}")
        _checked(self.where(i), material.validate, len(self.materials))
        self.materials.append(material)
        return i

    def sphere(self, i: int, kind: str, rest: list[str]) -> int:
        if not self.materials:
            raise SceneError(f"{self.where(i)}: sphere before any fill material (f)")
        x, y, z, radius = _numbers(rest, 4, self.where(i))
        if radius <= 0:
            raise SceneError(f"{self.where(i)}: radius must be > 0, got {radius:g}")
        if max(abs(x), abs(y), abs(z)) + radius > MAX_COORDINATE:
            raise SceneError(f"{self.where(i)}: the sphere reaches beyond ±{MAX_COORDINATE:g}")
        self.centers.append([x, y, z])
        self.radii.append(radius)
        self.indices.append(len(self.materials) - 1)
        return i

    def cone(self, i: int, kind: str, rest: list[str]) -> int:
        """Base and apex (x y z r each) on the record's own line, as the SPD writes them, or on the next two."""
        if rest:
            _numbers(rest, 8, f"{self.where(i)}: a cone/cylinder's base and apex (x y z r each)")
        else:
            record = i
            for _ in ("base", "apex"):
                i = self.next_line(i, record)
                _numbers(self.lines[i], 4, f"{self.where(i)}: the cone/cylinder at line {record + 1}")
        self.skipped[kind] += 1
        return i

    def polygon(self, i: int, kind: str, rest: list[str]) -> int:
        count = _numbers(rest, 1, self.where(i))[0]
        if count < 3 or count != int(count):
            raise SceneError(f"{self.where(i)}: a polygon needs an integer vertex count >= 3")
        record = i
        for vertex in range(int(count)):
            i = self.next_line(i, record)
            _numbers(self.lines[i], VERTEX_NUMBERS[kind],
                     f"{self.where(i)}: vertex {vertex + 1} of '{kind} {int(count)}' at line {record + 1}")
        self.skipped[kind] += 1
        return i

    def scene(self) -> tuple[Scene, RenderSettings, list[str]]:
        if self.camera is None:
            raise SceneError(f"{self.name}: no viewpoint (v) block")
        lights = nff_lights(self.light_positions, self.light_colors, self.view["from"], self.view["at"])
        spheres = Spheres(np.array(self.centers).reshape(-1, 3), np.array(self.radii),
                          np.array(self.indices, dtype=np.int64))
        scene = Scene(self.camera, spheres, self.materials, lights, World(background=self.background)).validate()
        width, height = (int(v) for v in self.view["resolution"])
        settings = RenderSettings(width=width, height=height, specular="phong")
        notes = [f"{count} {SKIPPED_LABELS[kind]} not modelled (the tracer models spheres only)"
                 for kind, count in self.skipped.items() if count]
        return scene, settings, notes


def parse_nff(text: str, name: str = "<nff>") -> tuple[Scene, RenderSettings, list[str]]:
    """Parse NFF text; returns the scene, its render settings and notes on what was not modelled."""
    reader = _Reader(text, name)
    reader.read()
    return reader.scene()


def load_nff(path: str | Path) -> tuple[Scene, RenderSettings, list[str]]:
    return parse_nff(read_text_file(path, NFF_MEMORY_PER_BYTE), str(path))
