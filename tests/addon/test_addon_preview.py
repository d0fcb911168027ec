"""Previews (addon/preview.py): Blender's preview scene, rebuilt here as preview.blend lays it out (a
sphere on a 2 x 2 checkered floor plane, two area lights, a camera above), exported as a preview and
not. bpy renders no previews without a window; the real UI's Preview panel is make test-blender's."""

import math

import numpy as np
import pytest

import bpy

import blender_util as bu
from addon import engine, export, preview
from addon.tracer_link import tracer

SPHERE_CENTER, SPHERE_RADIUS = (0.0, 0.0, 0.14), 0.14
CAMERA = (0.92, 0.0, 0.72)


def checker_floor_material(hidden_from_camera: bool):
    """preview.blend's Floor (its icons' FloorHidden when hidden_from_camera: Alpha = 1 - Is Camera Ray)."""
    material, shader, _ = bu.node_material("FloorHidden" if hidden_from_camera else "Floor",
                                           "ShaderNodeBsdfPrincipled")
    tree = material.node_tree
    checker = tree.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Color1"].default_value = (0.13, 0.13, 0.13, 1.0)
    checker.inputs["Color2"].default_value = (0.03, 0.03, 0.03, 1.0)
    tree.links.new(checker.outputs["Color"], shader.inputs["Base Color"])
    if hidden_from_camera:
        path, invert = tree.nodes.new("ShaderNodeLightPath"), tree.nodes.new("ShaderNodeMath")
        invert.operation = "SUBTRACT"
        invert.inputs[0].default_value = 1.0
        tree.links.new(path.outputs["Is Camera Ray"], invert.inputs[1])
        tree.links.new(invert.outputs[0], shader.inputs["Alpha"])
    return material


def red():
    return bu.diffuse_material("red", (0.8, 0.1, 0.1))


def preview_scene(make_material, shape="sphere", hidden_floor=False):
    scene = bu.empty_scene()
    material = make_material()
    bu.set_resolution(scene, 96, 64)
    world = bu.black_world(scene)
    world.color = (0.03, 0.03, 0.03)
    for node in world.node_tree.nodes:
        if node.bl_idname == "ShaderNodeBackground":
            node.inputs["Color"].default_value = (0.03, 0.03, 0.03, 1.0)
    import bmesh
    if shape == "sphere":
        bu.add_sphere(scene, SPHERE_CENTER, SPHERE_RADIUS, material, "preview_sphere", 64, 32)
    else:
        bu.add_bmesh_object(scene, "preview_cube", lambda bm: bmesh.ops.create_cube(bm, size=0.2),
                            (0.0, 0.0, 0.1), material).rotation_euler = (0.0, 0.0, math.radians(30))
    bu.add_bmesh_object(scene, "Floor", lambda bm: bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=1.0),
                        material=checker_floor_material(hidden_floor))
    for name, location, energy in (("SquaredLight", (-1.1, -0.5, 0.5), 5.0), ("CircularLight", (0.9, -1.2, 1.0), 20.0)):
        light = bpy.data.lights.new(name, "AREA")
        light.energy, light.size = energy, 0.4
        obj = bpy.data.objects.new(name, light)
        obj.location = location
        scene.collection.objects.link(obj)
        bu.look_at(obj, SPHERE_CENTER)
    bu.add_camera(scene, CAMERA, SPHERE_CENTER, lens=60)
    return scene


def exported(preview_mode):
    return export.export_scene(bpy.context.evaluated_depsgraph_get(), preview=preview_mode)


def test_the_floor_is_a_tangent_sphere_in_previews_and_left_out_elsewhere():
    preview_scene(red)
    assert exported(False).left_out == ["Floor (mesh, 4 vertices, not a sphere)"]
    result = exported(True)
    assert result.left_out == []
    spheres = result.scene.spheres
    floor = int(np.argmax(spheres.radii))
    radius = spheres.radii[floor]
    assert radius == pytest.approx(preview.FLOOR_RADIUS_PER_SIZE * math.sqrt(2.0), rel=1e-9)
    np.testing.assert_allclose(spheres.centers[floor], (0.0, 0.0, -radius), atol=1e-9)   # tangent at (0, 0, 0)
    floor_material = result.scene.materials[spheres.materials[floor]]
    np.testing.assert_allclose(floor_material.color, (0.08, 0.08, 0.08), rtol=1e-6)   # the checker's mean
    assert spheres.visibility_bits()[floor] == tracer.VISIBLE_TO_ALL


def test_the_icon_floor_is_hidden_from_camera_rays():
    preview_scene(red, hidden_floor=True)
    spheres = exported(True).scene.spheres
    floor = int(np.argmax(spheres.radii))
    assert spheres.visibility_bits()[floor] == tracer.VISIBLE_TO_ALL - tracer.VISIBILITY_BITS["camera"]


def test_a_preview_shape_that_is_not_a_sphere_is_its_bounding_sphere():
    preview_scene(red, shape="cube")
    assert "preview_cube (mesh, 8 vertices, not a sphere)" in exported(False).left_out
    spheres = exported(True).scene.spheres
    cube = int(np.argmin(spheres.radii))
    half_diagonal = 0.1 * math.sqrt(2.0) * math.cos(math.radians(45 - 30))   # the rotated cube's box, in x
    assert spheres.radii[cube] == pytest.approx(half_diagonal, rel=1e-6)
    np.testing.assert_allclose(spheres.centers[cube], (0.0, 0.0, 0.1), atol=1e-6)


@pytest.mark.parametrize("kind", ["glass", "mirror"])
def test_glass_and_mirror_previews_show_the_sphere(kind):
    """What users saw before: over a uniform world the glass (and the mirror) preview is one flat box. With
    the floor to refract and reflect, the sphere stands out from the floor around it."""
    def shiny():
        material, shader, _ = bu.node_material(kind, "ShaderNodeBsdfGlass" if kind == "glass" else "ShaderNodeBsdfGlossy")
        shader.inputs["Roughness"].default_value = 0.0
        return material
    scene = preview_scene(shiny)
    scene.render.engine = "WHITTED_GL"
    depsgraph = bpy.context.evaluated_depsgraph_get()
    images = {}
    for mode in (False, True):
        image = np.full((64, 96, 3), np.nan, dtype=np.float32)   # poisoned: every pixel must be written

        def place(tile):
            x, y, width, height = tile.rect
            image[y:y + height, x:x + width] = tile.pixels[..., :3]
        engine.render_scene(depsgraph, progress=place, preview=mode)
        assert not np.isnan(image).any()
        images[mode] = image
    assert images[False].std() < 0.005            # before: a flat box (a faint highlight at most)
    assert images[True].std() > 0.02              # now: the sphere and the floor
