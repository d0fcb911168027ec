"""Reader for Eric Haines' Neutral File Format (NFF), the format of the Standard Procedural Databases.

Modelled: viewpoint (v: from/at/up/angle/hither/resolution), background (b), point lights (l),
fill materials (f r g b Kd Ks Shine T ior), spheres (s). Cones/cylinders (c), polygons (p) and
polygonal patches (pp) are skipped with their data lines and reported as not modelled.
NFF lights carry no intensity: each gets |position - at|^2 * pi / (light count) W/sr, so that the
lights together give a white Lambertian surface at the look-at point a radiance of about 1.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .scene import (Camera, Material, PointLight, RenderSettings, Scene, SceneError, Spheres, World)


def _numbers(fields: list[str], count: int, where: str, optional: int = 0) -> list[float]:
    if not count <= len(fields) <= count + optional:
        raise SceneError(f"{where}: expected {count}{f'-{count + optional}' if optional else ''} numbers, "
                         f"got {len(fields)}")
    try:
        return [float(f) for f in fields]
    except ValueError:
        raise SceneError(f"{where}: not a number in {' '.join(fields)!r}") from None


class _Reader:
    """One pass over the lines: each record kind has a method that reads it (and its data lines) and
    returns the index of its last line."""

    def __init__(self, text: str, name: str):
        self.lines, self.name = text.splitlines(), name
        self.view: dict[str, list[float]] = {}
        self.background = np.zeros(3)
        self.light_positions: list[list[float]] = []
        self.light_colours: list[list[float]] = []
        self.materials: list[Material] = []
        self.centers, self.radii, self.indices = [], [], []
        self.skipped = {"c": 0, "p": 0, "pp": 0}

    def where(self, index: int) -> str:
        return f"{self.name}:{index + 1}"

    def data_line(self, index: int) -> list[str]:
        if index >= len(self.lines):
            raise SceneError(f"{self.where(index - 1)}: file ends inside a record")
        return self.lines[index].split()

    def read(self) -> None:
        records = {"v": self.viewpoint, "b": self.background_colour, "l": self.light, "f": self.fill,
                   "s": self.sphere, "c": self.cone, "p": self.polygon, "pp": self.polygon}
        i = 0
        while i < len(self.lines):
            fields = self.lines[i].split()
            if fields and not fields[0].startswith("#"):
                if fields[0] not in records:
                    raise SceneError(f"{self.where(i)}: unknown NFF record {fields[0]!r}")
                i = records[fields[0]](i, fields[0], fields[1:])
            i += 1

    def viewpoint(self, i: int, kind: str, rest: list[str]) -> int:
        for key, count in (("from", 3), ("at", 3), ("up", 3), ("angle", 1), ("hither", 1), ("resolution", 2)):
            i += 1
            line = self.data_line(i)
            if not line or line[0] != key:
                raise SceneError(f"{self.where(i)}: expected '{key}' in the viewpoint block")
            self.view[key] = _numbers(line[1:], count, self.where(i))
        return i

    def background_colour(self, i: int, kind: str, rest: list[str]) -> int:
        self.background = np.array(_numbers(rest, 3, self.where(i)))
        return i

    def light(self, i: int, kind: str, rest: list[str]) -> int:
        values = _numbers(rest, 3, self.where(i), optional=3)
        if len(values) not in (3, 6):
            raise SceneError(f"{self.where(i)}: a light is 'l x y z [r g b]'")
        self.light_positions.append(values[:3])
        self.light_colours.append(values[3:] or [1.0, 1.0, 1.0])
        return i

    def fill(self, i: int, kind: str, rest: list[str]) -> int:
        r, g, b, kd, ks, shine, t, ior = _numbers(rest, 8, self.where(i))
        if shine <= 0:
            raise SceneError(f"{self.where(i)}: Shine must be > 0, got {shine}")
        self.materials.append(Material(name=f"f{len(self.materials)}", color=np.array([r, g, b]), kd=kd, ks=ks,
                                       kr=ks, kt=t, ior=ior, shininess=shine, fresnel="none"))
        return i

    def sphere(self, i: int, kind: str, rest: list[str]) -> int:
        if not self.materials:
            raise SceneError(f"{self.where(i)}: sphere before any fill material (f)")
        x, y, z, radius = _numbers(rest, 4, self.where(i))
        self.centers.append([x, y, z])
        self.radii.append(radius)
        self.indices.append(len(self.materials) - 1)
        return i

    def cone(self, i: int, kind: str, rest: list[str]) -> int:
        i += 2  # base and apex lines
        self.data_line(i)
        self.skipped["c"] += 1
        return i

    def polygon(self, i: int, kind: str, rest: list[str]) -> int:
        count = _numbers(rest, 1, self.where(i))[0]
        if count < 3 or count != int(count):
            raise SceneError(f"{self.where(i)}: a polygon needs an integer vertex count >= 3")
        i += int(count)
        self.data_line(i)
        self.skipped[kind] += 1
        return i

    def scene(self) -> tuple[Scene, RenderSettings, list[str]]:
        if "from" not in self.view:
            raise SceneError(f"{self.name}: no viewpoint (v) block")
        view = self.view
        eye, at = np.array(view["from"]), np.array(view["at"])
        camera = Camera(position=eye, forward=at - eye, up=np.array(view["up"]), fov_deg=view["angle"][0],
                        fov_axis="horizontal")
        lights = [PointLight(position=np.array(p), color=np.array(c),
                             strength=float(np.sum((np.array(p) - at) ** 2)) * math.pi / len(self.light_positions))
                  for p, c in zip(self.light_positions, self.light_colours)]
        spheres = Spheres(np.array(self.centers).reshape(-1, 3), np.array(self.radii),
                          np.array(self.indices, dtype=np.int64))
        scene = Scene(camera, spheres, self.materials, lights, World(background=self.background)).validate()
        width, height = (int(v) for v in view["resolution"])
        settings = RenderSettings(width=width, height=height, specular="phong")
        labels = {"c": "cones/cylinders", "p": "polygons", "pp": "polygonal patches"}
        notes = [f"{count} {labels[kind]} not modelled (the tracer models spheres only)"
                 for kind, count in self.skipped.items() if count]
        return scene, settings, notes


def parse_nff(text: str, name: str = "<nff>") -> tuple[Scene, RenderSettings, list[str]]:
    """Parse NFF text; returns the scene, its render settings and notes on what was not modelled."""
    reader = _Reader(text, name)
    reader.read()
    return reader.scene()


def load_nff(path: str | Path) -> tuple[Scene, RenderSettings, list[str]]:
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise SceneError(f"{path}: cannot read ({error.strerror})") from None
    return parse_nff(text, str(path))
