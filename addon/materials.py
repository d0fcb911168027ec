"""Blender materials -> the tracer's :class:`Material` (see docs/blender.md for the table), and the
world's node tree -> the background colour.

The active material output for this engine is found as Cycles finds it (``get_output_node('CYCLES')``:
an output targeting Cycles, else one targeting All), links are followed through reroutes (and muted
nodes' pass-through), and the shader node feeding Surface is mapped. Everything that cannot be
represented is reported in ``warnings`` (a list of strings), never silently dropped.
"""

from __future__ import annotations

import math

import numpy as np

import bpy

from .node_links import follow
from .node_values import Builder, constant_value, reads
from .tracer_link import tracer

Material = tracer.Material

DEFAULT_GREY = (0.8, 0.8, 0.8)     # Blender/Cycles' surface for objects without a material
SMOOTH_ROUGHNESS = 0.2             # roughness at which mirror reflection/refraction fades out
MIN_IOR = 1e-3                     # Blender's IOR sockets reach 0; below 1 is a bubble (less dense than air)


def default_material(name: str = "default grey") -> Material:
    return Material(name=name, color=list(DEFAULT_GREY), kd=1.0, ks=0.0, roughness=0.5,
                    shininess=shininess_from_roughness(0.5))


def shininess_from_roughness(roughness: float) -> float:
    """Phong exponent whose lobe matches GGX of alpha = roughness^2 (Walter et al.: n = 2/alpha^2 - 2)."""
    alpha = max(roughness * roughness, 1e-3)
    return float(min(max(2.0 / (alpha * alpha) - 2.0, 1.0), 1.0e4))


def mirror_weight(roughness: float) -> float:
    """1 for a perfect mirror, falling linearly to 0 at SMOOTH_ROUGHNESS: Whitted's kr for a lobe."""
    return float(min(max(1.0 - roughness / SMOOTH_ROUGHNESS, 0.0), 1.0))


# ---- node-graph helpers ---------------------------------------------------------------------------

OUTPUT_NODES = {"material": "ShaderNodeOutputMaterial", "world": "ShaderNodeOutputWorld",
                "light": "ShaderNodeOutputLight"}


def surface_node(output) -> tuple:
    """The node feeding an output node's Surface and the group nodes it is in ((None, ()) without an
    output or a link)."""
    if output is None:
        return None, ()
    node, _, groups = follow(output.inputs.get("Surface"))
    return node, groups


def output_node(node_tree, kind: str = "material"):
    """The active output node for this engine (Cycles' rules), or None."""
    try:
        node = node_tree.get_output_node("CYCLES")
    except (AttributeError, TypeError):
        node = None
    if node is not None:
        return node
    idname = OUTPUT_NODES[kind]
    outputs = [n for n in node_tree.nodes if n.bl_idname == idname]
    active = [n for n in outputs if getattr(n, "is_active_output", False)]
    return (active or outputs or [None])[0]


class _Reader:
    """Reads the input values of one node (inside the group nodes ``groups``): a linked input takes the
    value of the nodes that feed it where that is a constant (node_values), else its default with a
    warning; the node's Base Color (BASE_COLOR_INPUTS) is read per sphere (base_color_source)."""

    def __init__(self, node, where: str, warnings: list[str], groups: tuple = ()):
        self.node, self.where, self.warnings, self.groups = node, where, warnings, groups

    def socket(self, *names):
        for name in names:
            socket = self.node.inputs.get(name)
            if socket is not None:
                return socket
        return None

    def value(self, *names, default=None):
        socket = self.socket(*names)
        if socket is None:
            return default
        value = socket.default_value
        if socket.is_linked:
            expression = Builder(self.where, self.warnings).value(socket, self.groups)
            fixed = constant_value(expression)
            if fixed is not None:
                value = fixed.tolist() if hasattr(value, "__len__") else float(fixed[0])
            elif BASE_COLOR_INPUTS.get(self.node.bl_idname) != socket.name:
                sources = ", ".join(sorted({read.describe() for read in reads(expression)}))
                self.warnings.append(f"{self.where}: input '{socket.name}' of '{self.node.name}' is read per "
                                     f"sphere ({sources}), which only a Base Color is; its default value is used")
        if hasattr(value, "__len__"):
            return [float(v) for v in value]
        return float(value)

    def color(self, *names, default=(0.8, 0.8, 0.8)):
        value = self.value(*names, default=list(default))
        return [max(float(v), 0.0) for v in value[:3]]


# ---- shader nodes ---------------------------------------------------------------------------------

def _principled(node, name: str, warnings: list[str], groups=()) -> Material:
    r = _Reader(node, f"material {name!r}", warnings, groups)
    base = r.color("Base Color")
    metallic = min(max(r.value("Metallic", default=0.0), 0.0), 1.0)
    roughness = min(max(r.value("Roughness", default=0.5), 0.0), 1.0)
    ior = max(r.value("IOR", default=1.5), MIN_IOR)
    transmission = min(max(r.value("Transmission Weight", "Transmission", default=0.0), 0.0), 1.0)
    level = max(r.value("Specular IOR Level", "Specular", default=0.5), 0.0)
    tint = r.color("Specular Tint", default=(1.0, 1.0, 1.0))
    emission_color = r.color("Emission Color", "Emission", default=(0.0, 0.0, 0.0))
    emission_strength = max(r.value("Emission Strength", default=1.0), 0.0)
    emission = [c * emission_strength for c in emission_color]
    checks = [("Alpha", 1.0, "alpha < 1 (transparency) is not modelled: rendered opaque"),
              ("Coat Weight", 0.0, "coat is not modelled"),
              ("Sheen Weight", 0.0, "sheen is not modelled"),
              ("Subsurface Weight", 0.0, "subsurface scattering is not modelled: rendered as diffuse"),
              ("Anisotropic", 0.0, "anisotropy is not modelled"),
              ("Thin Film Thickness", 0.0, "thin film is not modelled")]
    for socket_name, neutral, message in checks:
        socket = r.socket(socket_name)
        if socket is None:
            continue
        value = r.value(socket_name)
        if abs(value - neutral) > 1e-6:
            warnings.append(f"material {name!r}: {message} ({socket_name} = {value:g})")
    if 0.0 < metallic < 1.0:
        warnings.append(f"material {name!r}: metallic {metallic:g} is neither 0 nor 1; "
                        f"approximated as {'a metal' if metallic >= 0.5 else 'a dielectric'} "
                        f"with diffuse weight {(1 - metallic) * (1 - transmission):g}")
    if transmission > 0 and roughness > SMOOTH_ROUGHNESS:
        warnings.append(f"material {name!r}: rough transmission (roughness {roughness:g}) is rendered "
                        f"as clear refraction")
    kd = (1.0 - metallic) * (1.0 - transmission)
    smooth = mirror_weight(roughness)
    if metallic >= 0.5:
        return Material(name=name, color=base, kd=kd, ks=1.0, specular_color=base, roughness=roughness,
                        shininess=shininess_from_roughness(roughness), kr=smooth, kt=0.0, ior=ior,
                        fresnel="conductor", emission=emission)
    kt = transmission * (1.0 - metallic)
    ks = 2.0 * level  # Specular IOR Level 0.5 leaves the IOR's Fresnel as it is
    fresnel_ior = ior
    if kt == 0.0 and level > 0.0:
        # As Cycles does: the level scales F0 = ((ior - 1)/(ior + 1))^2 by 2 * level and the Fresnel is
        # that of the IOR giving this F0, so grazing reflection still reaches 1 (ks * F would stop at ks).
        # An opaque surface uses its IOR for nothing else. (Glass keeps its IOR for refraction: ks = 2s.)
        f0 = min(((ior - 1.0) / (ior + 1.0)) ** 2 * ks, 0.999)
        fresnel_ior = (1.0 + math.sqrt(f0)) / (1.0 - math.sqrt(f0))
        ks = 1.0
    # Refraction cannot be blurred: transmissive surfaces always refract (and reflect) sharply.
    kr = ks * max(smooth, 1.0 if kt > 0 else 0.0)
    return Material(name=name, color=base, kd=kd, ks=ks, specular_color=tint, roughness=roughness,
                    shininess=shininess_from_roughness(roughness), kr=kr, kt=kt, ior=fresnel_ior,
                    fresnel="dielectric", emission=emission)


def _diffuse(node, name, warnings, groups=()):
    r = _Reader(node, f"material {name!r}", warnings, groups)
    return Material(name=name, color=r.color("Color"), kd=1.0, ks=0.0, roughness=0.5,
                    shininess=shininess_from_roughness(0.5))


def _glossy(node, name, warnings, groups=()):
    r = _Reader(node, f"material {name!r}", warnings, groups)
    color = r.color("Color")
    roughness = min(max(r.value("Roughness", default=0.5), 0.0), 1.0)
    return Material(name=name, color=color, kd=0.0, ks=1.0, specular_color=color, roughness=roughness,
                    shininess=shininess_from_roughness(roughness), kr=mirror_weight(roughness),
                    fresnel="none")


def _glass(node, name, warnings, groups=()):
    r = _Reader(node, f"material {name!r}", warnings, groups)
    color = r.color("Color", default=(1.0, 1.0, 1.0))
    roughness = min(max(r.value("Roughness", default=0.0), 0.0), 1.0)
    if roughness > SMOOTH_ROUGHNESS:
        warnings.append(f"material {name!r}: rough glass (roughness {roughness:g}) is rendered as clear glass")
    ior = max(r.value("IOR", default=1.5), MIN_IOR)
    return Material(name=name, color=color, kd=0.0, ks=1.0, specular_color=[1.0, 1.0, 1.0],
                    roughness=roughness, shininess=shininess_from_roughness(roughness), kr=1.0, kt=1.0,
                    ior=ior, fresnel="dielectric")


def _emission(node, name, warnings, groups=()):
    r = _Reader(node, f"material {name!r}", warnings, groups)
    color = r.color("Color", default=(1.0, 1.0, 1.0))
    strength = max(r.value("Strength", default=1.0), 0.0)
    return Material(name=name, color=[0.0, 0.0, 0.0], kd=0.0, ks=0.0, emission=[c * strength for c in color])


def _transparent(node, name, warnings, groups=()):
    warnings.append(f"material {name!r}: Transparent BSDF is not modelled; rendered as clear glass of IOR 1")
    r = _Reader(node, f"material {name!r}", warnings, groups)
    return Material(name=name, color=r.color("Color", default=(1, 1, 1)), kd=0.0, ks=0.0, kt=1.0,
                    ior=1.0001, fresnel="dielectric")


def _blend(a: Material, b: Material, t: float, name: str) -> Material:
    def lerp(x, y):
        return [(1 - t) * u + t * v for u, v in zip(x, y)]

    def mix(x, y):
        return (1 - t) * x + t * y

    primary = a if t < 0.5 else b
    return Material(name=name, color=lerp(a.color, b.color), ka=mix(a.ka, b.ka), kd=mix(a.kd, b.kd),
                    ks=mix(a.ks, b.ks), specular_color=lerp(a.specular_color, b.specular_color),
                    shininess=mix(a.shininess, b.shininess), roughness=mix(a.roughness, b.roughness),
                    kr=mix(a.kr, b.kr), kt=mix(a.kt, b.kt), ior=primary.ior, fresnel=primary.fresnel,
                    emission=lerp(a.emission, b.emission))


_NODES = {
    "ShaderNodeBsdfPrincipled": _principled,
    "ShaderNodeBsdfDiffuse": _diffuse,
    "ShaderNodeBsdfGlossy": _glossy,
    "ShaderNodeBsdfAnisotropic": _glossy,
    "ShaderNodeBsdfGlass": _glass,
    "ShaderNodeBsdfRefraction": _glass,
    "ShaderNodeEmission": _emission,
    "ShaderNodeBsdfTransparent": _transparent,
}


def _shader(node, name: str, warnings: list[str], depth: int = 0, groups: tuple = ()) -> Material:
    if node is None:
        return Material(name=name, color=[0.0, 0.0, 0.0], kd=0.0, ks=0.0)  # nothing connected: black
    if depth > 16:
        warnings.append(f"material {name!r}: shader nodes nested too deep; default grey used")
        return default_material(name)
    mapper = _NODES.get(node.bl_idname)
    if mapper is not None:
        return mapper(node, name, warnings, groups)
    if node.bl_idname in ("ShaderNodeMixShader", "ShaderNodeAddShader"):
        first, _, first_groups = follow(node.inputs[1], groups)
        second, _, second_groups = follow(node.inputs[2], groups)
        a = _shader(first, name, warnings, depth + 1, first_groups)
        b = _shader(second, name, warnings, depth + 1, second_groups)
        if node.bl_idname == "ShaderNodeAddShader":
            warnings.append(f"material {name!r}: Add Shader approximated as an even mix of its inputs")
            t = 0.5
        else:
            factor = node.inputs[0]
            if factor.is_linked:
                warnings.append(f"material {name!r}: Mix Shader factor is linked; its default "
                                f"{factor.default_value:g} is used")
            t = min(max(float(factor.default_value), 0.0), 1.0)
            if 0.0 < t < 1.0:
                warnings.append(f"material {name!r}: Mix Shader (factor {t:g}) approximated by blending "
                                f"the coefficients of its two shaders")
        if node.bl_idname == "ShaderNodeMixShader" and t in (0.0, 1.0):
            return a if t == 0.0 else b
        return _blend(a, b, t, name)
    warnings.append(f"material {name!r}: shader node '{node.name}' ({node.bl_idname}) is not supported; "
                    f"Blender's default grey used")
    return default_material(name)


def _viewport(material) -> Material:
    color = [float(c) for c in material.diffuse_color[:3]]
    metallic = float(material.metallic)
    roughness = float(material.roughness)
    smooth = mirror_weight(roughness)
    if metallic >= 0.5:
        return Material(name=material.name, color=color, kd=0.0, ks=1.0, specular_color=color,
                        roughness=roughness, shininess=shininess_from_roughness(roughness), kr=smooth,
                        fresnel="conductor")
    ks = 2.0 * float(material.specular_intensity)
    return Material(name=material.name, color=color, kd=1.0 - metallic, ks=ks, roughness=roughness,
                    shininess=shininess_from_roughness(roughness), kr=ks * smooth, fresnel="dielectric",
                    ior=1.5)


# From these versions on, a material's or world's (5.0) and a light's (5.1) node tree always renders it:
# their use_nodes is deprecated.
NODES_ALWAYS_USED = {"material": (5, 0, 0), "world": (5, 0, 0), "light": (5, 1, 0)}


def uses_nodes(datablock) -> bool:
    """Whether a material's, world's or light's node tree is what renders it."""
    if getattr(datablock, "node_tree", None) is None:
        return False
    kind = "light" if isinstance(datablock, bpy.types.Light) else \
        "world" if isinstance(datablock, bpy.types.World) else "material"
    if bpy.app.version >= NODES_ALWAYS_USED[kind]:
        return True
    return bool(datablock.use_nodes)


def convert_material(material, warnings: list[str]) -> Material:
    """One Blender material (or None) -> one tracer material (colours as float64 arrays)."""
    result = _convert(material, warnings)
    for attribute in ("color", "specular_color", "emission"):
        setattr(result, attribute, np.asarray(getattr(result, attribute), dtype=np.float64))
    result.pass_index = int(material.pass_index) if material is not None else 0
    return result


# The shader nodes whose colour input a per-sphere colour replaces (the tracer's C).
BASE_COLOR_INPUTS = {"ShaderNodeBsdfPrincipled": "Base Color", "ShaderNodeBsdfDiffuse": "Color"}


def base_color_source(material, warnings: list[str]):
    """The expression (node_values) of each sphere's base colour for ``material`` where it reads per
    sphere, or None: the material's colour. A metal's Base Color is its specular colour, which stays per
    material. (Its warnings are those the material's conversion gives, and are not repeated.)"""
    if material is None or not uses_nodes(material):
        return None
    node, groups = surface_node(output_node(material.node_tree, "material"))
    if node is None or node.bl_idname not in BASE_COLOR_INPUTS:
        return None
    expression = Builder(f"material {material.name!r}", []).value(node.inputs[BASE_COLOR_INPUTS[node.bl_idname]],
                                                                  groups)
    if not reads(expression):
        return None
    metallic = node.inputs.get("Metallic")
    if metallic is not None and metallic.default_value >= 0.5:
        sources = ", ".join(sorted({read.describe() for read in reads(expression)}))
        warnings.append(f"material {material.name!r}: a metal's Base Color from {sources} is not "
                        f"modelled per sphere; its default value is used")
        return None
    return expression


def _convert(material, warnings: list[str]) -> Material:
    if material is None:
        return default_material()
    name = material.name
    if not uses_nodes(material):
        return _viewport(material)
    output = output_node(material.node_tree, "material")
    if output is None:
        warnings.append(f"material {name!r}: no active Material Output node; viewport display colour used")
        return _viewport(material)
    node, groups = surface_node(output)
    if node is None:
        warnings.append(f"material {name!r}: nothing connected to the Material Output's Surface; rendered black")
    result = _shader(node, name, warnings, groups=groups)
    result.name = name
    return result
