"""Geometry-nodes instances read in bulk (addon/export/instances.py) give exactly the spheres, materials,
warnings and left-out objects that reading them one instance at a time gives: several instanced meshes,
random rotations and scales, a shape that is not a sphere and a non-uniform scale among them."""

import numpy as np
import pytest

import bpy

import blender_util as bu
from addon import export
from addon.export import reader

POINTS = 200
BULK_API = hasattr(bpy.types, "GeometrySet")   # Blender 4.3 on; 4.2 reads instances one by one


def instanced(tree, points, mesh_node, material, scale=None):
    """Instance on Points of ``mesh_node``'s mesh with ``material``, rotated at random."""
    nodes, links = tree.nodes, tree.links
    set_material = nodes.new("GeometryNodeSetMaterial")
    set_material.inputs["Material"].default_value = material
    links.new(mesh_node.outputs["Mesh"], set_material.inputs["Geometry"])
    instance = nodes.new("GeometryNodeInstanceOnPoints")
    links.new(points, instance.inputs["Points"])
    links.new(set_material.outputs["Geometry"], instance.inputs["Instance"])
    rotation = nodes.new("FunctionNodeRandomValue")
    rotation.data_type = "FLOAT_VECTOR"
    rotation.inputs["Max"].default_value = (3.0, 3.0, 3.0)
    links.new(rotation.outputs["Value"], instance.inputs["Rotation"])
    if scale is None:   # a uniform random scale
        scale = nodes.new("FunctionNodeRandomValue")   # FLOAT: its sockets of that type (their order varies)
        floats = {socket.name: socket for socket in scale.inputs if socket.type == "VALUE"}
        floats["Min"].default_value, floats["Max"].default_value = 0.5, 2.0
        links.new(next(socket for socket in scale.outputs if socket.type == "VALUE"), instance.inputs["Scale"])
    else:
        instance.inputs["Scale"].default_value = scale
    return instance


def instancing_scene(color_attribute: bool = False):
    """POINTS points, each instancing two sphere meshes (radii 0.05 and 0.08, two materials), a cube and a
    sphere stretched along z; with ``color_attribute`` the first material takes its colour from an
    Instancer attribute."""
    scene = bu.empty_scene()
    bu.add_camera(scene, (0.0, -6.0, 0.0), (0.0, 0.0, 0.0))
    holder = bpy.data.objects.new("Instancer", bpy.data.meshes.new("Instancer points"))
    holder.data.vertices.add(POINTS)
    holder.data.vertices.foreach_set("co", np.random.default_rng(3).uniform(-1, 1, 3 * POINTS).astype(np.float32))
    scene.collection.objects.link(holder)
    tree, group_input, output = bu.add_node_tree(holder, "Instances")
    first, second = bu.diffuse_material("first", (0.8, 0.2, 0.2)), bu.diffuse_material("second", (0.2, 0.8, 0.2))
    if color_attribute:   # the instances' "tint": their positions
        attribute = first.node_tree.nodes.new("ShaderNodeAttribute")
        attribute.attribute_type, attribute.attribute_name = "INSTANCER", "tint"
        diffuse = first.node_tree.nodes["Diffuse BSDF"]
        first.node_tree.links.new(attribute.outputs["Color"], diffuse.inputs["Color"])
    meshes = []
    for radius in (0.05, 0.08, 0.06):
        sphere = tree.nodes.new("GeometryNodeMeshUVSphere")
        sphere.inputs["Radius"].default_value = radius
        meshes.append(sphere)
    cube = tree.nodes.new("GeometryNodeMeshCube")
    points = group_input.outputs["Geometry"]
    join = tree.nodes.new("GeometryNodeJoinGeometry")
    for mesh, material, scale in ((meshes[0], first, None), (meshes[1], second, None), (cube, second, None),
                                  (meshes[2], first, (1.0, 1.0, 2.0))):
        tree.links.new(instanced(tree, points, mesh, material, scale).outputs["Instances"], join.inputs[0])
    tint = tree.nodes.new("GeometryNodeStoreNamedAttribute")
    tint.data_type, tint.domain = "FLOAT_VECTOR", "INSTANCE"
    tint.inputs["Name"].default_value = "tint"
    tree.links.new(join.outputs["Geometry"], tint.inputs["Geometry"])
    tree.links.new(tree.nodes.new("GeometryNodeInputPosition").outputs["Position"],
                   next(socket for socket in tint.inputs if socket.type == "VECTOR"))
    tree.links.new(tint.outputs["Geometry"], output.inputs["Geometry"])
    return scene


def exported(monkeypatch, bulk: bool):
    """The export of the open scene, reading instances in bulk or one by one; and how many instances were
    read one by one."""
    one_by_one = []
    add_instance = reader.SceneReader.add_instance
    monkeypatch.setattr(reader.SceneReader, "add_instance",
                        lambda self, instance: one_by_one.append(1) or add_instance(self, instance))
    if not bulk:
        monkeypatch.setattr(reader, "geometry_instances", lambda obj: None)
    result = export.export_scene(bpy.context.evaluated_depsgraph_get())
    monkeypatch.undo()
    return result, len(one_by_one)


def sorted_spheres(result) -> np.ndarray:
    spheres = result.scene.spheres
    names = np.array([result.scene.materials[m].name for m in spheres.materials])
    rows = np.column_stack([spheres.centers, spheres.radii])
    order = np.lexsort(rows.T[::-1])
    return rows[order], names[order]


def test_instances_read_in_bulk_equal_those_read_one_by_one(monkeypatch):
    instancing_scene()
    bulk, bulk_visits = exported(monkeypatch, bulk=True)
    single, single_visits = exported(monkeypatch, bulk=False)
    assert single_visits >= 4 * POINTS
    assert bulk_visits == (2 if BULK_API else single_visits)   # the instancer itself and the camera
    assert len(bulk.scene.spheres) == len(single.scene.spheres) == 2 * POINTS
    (bulk_rows, bulk_names), (single_rows, single_names) = sorted_spheres(bulk), sorted_spheres(single)
    np.testing.assert_array_equal(bulk_rows, single_rows)
    np.testing.assert_array_equal(bulk_names, single_names)
    assert sorted(set(bulk_names)) == ["first", "second"]
    assert bulk.left_out_reasons == single.left_out_reasons
    assert "not a sphere" in bulk.left_out_reasons["Instancer"] or "non-uniform" in bulk.left_out_reasons["Instancer"]
    assert bulk.warnings == single.warnings


@pytest.mark.skipif(not BULK_API, reason="instances are read in bulk from Blender 4.3's GeometrySet")
@pytest.mark.parametrize("extra", [1, -1])
def test_instances_not_listed_as_their_geometry_holds_them_are_read_again_one_by_one(monkeypatch, extra):
    """The depsgraph's run of an instancer's instances is passed over unseen; where it is longer or shorter
    than the geometry's instances (here the geometry read is made one instance longer or shorter), the
    check at its end or after it finds out and the whole scene is read one by one."""
    instancing_scene()
    single, single_visits = exported(monkeypatch, bulk=False)
    geometry_instances = reader.geometry_instances

    def miscounted(obj):
        found = geometry_instances(obj)
        rows = np.arange(len(found.references) + extra) % len(found.references)
        return found._replace(matrices=found.matrices[rows], references=found.references[rows])

    monkeypatch.setattr(reader, "geometry_instances", miscounted)
    again, visits = exported(monkeypatch, bulk=True)
    assert visits > single_visits   # what came before the run, then everything one by one
    np.testing.assert_array_equal(sorted_spheres(again)[0], sorted_spheres(single)[0])
    assert again.left_out_reasons == single.left_out_reasons

@pytest.mark.skipif(not BULK_API, reason="instance attributes are read from Blender 4.3's GeometrySet")
def test_an_instancer_attribute_gives_each_instance_its_own_base_color(monkeypatch):
    """An Attribute node (Instancer) reads the instances' own attribute, here their positions: each sphere of
    that material gets max(0, its centre); the other material's spheres keep its colour, and the instances
    read one by one, whose attributes Python cannot see, are warned about."""
    instancing_scene(color_attribute=True)
    bulk, _ = exported(monkeypatch, bulk=True)
    spheres, materials = bulk.scene.spheres, bulk.scene.materials
    first = np.array([materials[m].name == "first" for m in spheres.materials])
    assert first.sum() == POINTS and spheres.color is not None
    np.testing.assert_allclose(spheres.color[first], np.maximum(spheres.centers[first], 0.0), atol=1e-6)
    np.testing.assert_allclose(spheres.color[~first], np.tile([0.2, 0.8, 0.2], ((~first).sum(), 1)), atol=1e-6)
    assert not any("Instancer attribute" in warning for warning in bulk.warnings)
    single, _ = exported(monkeypatch, bulk=False)
    assert any("Instancer attribute" in warning for warning in single.warnings)
