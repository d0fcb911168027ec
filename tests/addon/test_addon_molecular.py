"""Molecular Nodes' colours (issue 27): an MN-like scene built here (its "MN Color" and "Color AO" groups,
its world through a group), and MN itself where the `molecularnodes` package is installed (it targets one
Blender release: 520.2.0 needs bpy 5.2). Per colour group (per element for MN) each sphere's mean colour
within 5% of Cycles'. The engine takes the Ambient Occlusion node as 1; Cycles' AO differs in crevices, so
the spheres here stand apart by more than the AO distance (0.5), where Cycles' AO is 1 too."""

from pathlib import Path

import numpy as np
import pytest

import bpy
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

import blender_util as bu
from test_addon_colors import GROUP_COLORS, GROUP_SPACING, colored_cloud, exported, sun_scene
from test_addon_node_colors import mix, socket

TOLERANCE = 0.05
SPACING = 1.5   # sphere centres apart in a column (columns 2.65), radius 0.3: gaps of 0.9 > the AO distance 0.5
TINY_MOLECULE = Path(__file__).resolve().parent / "data" / "four_atoms.sdf"


def shader_group(name, inputs, outputs):
    group = bpy.data.node_groups.new(name, "ShaderNodeTree")
    for socket_name, kind in inputs:
        group.interface.new_socket(socket_name, in_out="INPUT", socket_type=kind)
    for socket_name, kind in outputs:
        group.interface.new_socket(socket_name, in_out="OUTPUT", socket_type=kind)
    return group, group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")


def mn_color_group():
    """MN's "MN Color": Attribute Geometry "Color" or Attribute Instancer "Color", by Instancer is_instanced."""
    group, _, outside = shader_group("MN Color", [], [("Color", "NodeSocketColor")])
    points, instances, switch = (group.nodes.new("ShaderNodeAttribute") for _ in range(3))
    points.attribute_name, instances.attribute_name, switch.attribute_name = "Color", "Color", "is_instanced"
    points.attribute_type, instances.attribute_type, switch.attribute_type = "GEOMETRY", "INSTANCER", "INSTANCER"
    blend = mix(group, "RGBA")
    group.links.new(switch.outputs["Fac"], blend.inputs[0])
    group.links.new(points.outputs["Color"], socket(blend, "A_Color"))
    group.links.new(instances.outputs["Color"], socket(blend, "B_Color"))
    group.links.new(blend.outputs[2], outside.inputs[0])
    return group


def color_ao_group():
    """MN's "Color AO": colour x AO^0.5, as a Mix Multiply by black at factor clamp(1 - AO^0.5)."""
    group, inside, outside = shader_group("Color AO", [("Color", "NodeSocketColor")],
                                          [("Color", "NodeSocketColor")])
    occlusion, power, minus = (group.nodes.new(kind) for kind in
                               ("ShaderNodeAmbientOcclusion", "ShaderNodeMath", "ShaderNodeMath"))
    occlusion.inputs["Distance"].default_value, occlusion.only_local = 0.5, True
    power.operation, minus.operation, minus.use_clamp = "POWER", "SUBTRACT", True
    power.inputs[1].default_value, minus.inputs[0].default_value = 0.5, 1.0
    blend = mix(group, "RGBA", "MULTIPLY")
    socket(blend, "B_Color").default_value = (0.0, 0.0, 0.0, 1.0)
    group.links.new(inside.outputs[0], occlusion.inputs["Color"])
    group.links.new(occlusion.outputs["AO"], power.inputs[0])
    group.links.new(power.outputs[0], minus.inputs[1])
    group.links.new(minus.outputs[0], blend.inputs[0])
    group.links.new(inside.outputs[0], socket(blend, "A_Color"))
    group.links.new(blend.outputs[2], outside.inputs[0])
    return group


def mn_like_material():
    material, shader, _ = bu.node_material("MN like", "ShaderNodeBsdfPrincipled")
    shader.inputs["Specular IOR Level"].default_value = 0.0
    tree = material.node_tree
    color, ao = tree.nodes.new("ShaderNodeGroup"), tree.nodes.new("ShaderNodeGroup")
    color.node_tree, ao.node_tree = mn_color_group(), color_ao_group()
    tree.links.new(color.outputs[0], ao.inputs[0])
    tree.links.new(ao.outputs[0], shader.inputs["Base Color"])
    return material


def group_world(scene, grey=0.3):
    """A world whose surface is a group node with the Background inside (as MN's MN_world_shader)."""
    world = bu.black_world(scene)
    world.cycles_visibility.diffuse = True
    group, inside, outside = shader_group("World group", [("Color", "NodeSocketColor")],
                                          [("Shader", "NodeSocketShader")])
    background = group.nodes.new("ShaderNodeBackground")
    group.links.new(inside.outputs[0], background.inputs["Color"])
    group.links.new(background.outputs[0], outside.inputs[0])
    node = world.node_tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    node.inputs[0].default_value = (grey, grey, grey, 1.0)
    output = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    world.node_tree.links.new(node.outputs[0], output.inputs["Surface"])


def mn_like_scene():
    """Three isolated spheres per colour group in four columns: a geometry-nodes point cloud with "Color"
    and is_instanced (False: MN stores it on instances only) point attributes."""
    scene = sun_scene()
    scene.camera.data.lens = 45.0
    group_world(scene)
    cloud = colored_cloud(scene, mn_like_material(), per_group=3, step=SPACING)
    tree = cloud.modifiers[0].node_group
    set_material = next(node for node in tree.nodes if node.bl_idname == "GeometryNodeSetMaterial")
    store = tree.nodes.new("GeometryNodeStoreNamedAttribute")
    store.data_type, store.domain = "BOOLEAN", "POINT"
    store.inputs["Name"].default_value = "is_instanced"
    tree.links.new(set_material.inputs["Geometry"].links[0].from_socket, store.inputs["Geometry"])
    tree.links.new(store.outputs["Geometry"], set_material.inputs["Geometry"])
    groups = np.repeat(np.arange(4), 3)
    positions = np.stack([GROUP_SPACING * (groups - 1.5), np.zeros(12),
                          SPACING * np.tile(np.arange(3), 4) - 1.5], axis=1)
    return scene, positions, groups


def disc_means(image, scene, centers, radius_px=1.5):
    """Each sphere's mean RGB over the pixels within ``radius_px`` of its centre's projection."""
    height, width = image.shape[:2]
    ys, xs = np.mgrid[0:height, 0:width] + 0.5
    means = []
    for center in centers:
        u, v, _ = world_to_camera_view(scene, scene.camera, Vector(center))
        near = (xs - u * width) ** 2 + (ys - (1.0 - v) * height) ** 2 <= radius_px ** 2   # row 0 at the top
        means.append(image[near, :3].mean(axis=0))
    return np.array(means)


def cycles_and_ours(scene, cycles_samples=64, samples=16):
    bu.use_cycles_whitted(scene, max_depth=1, samples=cycles_samples)
    cycles = bu.render(scene)
    scene.render.engine = "WHITTED_GL"
    scene.whitted_gl.samples = samples
    scene.whitted_gl.shadow_samples = 16
    return cycles, bu.render(scene)


def assert_group_means_agree(cycles, ours, scene, centers, groups):
    c, o = disc_means(cycles, scene, centers), disc_means(ours, scene, centers)
    for group in np.unique(groups):
        mine, theirs = o[groups == group].mean(axis=0), c[groups == group].mean(axis=0)
        assert theirs.min() > 0.005, (group, theirs)
        np.testing.assert_allclose(mine / theirs, 1.0, atol=TOLERANCE, err_msg=f"{group}: ours {mine}, Cycles {theirs}")


def test_an_mn_like_scene_exports_each_groups_color_and_the_worlds_light():
    scene, _, groups = mn_like_scene()
    result = exported()
    order = np.argsort(result.scene.spheres.centers[:, 0] * 10 + result.scene.spheres.centers[:, 2], kind="stable")
    np.testing.assert_allclose(result.scene.spheres.color[order], GROUP_COLORS[groups], rtol=1e-6)
    np.testing.assert_allclose(result.scene.world.light, 0.3)
    assert any("'Ambient Occlusion'" in w for w in result.warnings), result.warnings


def test_an_mn_like_scene_matches_cycles_per_group():
    scene, positions, groups = mn_like_scene()
    bu.set_resolution(scene, 96, 72)
    cycles, ours = cycles_and_ours(scene)
    assert_group_means_agree(cycles, ours, scene, positions, groups)


def test_molecular_nodes_spheres_match_cycles_per_element():
    """MN itself (skipped without it): four atoms of four elements, 8 Å apart (gaps of 0.5 nm, past MN's AO
    distance), the spheres style as a point cloud: every atom where MN puts it, of MN's radius (its
    vdw_radii x 0.8), the same pixels covered as in Cycles, and each element's colour within 5% of Cycles'."""
    mn = pytest.importorskip("molecularnodes", reason="Molecular Nodes is not installed (molecularnodes "
                                                       "520.2.0 with bpy 5.2: see docs/blender.md)")
    bu.ensure_registered()
    canvas = mn.Canvas(engine="CYCLES", resolution=(96, 72))
    molecule = mn.Molecule.load(str(TINY_MOLECULE))
    molecule.add_style("spheres", sphere="Point")   # MN's point-cloud path, whatever the engine
    canvas.look_at(molecule, viewpoint="front", margin=0.1)
    scene = canvas.scene
    spheres = exported().scene.spheres
    mesh = molecule.object.data
    atoms = np.array([vertex.co for vertex in mesh.vertices])
    vdw = np.array([value.value for value in mesh.attributes["vdw_radii"].data])
    order = np.argsort(spheres.centers[:, 0])
    np.testing.assert_allclose(spheres.centers[order], atoms[np.argsort(atoms[:, 0])], atol=1e-6)
    np.testing.assert_allclose(spheres.radii[order], 0.8 * vdw[np.argsort(atoms[:, 0])], rtol=1e-5)
    cycles, ours = cycles_and_ours(scene, cycles_samples=256, samples=32)
    covered = [np.abs(image[..., :3] - image[0, 0, :3]).max(axis=-1) > 0.01 for image in (cycles, ours)]
    assert (covered[0] & covered[1]).sum() / (covered[0] | covered[1]).sum() > 0.9
    assert_group_means_agree(cycles, ours, scene, spheres.centers[order], np.arange(4))


def test_molecular_nodes_instanced_atoms_take_their_instance_colors():
    """MN's instance style (what it gives every engine but Cycles: ico spheres instanced per atom, coloured
    through the instances' Color and is_instanced attributes) exports the same spheres and colours as its
    point-cloud style, the instance attributes read in bulk (Blender 4.3 on), with no warning about them."""
    mn = pytest.importorskip("molecularnodes", reason="Molecular Nodes is not installed (molecularnodes "
                                                       "520.2.0 with bpy 5.2: see docs/blender.md)")
    styles = {}
    for sphere in ("Point", "Instance"):
        bu.empty_scene()   # one molecule at a time
        mn.Canvas(engine="CYCLES", resolution=(96, 72))
        molecule = mn.Molecule.load(str(TINY_MOLECULE))
        molecule.add_style("spheres", sphere=sphere)
        result = exported()
        order = np.argsort(result.scene.spheres.centers[:, 0])
        styles[sphere] = result, order
    (points, by_point), (instances, by_instance) = styles["Point"], styles["Instance"]
    assert not any("Instancer attribute" in warning for warning in instances.warnings), instances.warnings
    np.testing.assert_allclose(instances.scene.spheres.centers[by_instance], points.scene.spheres.centers[by_point],
                               atol=1e-5)
    np.testing.assert_allclose(instances.scene.spheres.color[by_instance], points.scene.spheres.color[by_point],
                               rtol=1e-5)
