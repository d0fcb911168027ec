"""Base colours through node graphs (addon/node_values.py): groups, reroutes, Mix, Math, Menu Switch, Ambient
Occlusion, Object attributes; each exported value exact, and against Cycles per colour group within 1%."""

import numpy as np
import pytest

import bpy

import blender_util as bu
from test_addon_colors import GROUP_COLORS, GROUP_SPACING, attribute_material, colored_cloud, exported, sun_scene

TINT = np.array([0.9, 0.4, 0.6])
MEAN = GROUP_COLORS.mean(axis=1)   # an Attribute node's Fac for a colour


def graph_material(build, name="graph"):
    """attribute_material's Principled BSDF, its Base Color fed by ``build(tree, attribute) -> socket``."""
    material = attribute_material(name)
    tree = material.node_tree
    attribute = next(node for node in tree.nodes if node.bl_idname == "ShaderNodeAttribute")
    shader = next(node for node in tree.nodes if node.bl_idname == "ShaderNodeBsdfPrincipled")
    tree.links.new(build(tree, attribute), shader.inputs["Base Color"])
    return material


def mix(tree, data_type, blend="MIX", factor=0.5):
    node = tree.nodes.new("ShaderNodeMix")
    node.data_type, node.blend_type = data_type, blend
    node.inputs[0].default_value = factor   # Factor_Float
    return node


def socket(node, identifier):
    return next(s for s in node.inputs if s.identifier == identifier)


def tint_group(tree, attribute):
    """A node group: Group Input's Color through a reroute into a Mix (Multiply, factor 0.75) by TINT."""
    group = bpy.data.node_groups.new("Tint", "ShaderNodeTree")
    group.interface.new_socket("Color", in_out="INPUT", socket_type="NodeSocketColor")
    group.interface.new_socket("Color", in_out="OUTPUT", socket_type="NodeSocketColor")
    inside, outside = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    reroute, blend = group.nodes.new("NodeReroute"), mix(group, "RGBA", "MULTIPLY", 0.75)
    socket(blend, "B_Color").default_value = (*TINT, 1.0)
    group.links.new(inside.outputs[0], reroute.inputs[0])
    group.links.new(reroute.outputs[0], socket(blend, "A_Color"))
    group.links.new(blend.outputs[2], outside.inputs[0])   # Result_Color
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    tree.links.new(attribute.outputs["Color"], node.inputs[0])
    return node.outputs[0]


def math_chain(tree, attribute):
    """Fac ^ 2, then x 0.5 + 0.1 (Multiply Add): a grey."""
    power, fused = tree.nodes.new("ShaderNodeMath"), tree.nodes.new("ShaderNodeMath")
    power.operation, fused.operation = "POWER", "MULTIPLY_ADD"
    power.inputs[1].default_value, fused.inputs[1].default_value, fused.inputs[2].default_value = 2.0, 0.5, 0.1
    tree.links.new(attribute.outputs["Fac"], power.inputs[0])
    tree.links.new(power.outputs[0], fused.inputs[0])
    return fused.outputs[0]


def float_mix_by_fac(tree, attribute):
    """A float Mix from 0.2 to 0.9 by the Fac: a grey."""
    node = mix(tree, "FLOAT")
    socket(node, "A_Float").default_value, socket(node, "B_Float").default_value = 0.2, 0.9
    tree.links.new(attribute.outputs["Fac"], node.inputs[0])
    return node.outputs[0]


def object_tint(tree, attribute):
    """An Object attribute: the cloud's custom property "tint"."""
    attribute.attribute_type, attribute.attribute_name = "OBJECT", '["tint"]'
    return attribute.outputs["Color"]


GRAPHS = {  # the graph, and each group's exported colour
    "group, reroute, Mix Multiply": (tint_group, GROUP_COLORS * (0.25 + 0.75 * TINT)),
    "Math Power, Multiply Add": (math_chain, np.repeat((MEAN ** 2 * 0.5 + 0.1)[:, None], 3, axis=1)),
    "float Mix by a per-sphere factor": (float_mix_by_fac, np.repeat((0.2 + 0.7 * MEAN)[:, None], 3, axis=1)),
    "Object attribute": (object_tint, np.tile(TINT, (4, 1))),
}


def graph_cloud(scene, build):
    cloud = colored_cloud(scene, graph_material(build))
    cloud["tint"] = list(TINT)
    return cloud


def groups_of(spheres):
    return np.round(spheres.centers[:, 0] / GROUP_SPACING + 1.5).astype(int)


@pytest.mark.parametrize("graph", list(GRAPHS))
def test_graphs_export_exact_colors(graph):
    build, expected = GRAPHS[graph]
    graph_cloud(sun_scene(), build)
    result = exported()
    assert not [w for w in result.warnings if "Base Color" in w or "default" in w], result.warnings
    np.testing.assert_allclose(result.scene.spheres.color, expected[groups_of(result.scene.spheres)], rtol=1e-6)


@pytest.mark.parametrize("graph", ["group, reroute, Mix Multiply", "Math Power, Multiply Add", "Object attribute"])
def test_graphs_match_cycles_per_group(graph):
    """As test_addon_colors' per-group test: each channel's mean within 1% of Cycles'."""
    if graph == "Object attribute" and bpy.app.version < (4, 5, 0):
        pytest.skip("Cycles before 4.5 renders a geometry-nodes point cloud's Object attribute black (measured "
                    "on 4.2.23, a custom property and the property path 'color' alike)")
    scene = sun_scene()
    graph_cloud(scene, GRAPHS[graph][0])
    bu.use_cycles_whitted(scene, max_depth=1, samples=64)
    cycles = bu.render(scene)
    scene.render.engine = "WHITTED_GL"
    scene.whitted_gl.samples = 16
    ours = bu.render(scene)
    for k, cols in enumerate(np.array_split(np.arange(64), 4)):
        c, o = cycles[:, cols, :3].mean(axis=(0, 1)), ours[:, cols, :3].mean(axis=(0, 1))
        np.testing.assert_allclose(o / c, 1.0, atol=0.01, err_msg=f"group {k}: ours {o}, Cycles {c}")


def test_menu_switch_takes_the_selected_item():
    if bpy.app.version < (5, 0, 0):
        pytest.skip("shader trees take a Menu Switch from Blender 5.0 on")

    def build(tree, attribute):
        node = tree.nodes.new("GeometryNodeMenuSwitch")
        node.data_type = "RGBA"
        node.inputs[1].default_value = (1.0, 0.0, 0.0, 1.0)
        tree.links.new(attribute.outputs["Color"], node.inputs[2])
        node.inputs[0].default_value = node.inputs[2].name
        return node.outputs[0]

    colored_cloud(sun_scene(), graph_material(build))
    spheres = exported().scene.spheres
    np.testing.assert_allclose(spheres.color, GROUP_COLORS[groups_of(spheres)], rtol=1e-6)


def test_ambient_occlusion_is_taken_as_one_and_named():
    """MN's "Color AO": colour x AO^0.5 (a Mix Multiply by black at factor 1 - AO^0.5): the colour itself."""
    def build(tree, attribute):
        occlusion, power, minus = (tree.nodes.new(kind) for kind in
                                   ("ShaderNodeAmbientOcclusion", "ShaderNodeMath", "ShaderNodeMath"))
        power.operation, minus.operation, minus.use_clamp = "POWER", "SUBTRACT", True
        power.inputs[1].default_value, minus.inputs[0].default_value = 0.5, 1.0
        blend = mix(tree, "RGBA", "MULTIPLY", 0.0)
        socket(blend, "B_Color").default_value = (0.0, 0.0, 0.0, 1.0)
        tree.links.new(attribute.outputs["Color"], occlusion.inputs["Color"])
        tree.links.new(occlusion.outputs["AO"], power.inputs[0])
        tree.links.new(power.outputs[0], minus.inputs[1])
        tree.links.new(minus.outputs[0], blend.inputs[0])
        tree.links.new(occlusion.outputs["Color"], socket(blend, "A_Color"))
        return blend.outputs[2]

    colored_cloud(sun_scene(), graph_material(build))
    result = exported()
    np.testing.assert_allclose(result.scene.spheres.color, GROUP_COLORS[groups_of(result.scene.spheres)], rtol=1e-6)
    assert any("'Ambient Occlusion' (Ambient Occlusion) is not modelled; its AO is taken as 1" in w
               for w in result.warnings), result.warnings


def test_a_constant_graph_is_the_materials_color():
    def build(tree, attribute):
        rgb, blend = tree.nodes.new("ShaderNodeRGB"), mix(tree, "RGBA", "MIX", 0.25)
        rgb.outputs[0].default_value = (*TINT, 1.0)
        socket(blend, "A_Color").default_value = (0.0, 0.0, 0.0, 1.0)
        tree.links.new(rgb.outputs[0], socket(blend, "B_Color"))
        return blend.outputs[2]

    colored_cloud(sun_scene(), graph_material(build))
    result = exported()
    assert result.scene.spheres.color is None and not result.warnings, result.warnings
    np.testing.assert_allclose(result.scene.materials[0].color, 0.25 * TINT, rtol=1e-6)


def test_what_is_not_followed_is_named_and_keeps_its_sockets_default():
    def build(tree, attribute):
        noise, blend = tree.nodes.new("ShaderNodeTexNoise"), mix(tree, "RGBA", "MIX", 0.5)
        socket(blend, "B_Color").default_value = (*TINT, 1.0)
        tree.links.new(attribute.outputs["Color"], socket(blend, "A_Color"))
        tree.links.new(noise.outputs["Color"], socket(blend, "B_Color"))
        return blend.outputs[2]

    colored_cloud(sun_scene(), graph_material(build))
    result = exported()
    np.testing.assert_allclose(result.scene.spheres.color,
                               (0.5 * GROUP_COLORS + 0.5 * TINT)[groups_of(result.scene.spheres)], rtol=1e-6)
    assert any("input 'B' of 'Mix' is linked to 'Noise Texture'" in w and "its default value is used" in w
               for w in result.warnings), result.warnings


def test_a_world_group_is_followed_to_its_background():
    """A world whose surface is a group node (as Molecular Nodes' MN_world_shader) with a Background inside,
    its colour a group input: the background and the light are colour x strength."""
    scene = sun_scene()
    scene.world.cycles_visibility.diffuse = True
    tree = scene.world.node_tree
    group = bpy.data.node_groups.new("World group", "ShaderNodeTree")
    group.interface.new_socket("Color", in_out="INPUT", socket_type="NodeSocketColor")
    group.interface.new_socket("Shader", in_out="OUTPUT", socket_type="NodeSocketShader")
    inside, outside, background = (group.nodes.new(kind) for kind in
                                   ("NodeGroupInput", "NodeGroupOutput", "ShaderNodeBackground"))
    background.inputs["Strength"].default_value = 1.5
    group.links.new(inside.outputs[0], background.inputs["Color"])
    group.links.new(background.outputs[0], outside.inputs[0])
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    node.inputs[0].default_value = (0.2, 0.3, 0.4, 1.0)
    output = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    tree.links.new(node.outputs[0], output.inputs["Surface"])
    result = exported()
    assert not result.warnings, result.warnings
    np.testing.assert_allclose(result.scene.world.background, 1.5 * np.array([0.2, 0.3, 0.4]), rtol=1e-6)
    np.testing.assert_allclose(result.scene.world.light, result.scene.world.background)
