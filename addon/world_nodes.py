"""Blender's world -> the tracer's World: what camera rays see (the background) and what lights the
surfaces, each the value of the world's shader nodes (through node groups, Mix and Add Shader, a colour
linked as a shader) for its kind of ray: Light Path's Is Camera Ray is 1 for the first, 0 for the second."""

from __future__ import annotations

import numpy as np

from .materials import output_node, uses_nodes
from .node_links import follow
from .node_values import Builder, Operation, constant, constant_value, default
from .tracer_link import tracer

# Blender's mist falloffs as the exponent of (distance - start) / depth, as Cycles applies them.
MIST_FALLOFF = {"QUADRATIC": 2.0, "LINEAR": 1.0, "INVERSE_QUADRATIC": 0.5}
# The world's two kinds of ray, as Light Path outputs: what the camera sees and what lights a surface.
CAMERA_RAY, LIGHT_RAY = {"Is Camera Ray": 1.0}, {"Is Camera Ray": 0.0}


def world_mist(world) -> dict:
    """The world's mist settings (World Properties > Mist Pass) as tracer.World fields."""
    if world is None:
        return {}
    mist = world.mist_settings
    return {"mist_start": max(float(mist.start), 0.0), "mist_depth": max(float(mist.depth), 1e-6),
            "mist_falloff": MIST_FALLOFF[mist.falloff]}


def world_of(world, warnings: list[str]) -> tracer.World:
    """Blender's world (or None) as the tracer's: its background, and, where its Ray Visibility has Diffuse
    on and its nodes are followed to the end, its light: the same radiance from every direction, as Cycles
    lights by a uniform world."""
    background, followed = world_radiance(world, CAMERA_RAY, warnings)
    light, light_followed = world_radiance(world, LIGHT_RAY, [])
    visibility = getattr(world, "cycles_visibility", None)
    diffuse = bool(getattr(visibility, "diffuse", True))
    glossy = bool(getattr(visibility, "glossy", True))
    lights = world is not None and diffuse and bool(np.any(light > 0))
    if lights and not (followed and light_followed):
        warnings.append(f"world {world.name!r}: its Background has a linked input that is not followed (a "
                        f"texture); it lights no surface")
        lights = False
    elif lights and not glossy:   # (Diffuse off, Glossy on: background only, docs/blender.md says so)
        warnings.append(f"world {world.name!r}: Ray Visibility Glossy off with Diffuse on is not modelled: it "
                        "lights glossy reflections too")
    return tracer.World(background=background, light=light if lights else np.zeros(3), **world_mist(world))


def world_radiance(world, ray: dict, warnings: list[str]) -> tuple[np.ndarray, bool]:
    """The world's radiance for a kind of ``ray`` (CAMERA_RAY, LIGHT_RAY) and whether every link was
    followed: the Background's colour x strength on the active World Output; the world colour without
    nodes; black without a world."""
    if world is None:
        return np.zeros(3), True
    if not uses_nodes(world):
        return np.array(world.color[:3], dtype=np.float64), True
    output = output_node(world.node_tree, "world")
    if output is None:
        return np.zeros(3), True
    found: list[str] = []
    builder = Builder(f"world {world.name!r}", found, ray)
    value = constant_value(_emission(builder, output.inputs["Surface"], (), world))
    warnings.extend(found)
    if value is None:
        warnings.append(f"world {world.name!r}: its colour is read per object, which a world has not; the "
                        f"world colour is used")
        return np.array(world.color[:3], dtype=np.float64), False
    return np.maximum(value, 0.0), not found


def _emission(builder: Builder, socket, groups: tuple, world):
    """The expression of what shader socket ``socket`` emits."""
    node, output, inner = follow(socket, groups)
    if node is None:   # no shader: black; an unlinked colour (a group's input linked as a shader): itself
        return constant(0.0) if output.type == "SHADER" else default(output)
    if output.type != "SHADER":   # a colour linked to a shader socket: its emission
        return builder.value(socket, groups)
    if node.bl_idname in ("ShaderNodeBackground", "ShaderNodeEmission"):
        return Operation("MULTIPLY", (builder.value(node.inputs["Color"], inner),
                                      Operation("MAXIMUM", (builder.value(node.inputs["Strength"], inner),
                                                            constant(0.0)))))
    if node.bl_idname == "ShaderNodeMixShader":
        factor = Operation("clamp", (builder.value(node.inputs[0], inner),))
        return Operation("mix", (factor, _emission(builder, node.inputs[1], inner, world),
                                 _emission(builder, node.inputs[2], inner, world)))
    if node.bl_idname == "ShaderNodeAddShader":
        return Operation("ADD", tuple(_emission(builder, node.inputs[i], inner, world) for i in (0, 1)))
    builder.warnings.append(f"world {world.name!r}: surface node '{node.name}' is not a Background node; "
                            f"the world colour is used")
    return constant(world.color[:3])
