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


def parse_nff(text: str, name: str = "<nff>") -> tuple[Scene, RenderSettings, list[str]]:
    """Parse NFF text; returns the scene, its render settings and notes on what was not modelled."""
    lines = text.splitlines()
    view = {}
    background = np.zeros(3)
    light_positions, light_colours = [], []
    materials: list[Material] = []
    centers, radii, indices = [], [], []
    skipped = {"c": 0, "p": 0, "pp": 0}
    i = 0

    def where(index: int) -> str:
        return f"{name}:{index + 1}"

    def data_line(index: int) -> list[str]:
        if index >= len(lines):
            raise SceneError(f"{where(index - 1)}: file ends inside a record")
        return lines[index].split()

    while i < len(lines):
        fields = lines[i].split()
        if not fields or fields[0].startswith("#"):
            i += 1
            continue
        kind, rest = fields[0], fields[1:]
        if kind == "v":
            for key, count in (("from", 3), ("at", 3), ("up", 3), ("angle", 1), ("hither", 1), ("resolution", 2)):
                i += 1
                line = data_line(i)
                if not line or line[0] != key:
                    raise SceneError(f"{where(i)}: expected '{key}' in the viewpoint block")
                view[key] = _numbers(line[1:], count, where(i))
        elif kind == "b":
            background = np.array(_numbers(rest, 3, where(i)))
        elif kind == "l":
            values = _numbers(rest, 3, where(i), optional=3)
            if len(values) not in (3, 6):
                raise SceneError(f"{where(i)}: a light is 'l x y z [r g b]'")
            light_positions.append(values[:3])
            light_colours.append(values[3:] or [1.0, 1.0, 1.0])
        elif kind == "f":
            r, g, b, kd, ks, shine, t, ior = _numbers(rest, 8, where(i))
            if shine <= 0:
                raise SceneError(f"{where(i)}: Shine must be > 0, got {shine}")
            materials.append(Material(name=f"f{len(materials)}", color=np.array([r, g, b]), kd=kd, ks=ks,
                                      kr=ks, kt=t, ior=ior, shininess=shine, fresnel="none"))
        elif kind == "s":
            if not materials:
                raise SceneError(f"{where(i)}: sphere before any fill material (f)")
            x, y, z, radius = _numbers(rest, 4, where(i))
            centers.append([x, y, z])
            radii.append(radius)
            indices.append(len(materials) - 1)
        elif kind == "c":
            i += 2  # base and apex lines
            data_line(i)
            skipped["c"] += 1
        elif kind in ("p", "pp"):
            count = _numbers(rest, 1, where(i))[0]
            if count < 3 or count != int(count):
                raise SceneError(f"{where(i)}: a polygon needs an integer vertex count >= 3")
            i += int(count)
            data_line(i)
            skipped[kind] += 1
        else:
            raise SceneError(f"{where(i)}: unknown NFF record {kind!r}")
        i += 1

    if "from" not in view:
        raise SceneError(f"{name}: no viewpoint (v) block")
    eye, at = np.array(view["from"]), np.array(view["at"])
    camera = Camera(position=eye, forward=at - eye, up=np.array(view["up"]), fov_deg=view["angle"][0],
                    fov_axis="horizontal")
    lights = [PointLight(position=np.array(p), color=np.array(c),
                         strength=float(np.sum((np.array(p) - at) ** 2)) * math.pi / len(light_positions))
              for p, c in zip(light_positions, light_colours)]
    spheres = Spheres(np.array(centers).reshape(-1, 3), np.array(radii), np.array(indices, dtype=np.int64))
    scene = Scene(camera, spheres, materials, lights, World(background=background)).validate()
    width, height = (int(v) for v in view["resolution"])
    settings = RenderSettings(width=width, height=height, specular="phong")
    labels = {"c": "cones/cylinders", "p": "polygons", "pp": "polygonal patches"}
    notes = [f"{count} {labels[kind]} not modelled (the tracer models spheres only)"
             for kind, count in skipped.items() if count]
    return scene, settings, notes


def load_nff(path: str | Path) -> tuple[Scene, RenderSettings, list[str]]:
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise SceneError(f"{path}: cannot read ({error.strerror})") from None
    return parse_nff(text, str(path))
