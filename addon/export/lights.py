"""Blender's lights -> the tracer's point, spot, sun and area lights (the unit conversions: docs/blender.md)."""

from __future__ import annotations

import math

import numpy as np

from .. import materials as material_mapping
from ..tracer_link import tracer


def light_color(light) -> np.ndarray:
    color = np.array(light.color[:3], dtype=np.float64)
    if getattr(light, "use_temperature", False):
        color = color * np.array(light.temperature_color[:3], dtype=np.float64)
    return color


def light_power(light) -> float:
    """The light's power (W) or sun strength (W/m^2), with its exposure."""
    return float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))


def light_node_emission(light, name: str, warnings: list) -> np.ndarray:
    """What the light's node tree multiplies its colour by, as Cycles renders it: an Emission node on the
    Light Output with its inputs unlinked gives colour x strength (Blender 5.1 gives every light such a
    tree, white at strength 1, which is the plain light). Any other tree is warned about and 1 is used."""
    if not material_mapping.uses_nodes(light):
        return np.ones(3)
    output = material_mapping.output_node(light.node_tree, "light")
    node, _ = material_mapping.surface_node(output)
    emission = node is not None and node.bl_idname == "ShaderNodeEmission"
    if emission and not any(node.inputs[s].is_linked for s in ("Color", "Strength")):
        return (np.array(node.inputs["Color"].default_value[:3], dtype=np.float64)
                * float(node.inputs["Strength"].default_value))
    warnings.append(f"light {name!r}: light node trees other than one Emission node are not modelled; "
                    f"colour and power used")
    return np.ones(3)


def light_left_out(light, matrix: np.ndarray, name: str) -> str | None:
    """Why the Blender light ``light`` under ``matrix`` is left out, as a warning in Blender's terms, or
    None. Cycles renders no light from a spot or area light with a zero scale or size, nor from a sun
    with a zero Z scale. (A negative power is a negative light, in Cycles and here.)"""
    axes = np.linalg.norm(matrix[:3, :3], axis=0)
    shaping_axes = {"SPOT": (0, 1, 2), "AREA": (0, 1, 2), "SUN": (2,)}.get(light.type, ())
    if any(axes[i] == 0 for i in shaping_axes):
        return (f"light {name!r}: scale ({', '.join(f'{a:g}' for a in axes)}) is 0 along an axis, so it "
                f"emits no light (as in Cycles); left out")
    if light.type == "AREA":
        size_y = light.size if light.shape in ("SQUARE", "DISK") else light.size_y
        if light.size == 0 or size_y == 0:
            return (f"light {name!r}: an area light of size {light.size:g} m × {size_y:g} m emits no light "
                    f"(as in Cycles); left out")
    return None


def convert_light(light, matrix: np.ndarray, name: str, warnings: list):
    """One Blender light under a world matrix -> one tracer light (or None, with a warning), casting
    shadows as its Cast Shadow says."""
    converted = _light_of_its_type(light, matrix, name, warnings)
    if converted is not None:
        converted.cast_shadow = bool(getattr(light, "use_shadow", True))
    return converted


def _light_of_its_type(light, matrix: np.ndarray, name: str, warnings: list):
    reason = light_left_out(light, matrix, name)
    if reason is not None:
        warnings.append(reason)
        return None
    position = matrix[:3, 3].copy()
    z_axis = matrix[:3, 2]      # lights shine along their local -Z (0 for a point light flattened along Z)
    direction = -z_axis / (np.linalg.norm(z_axis) or 1.0)
    color = light_color(light) * light_node_emission(light, name, warnings)
    power = light_power(light)
    for attribute, label in (("diffuse_factor", "diffuse"), ("specular_factor", "specular")):
        value = getattr(light, attribute, 1.0)
        if abs(value - 1.0) > 1e-6:
            warnings.append(f"light {name!r}: {label} factor {value:g} is not modelled (1 used)")
    if light.type == "POINT":
        return tracer.PointLight(position=position, color=color, strength=power / (4 * math.pi),
                                 radius=float(light.shadow_soft_size))
    if light.type == "SPOT":
        # Spot Size reaches 180 degrees, which float32 radians put a hair above it.
        return tracer.SpotLight(position=position, direction=direction, color=color,
                                strength=power / (4 * math.pi), radius=float(light.shadow_soft_size),
                                spot_angle_deg=min(math.degrees(float(light.spot_size)), 180.0),
                                blend=float(light.spot_blend))
    if light.type == "SUN":
        return tracer.SunLight(direction=direction, color=color, strength=power,
                               angle_deg=min(math.degrees(float(light.angle)), 179.0))
    if light.type == "AREA":
        return area_light(light, matrix, name, color, power, warnings)
    warnings.append(f"light {name!r}: type {light.type} is not supported")
    return None


def area_light(light, matrix: np.ndarray, name: str, color: np.ndarray, power: float,
               warnings: list) -> "tracer.AreaLight":
    axis_u, axis_v = matrix[:3, 0], matrix[:3, 1]
    scale_u, scale_v = float(np.linalg.norm(axis_u)), float(np.linalg.norm(axis_v))
    size_u = float(light.size) * scale_u
    square = light.shape in ("SQUARE", "DISK")
    size_v = (float(light.size) if square else float(light.size_y)) * scale_v
    shape = "disk" if light.shape in ("DISK", "ELLIPSE") else "rectangle"
    area = size_u * size_v * (math.pi / 4 if shape == "disk" else 1.0)
    spread = float(getattr(light, "spread", math.pi))
    if spread < math.pi - 1e-4:
        warnings.append(f"light {name!r}: area light spread {math.degrees(spread):g} deg is not "
                        f"modelled (180 used)")
    if not getattr(light, "normalize", True):
        power *= area          # un-normalised: the power is per unit area
    # A one-sided Lambertian emitter of power P over area A has radiance P / (pi A) [W/(m^2 sr)]
    # (measured against Cycles: tests/addon/test_addon_cycles.py).
    return tracer.AreaLight(position=matrix[:3, 3].copy(), direction=-matrix[:3, 2], axis_u=axis_u / scale_u,
                            size=[size_u, size_v], shape=shape, color=color, strength=power / (math.pi * area))

