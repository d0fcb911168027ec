"""Per-sphere base colours from Blender: a Base Color fed by an Attribute node (a point cloud's point
attribute) or by Object Info's Color; against Cycles, per colour group, within 1% per channel."""

import numpy as np

import bpy

import blender_util as bu
from addon import export

GROUP_COLORS = np.random.default_rng(23).uniform(0.1, 1.0, size=(4, 3))   # linear RGB, one per group
TOLERANCE = 0.01
GROUP_SPACING = 2.65   # the groups' columns: each in its quarter of the image


def attribute_material(name="by attribute", attribute="Color", attribute_type="GEOMETRY", output="Color"):
    """A Principled BSDF (no specular layer: Lambert in both renderers) whose Base Color is an Attribute
    node's output."""
    material, shader, _ = bu.node_material(name, "ShaderNodeBsdfPrincipled")
    shader.inputs["Specular IOR Level"].default_value = 0.0
    shader.inputs["Base Color"].default_value = (0.2, 0.3, 0.4, 1.0)
    node = material.node_tree.nodes.new("ShaderNodeAttribute")
    node.attribute_name, node.attribute_type = attribute, attribute_type
    material.node_tree.links.new(node.outputs[output], shader.inputs["Base Color"])
    return material


def colored_cloud(scene, material, attribute="Color", per_group=6, step=0.6):
    """A geometry-nodes point cloud (Mesh Line, Mesh to Points, Store Named Attribute: works on every
    version): GROUP_COLORS[k] on the points of column k, spheres of radius 0.3, ``step`` apart."""
    holder = bpy.data.objects.new("Cloud", bpy.data.meshes.new("Cloud"))
    scene.collection.objects.link(holder)
    tree, _, output = bu.add_node_tree(holder, "Colored points")
    join = tree.nodes.new("GeometryNodeJoinGeometry")
    for k, color in enumerate(GROUP_COLORS):
        line = tree.nodes.new("GeometryNodeMeshLine")
        line.inputs["Count"].default_value = per_group
        line.inputs["Start Location"].default_value = (GROUP_SPACING * (k - 1.5), 0.0, -1.5)
        line.inputs["Offset"].default_value = (0.0, 0.0, step)
        points = tree.nodes.new("GeometryNodeMeshToPoints")
        points.inputs["Radius"].default_value = 0.3
        store = tree.nodes.new("GeometryNodeStoreNamedAttribute")
        store.data_type, store.domain = "FLOAT_COLOR", "POINT"
        store.inputs["Name"].default_value = attribute
        value = next(s for s in store.inputs if s.name == "Value" and s.type == "RGBA")
        value.default_value = (*color, 1.0)
        tree.links.new(line.outputs["Mesh"], points.inputs["Mesh"])
        tree.links.new(points.outputs["Points"], store.inputs["Geometry"])
        tree.links.new(store.outputs["Geometry"], join.inputs["Geometry"])
    set_material = tree.nodes.new("GeometryNodeSetMaterial")
    set_material.inputs["Material"].default_value = material
    tree.links.new(join.outputs["Geometry"], set_material.inputs["Geometry"])
    tree.links.new(set_material.outputs["Geometry"], output.inputs["Geometry"])
    return holder


def sun_scene():
    scene = bu.empty_scene()
    bu.set_resolution(scene, 64, 48)
    bu.black_world(scene)
    bu.add_camera(scene, (0.0, -12.0, 0.0), (0.0, 0.0, 0.0), lens=40)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    scene.collection.objects.link(sun)
    bu.look_at(sun, (-0.4, 1.0, -0.6))
    return scene


def exported():
    return export.export_scene(bpy.context.evaluated_depsgraph_get())


def test_point_colors_are_exported_per_point():
    scene = sun_scene()
    colored_cloud(scene, attribute_material())
    result = exported()
    spheres = result.scene.spheres
    assert not [w for w in result.warnings if "Base Color" in w], result.warnings
    groups = np.round(spheres.centers[:, 0] / GROUP_SPACING + 1.5).astype(int)
    np.testing.assert_allclose(spheres.color, GROUP_COLORS[groups], rtol=1e-6)


def test_a_missing_attribute_warns_and_keeps_the_default():
    scene = sun_scene()
    colored_cloud(scene, attribute_material(attribute="Col"), attribute="Color")
    result = exported()
    assert result.scene.spheres.color is None
    np.testing.assert_allclose(result.scene.materials[0].color, (0.2, 0.3, 0.4), rtol=1e-6)
    assert any("attribute 'Col'" in w and "not found" in w for w in result.warnings), result.warnings


def test_object_info_color_is_the_objects_color_and_random_is_named():
    scene = sun_scene()
    material, shader, _ = bu.node_material("by object", "ShaderNodeBsdfPrincipled")
    info = material.node_tree.nodes.new("ShaderNodeObjectInfo")
    material.node_tree.links.new(info.outputs["Color"], shader.inputs["Base Color"])
    for k, color in enumerate(GROUP_COLORS[:2]):
        bu.add_sphere(scene, (2.0 * k, 0.0, 0.0), 0.5, material, f"Ball{k}").color = (*color, 1.0)
    np.testing.assert_allclose(exported().scene.spheres.color, GROUP_COLORS[:2], rtol=1e-6)
    material.node_tree.links.new(info.outputs["Random"], shader.inputs["Base Color"])
    result = exported()
    assert result.scene.spheres.color is None
    assert any("'Base Color'" in w and "linked" in w for w in result.warnings), result.warnings


def test_point_colors_match_cycles_per_group():
    """Per colour group (a column of the image), each channel's mean within 1% of Cycles'."""
    scene = sun_scene()
    colored_cloud(scene, attribute_material())
    bu.use_cycles_whitted(scene, max_depth=1, samples=64)
    cycles = bu.render(scene)
    scene.render.engine = "WHITTED_GL"
    scene.whitted_gl.samples = 16
    ours = bu.render(scene)
    columns = np.array_split(np.arange(64), 4)
    for k, cols in enumerate(columns):
        c, o = cycles[:, cols, :3].mean(axis=(0, 1)), ours[:, cols, :3].mean(axis=(0, 1))
        assert c.min() > 0.005, (k, c)
        np.testing.assert_allclose(o / c, 1.0, atol=TOLERANCE, err_msg=f"group {k}: ours {o}, Cycles {c}")
        # Cycles shows the group's colour (lit in proportion to it), not the Base Color's default.
        np.testing.assert_allclose(c / c.sum(), GROUP_COLORS[k] / GROUP_COLORS[k].sum(), atol=1e-3)
