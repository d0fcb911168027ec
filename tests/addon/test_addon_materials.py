"""Shader nodes -> tracer materials: every supported node, the fall-backs and their warnings."""

import numpy as np
import pytest

import bpy

from addon import materials
from blend_scenes import build


def node_material(kind, **inputs):
    material, shader, output = build.node_material(kind, kind)
    for name, value in inputs.items():
        shader.inputs[name.replace("_", " ")].default_value = value
    return material, shader, output


def convert(material):
    warnings = []
    return materials.convert_material(material, warnings), warnings


def test_principled_defaults_are_a_grey_dielectric():
    material, _, _ = node_material("ShaderNodeBsdfPrincipled")
    m, warnings = convert(material)
    assert m.fresnel == "dielectric" and m.kd == 1.0 and m.ks == pytest.approx(1.0) and m.kt == 0.0
    assert m.kr == 0.0          # roughness 0.5: no mirror reflection
    assert warnings == []


def test_clear_glass_and_mirror_metal():
    glass, _, _ = node_material("ShaderNodeBsdfPrincipled", Roughness=0.0, Transmission_Weight=1.0, IOR=1.33)
    m, _ = convert(glass)
    assert (m.kd, m.kr, m.kt, m.ior) == (0.0, 1.0, 1.0, pytest.approx(1.33))
    mirror, _, _ = node_material("ShaderNodeBsdfPrincipled", Roughness=0.0, Metallic=1.0,
                                 Base_Color=(0.9, 0.8, 0.7, 1.0))
    m, _ = convert(mirror)
    assert (m.kd, m.ks, m.kr, m.fresnel) == (0.0, 1.0, 1.0, "conductor")
    np.testing.assert_allclose(m.specular_color, (0.9, 0.8, 0.7), rtol=1e-6)


@pytest.mark.parametrize("kind", ["ShaderNodeBsdfPrincipled", "ShaderNodeBsdfGlass"])
def test_an_ior_below_one_is_a_bubble_not_clamped_to_one(kind):
    """IOR 0.75 (a bubble, which Cycles renders) was clamped to 1.0001 and rendered as IOR 1 bit for bit."""
    inputs = dict(Roughness=0.0, IOR=0.75) | ({"Transmission_Weight": 1.0} if kind.endswith("Principled") else {})
    material, _, _ = node_material(kind, **inputs)
    m, warnings = convert(material)
    assert m.kt == 1.0 and m.ior == pytest.approx(0.75) and warnings == []


def test_specular_level_and_tint():
    material, _, _ = node_material("ShaderNodeBsdfPrincipled", Specular_IOR_Level=0.25,
                                   Specular_Tint=(1.0, 0.5, 0.5, 1.0), Roughness=0.0)
    m, _ = convert(material)
    # Cycles' Specular IOR Level: F0 of the IOR (1.5: 0.04) times 2 * level, as the Fresnel of another IOR.
    assert m.ks == pytest.approx(1.0) and m.kr == pytest.approx(1.0)
    assert ((m.ior - 1) / (m.ior + 1)) ** 2 == pytest.approx(0.04 * 0.5, rel=1e-4)
    np.testing.assert_allclose(m.specular_color, (1.0, 0.5, 0.5), rtol=1e-6)
    material, _, _ = node_material("ShaderNodeBsdfPrincipled", Specular_IOR_Level=0.5, IOR=1.45)
    assert convert(material)[0].ior == pytest.approx(1.45) and convert(material)[0].ks == pytest.approx(1.0)
    material, _, _ = node_material("ShaderNodeBsdfPrincipled", Specular_IOR_Level=0.0)
    assert convert(material)[0].ks == 0.0


@pytest.mark.parametrize("socket,value,phrase", [
    ("Alpha", 0.5, "alpha"), ("Coat Weight", 0.3, "coat"), ("Sheen Weight", 0.5, "sheen"),
    ("Subsurface Weight", 0.5, "subsurface"), ("Metallic", 0.3, "metallic")])
def test_unrepresentable_principled_inputs_warn(socket, value, phrase):
    material, shader, _ = node_material("ShaderNodeBsdfPrincipled")
    shader.inputs[socket].default_value = value
    _, warnings = convert(material)
    assert any(phrase in w for w in warnings), warnings


def test_linked_input_uses_the_default_and_warns():
    material, shader, _ = node_material("ShaderNodeBsdfPrincipled", Base_Color=(0.2, 0.4, 0.6, 1.0))
    noise = material.node_tree.nodes.new("ShaderNodeTexNoise")
    material.node_tree.links.new(noise.outputs["Color"], shader.inputs["Base Color"])
    m, warnings = convert(material)
    np.testing.assert_allclose(m.color, (0.2, 0.4, 0.6), rtol=1e-6)
    assert any("Base Color" in w and "linked" in w for w in warnings)


def test_reroute_is_followed():
    material, shader, output = node_material("ShaderNodeBsdfDiffuse", Color=(0.1, 0.2, 0.3, 1.0))
    tree = material.node_tree
    reroute = tree.nodes.new("NodeReroute")
    tree.links.new(shader.outputs[0], reroute.inputs[0])
    tree.links.new(reroute.outputs[0], output.inputs["Surface"])
    m, warnings = convert(material)
    np.testing.assert_allclose(m.color, (0.1, 0.2, 0.3), rtol=1e-6)
    assert m.kd == 1.0 and warnings == []


def test_output_for_cycles_wins_over_an_eevee_one():
    material, shader, output = node_material("ShaderNodeBsdfDiffuse", Color=(0.1, 0.2, 0.3, 1.0))
    tree = material.node_tree
    output.target = "CYCLES"
    eevee = tree.nodes.new("ShaderNodeOutputMaterial")
    eevee.target = "EEVEE"
    emission = tree.nodes.new("ShaderNodeEmission")
    tree.links.new(emission.outputs[0], eevee.inputs["Surface"])
    m, _ = convert(material)
    assert m.kd == 1.0 and not np.any(m.emission)


@pytest.mark.parametrize("kind,check", [
    ("ShaderNodeBsdfDiffuse", lambda m: m.kd == 1.0 and m.ks == 0.0),
    ("ShaderNodeBsdfGlossy", lambda m: m.kd == 0.0 and m.ks == 1.0 and m.fresnel == "none"),
    ("ShaderNodeBsdfGlass", lambda m: m.kt == 1.0 and m.kr == 1.0 and m.kd == 0.0),
    ("ShaderNodeEmission", lambda m: m.kd == 0.0 and np.all(m.emission > 0)),
])
def test_simple_shader_nodes(kind, check):
    material, _, _ = node_material(kind)
    m, _ = convert(material)
    assert check(m)


def test_mix_shader_blends_and_warns():
    material, _, output = node_material("ShaderNodeMixShader", Fac=0.25)
    tree = material.node_tree
    mix = tree.nodes["Mix Shader"]
    diffuse = tree.nodes.new("ShaderNodeBsdfDiffuse")
    glossy = tree.nodes.new("ShaderNodeBsdfGlossy")
    tree.links.new(diffuse.outputs[0], mix.inputs[1])
    tree.links.new(glossy.outputs[0], mix.inputs[2])
    m, warnings = convert(material)
    assert m.kd == pytest.approx(0.75) and m.ks == pytest.approx(0.25)
    assert any("Mix Shader" in w for w in warnings)


def test_unsupported_node_falls_back_to_grey_with_a_warning():
    material, _, _ = node_material("ShaderNodeBsdfToon")
    m, warnings = convert(material)
    np.testing.assert_allclose(m.color, materials.DEFAULT_GREY)
    assert any("not supported" in w for w in warnings)


def test_no_material_is_blenders_default_grey():
    m, warnings = convert(None)
    np.testing.assert_allclose(m.color, (0.8, 0.8, 0.8))
    assert m.kd == 1.0 and m.ks == 0.0 and warnings == []


def test_no_output_uses_the_viewport_display_color():
    material, _, output = node_material("ShaderNodeBsdfDiffuse")
    material.node_tree.nodes.remove(output)
    material.diffuse_color = (0.3, 0.6, 0.9, 1.0)
    m, warnings = convert(material)
    np.testing.assert_allclose(m.color, (0.3, 0.6, 0.9), rtol=1e-6)
    assert any("viewport display colour" in w for w in warnings)
