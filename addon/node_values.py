"""The value a shader socket takes, as a small expression: constants, per-sphere reads (an Attribute node's
point, instance or object attribute; Object Info's Color) and the operations of the nodes between (Mix,
Mix RGB, Math, Clamp, Menu Switch, Light Path's Is Camera Ray, the implicit conversions), built from the
node graph through reroutes and node groups (node_links.follow) and evaluated with numpy over an object's
spheres (``evaluate``). Every value is RGB, (3,) for all spheres or (n, 3) per sphere; a float is a grey.
What cannot be followed is named in a warning, in Blender's words, and takes its socket's default."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .node_links import by_identifier, follow

# Blender's implicit colour -> float conversion: the luminance of scene-linear Rec. 709.
LUMINANCE = np.array([0.2126729, 0.7151522, 0.0721750])
# The Attribute node's types read per sphere: a point's, an instance's and the object's (a property).
PER_SPHERE_ATTRIBUTE_TYPES = ("GEOMETRY", "INSTANCER", "OBJECT")
# Cycles' Math operations on a per-sphere value, channel-wise on greys (Cycles' safe forms).
MATH = {
    "ADD": lambda a, b, c=None: a + b,
    "SUBTRACT": lambda a, b, c=None: a - b,
    "MULTIPLY": lambda a, b, c=None: a * b,
    "DIVIDE": lambda a, b, c=None: np.divide(a, b, out=np.zeros(np.broadcast(a, b).shape), where=b != 0),
    "MULTIPLY_ADD": lambda a, b, c=None: a * b + c,
    "POWER": lambda a, b, c=None: _safe_power(a, b),
    "MINIMUM": lambda a, b, c=None: np.minimum(a, b),
    "MAXIMUM": lambda a, b, c=None: np.maximum(a, b),
    "ABSOLUTE": lambda a, b, c=None: np.abs(a),
    "SQRT": lambda a, b, c=None: np.sqrt(np.maximum(a, 0.0)),
}


@dataclass(frozen=True)
class Constant:
    value: tuple   # RGB


@dataclass(frozen=True)
class Read:
    """A per-sphere read: an attribute (its name, the Attribute node's type and output) or, with
    ``attribute`` empty, Object Info's Color."""
    attribute: str = ""
    attribute_type: str = ""
    output: str = "Color"   # Color (or Vector), Fac (the mean of a colour) or Alpha

    def describe(self) -> str:
        return f"attribute {self.attribute!r}" if self.attribute else "Object Info's Color"


@dataclass(frozen=True)
class Operation:
    """``name`` (a MATH key, or mix, multiply, clamp, luminance, mean) applied to ``operands``."""
    name: str
    operands: tuple


def constant(value) -> Constant:
    values = [float(v) for v in value] if hasattr(value, "__len__") else [float(value)]
    return Constant(tuple(values[:3]) if len(values) >= 3 else (values[0],) * 3)


def reads(expression) -> list[Read]:
    """The per-sphere reads in ``expression``."""
    if isinstance(expression, Read):
        return [expression]
    if isinstance(expression, Operation):
        return [r for operand in expression.operands for r in reads(operand)]
    return []


def constant_value(expression) -> np.ndarray | None:
    """The value of an expression without per-sphere reads, or None."""
    return None if reads(expression) else evaluate(expression, lambda read: None)


class Builder:
    """Builds the expression of sockets of one material or world, warning (about ``where``) of what it
    cannot follow. ``light_path`` gives Light Path outputs as constants (the world's two kinds of ray)."""

    def __init__(self, where: str, warnings: list[str], light_path: dict | None = None):
        self.where, self.warnings, self.light_path = where, warnings, light_path or {}

    def value(self, socket, groups: tuple = ()):
        """The expression of the value that input ``socket`` takes, in its own type."""
        node, output, groups = follow(socket, groups)
        if node is None:
            return default(output)
        handler = NODES.get(node.bl_idname)
        result = handler(self, node, output, groups) if handler is not None else "not followed"
        if isinstance(result, str):   # why it cannot be followed
            self.warnings.append(f"{self.where}: input '{socket.name}' of '{socket.node.name}' is linked to "
                                 f"'{node.name}' ({node.bl_idname}: {result}); its default value is used")
            return default(socket)
        return convert(result, output.type, socket.type)



def default(socket) -> Constant:
    """A socket's default value (a shader or menu socket's: 0)."""
    value = getattr(socket, "default_value", 0.0)
    return constant(0.0 if value is None or isinstance(value, str) else value)


def convert(expression, from_type: str, to_type: str):
    """Blender's implicit conversions: colour to float by luminance, vector to float by the mean."""
    if to_type == "VALUE" and from_type == "RGBA":
        return Operation("luminance", (expression,))
    if to_type == "VALUE" and from_type == "VECTOR":
        return Operation("mean", (expression,))
    return expression


def _mix(builder, node, output, groups):
    if node.bl_idname == "ShaderNodeMixRGB":
        factor, a, b = (node.inputs[name] for name in ("Fac", "Color1", "Color2"))
        clamp_factor, clamp_result = True, node.use_clamp
    else:
        kind = {"RGBA": "Color", "FLOAT": "Float"}.get(node.data_type)
        if kind is None:
            return f"mixes {node.data_type.lower()}s, which is not followed"
        factor, a, b = (by_identifier(node.inputs, name) for name in ("Factor_Float", f"A_{kind}", f"B_{kind}"))
        clamp_factor, clamp_result = node.clamp_factor, getattr(node, "clamp_result", False) and kind == "Color"
    blend = getattr(node, "blend_type", "MIX")
    if blend not in ("MIX", "MULTIPLY"):
        return f"blends by {blend.title()}, which is not followed"
    f = builder.value(factor, groups)
    f = Operation("clamp", (f,)) if clamp_factor else f
    result = Operation(blend.lower(), (f, builder.value(a, groups), builder.value(b, groups)))
    return Operation("clamp", (result,)) if clamp_result else result


def _math(builder, node, output, groups):
    if node.operation not in MATH:
        return f"computes {node.operation.title()}, which is not followed"
    result = Operation(node.operation, tuple(builder.value(s, groups) for s in list(node.inputs)[:3]))
    return Operation("clamp", (result,)) if node.use_clamp else result


def _clamp(builder, node, output, groups):
    if getattr(node, "clamp_type", "MINMAX") != "MINMAX":
        return "clamps by Range, which is not followed"
    low, high = builder.value(node.inputs["Min"], groups), builder.value(node.inputs["Max"], groups)
    return Operation("MINIMUM", (Operation("MAXIMUM", (builder.value(node.inputs["Value"], groups), low)), high))


def _menu_switch(builder, node, output, groups):
    """The item that the Menu input selects (a constant, found through the groups it comes from)."""
    menu, chosen = node.inputs[0], None
    source, socket, _ = follow(menu, groups)
    if source is None:
        chosen = socket.default_value
    items = [s for s in list(node.inputs)[1:] if s.enabled and s.name == chosen]
    if not items:
        return "switches by a menu that is not a constant"
    return builder.value(items[0], groups)


def _attribute(builder, node, output, groups):
    if node.attribute_type not in PER_SPHERE_ATTRIBUTE_TYPES or not node.attribute_name:
        return (f"reads a {node.attribute_type.replace('_', ' ').title()} "
                                                   f"attribute, which is not read per sphere")
    name = "Color" if output.identifier == "Vector" else output.identifier
    return Read(node.attribute_name, node.attribute_type, name)


def _object_info(builder, node, output, groups):
    if output.identifier != "Color":
        return f"gives {output.name}, which is not read per sphere"
    return Read()


def _ambient_occlusion(builder, node, output, groups):
    """Taken as unoccluded: its AO is 1 and its Color passes through."""
    builder.warnings.append(f"{builder.where}: node '{node.name}' (Ambient Occlusion) is not modelled; "
                            f"its AO is taken as 1 (unoccluded), its Color passes through")
    return constant(1.0) if output.identifier == "AO" else builder.value(node.inputs["Color"], groups)


def _light_path(builder, node, output, groups):
    if output.identifier not in builder.light_path:
        return f"gives {output.name}, which is not followed"
    return constant(builder.light_path[output.identifier])


def _checker(builder, node, output, groups):
    """A Checker Texture of two constant colours: seen from afar (and in the preview's floor) its mean."""
    first, second = (constant_value(builder.value(node.inputs[n], groups)) for n in ("Color1", "Color2"))
    if first is None or second is None or output.identifier != "Color":
        return "not followed"
    builder.warnings.append(f"{builder.where}: node '{node.name}' is a Checker Texture; the mean of its two "
                            f"colours is used")
    return constant((first + second) / 2.0)


NODES = {
    "ShaderNodeMix": _mix, "ShaderNodeMixRGB": _mix, "ShaderNodeMath": _math, "ShaderNodeClamp": _clamp,
    "GeometryNodeMenuSwitch": _menu_switch, "ShaderNodeAttribute": _attribute,
    "ShaderNodeObjectInfo": _object_info, "ShaderNodeAmbientOcclusion": _ambient_occlusion,
    "ShaderNodeLightPath": _light_path, "ShaderNodeTexChecker": _checker,
    "ShaderNodeRGB": lambda builder, node, output, groups: constant(output.default_value),
    "ShaderNodeValue": lambda builder, node, output, groups: constant(output.default_value),
}


def _safe_power(a, b):
    """Cycles' safe_powf: 0 for a negative base with a non-integer exponent."""
    a, b = np.broadcast_arrays(a, b)
    valid = (a >= 0) | (b == np.round(b))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(valid, np.power(np.where(valid, a, 1.0), b), 0.0)


def evaluate(expression, read) -> np.ndarray | None:
    """The value of ``expression``: (3,) or (n, 3); ``read(Read)`` gives a read's value or None (then the
    whole is None). A mix whose factor is 0 (or 1) for every sphere does not evaluate the side it drops."""
    if isinstance(expression, Constant):
        return np.array(expression.value, dtype=np.float64)
    if isinstance(expression, Read):
        return read(expression)
    name, operands = expression.name, expression.operands
    first = evaluate(operands[0], read)
    if first is None:
        return None
    if name in ("clamp", "luminance", "mean"):
        return {"clamp": lambda: np.clip(first, 0.0, 1.0),
                "luminance": lambda: np.repeat((first @ LUMINANCE)[..., None], 3, axis=-1),
                "mean": lambda: np.repeat(first.mean(axis=-1, keepdims=True), 3, axis=-1)}[name]()
    if name in ("mix", "multiply"):
        return _blend(name, first, operands, read)
    rest = [evaluate(operand, read) for operand in operands[1:]]
    return None if any(value is None for value in rest) else MATH[name](first, *rest)


def _blend(name: str, factor: np.ndarray, operands: tuple, read):
    if name == "mix" and np.all(factor == 1.0):   # A is not read (nor warned about)
        return evaluate(operands[2], read)
    a = evaluate(operands[1], read)
    if a is None or not np.any(factor):
        return a
    b = evaluate(operands[2], read)
    if b is None:
        return None
    return a + factor * (b - a) if name == "mix" else a * (1.0 - factor + factor * b)
