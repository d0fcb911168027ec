"""Light node trees: Blender's default tree (an Emission, white at strength 1, on the Light Output; 5.1 gives
every light one) is the plain light, with no warning; an unlinked Emission of another colour or strength
scales the light's colour (its render against Cycles: test_addon_cycles.py); any other tree is warned about."""

import numpy as np
import pytest

import bpy

import blender_util as bu
from addon import export

LIGHT_TYPES = ("POINT", "SUN", "SPOT", "AREA")


def scene_of_default_lights():
    """A Principled sphere under one light of each type, every setting as Blender makes it."""
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -6, 1), (0, 0, 0))
    material, _, _ = bu.node_material("Principled", "ShaderNodeBsdfPrincipled")
    bu.add_sphere(scene, (0, 0, 0), 1.0, material)
    for i, kind in enumerate(LIGHT_TYPES):
        obj = bpy.data.objects.new(kind.title(), bpy.data.lights.new(kind.title(), kind))
        obj.location = (2.0 * i - 3.0, -3.0, 4.0)
        scene.collection.objects.link(obj)
    return scene


def exported():
    return export.export_scene(bpy.context.evaluated_depsgraph_get())


@pytest.mark.parametrize("with_tree", [False, True], ids=["as-made", "default-tree"])
def test_default_lights_export_without_a_warning(with_tree):
    scene_of_default_lights()
    if with_tree:
        for light in bpy.data.lights:
            bu.light_emission_node(light)
    if bpy.app.version >= (5, 1, 0):   # every light has its tree: this is the case the test exists for
        assert all(light.node_tree is not None for light in bpy.data.lights)
    result = exported()
    assert result.warnings == []
    assert sorted(light.type for light in result.scene.lights) == ["area", "point", "spot", "sun"]
    for light in result.scene.lights:
        np.testing.assert_array_equal(light.color, (1.0, 1.0, 1.0))


def test_an_unlinked_emission_scales_the_light_color():
    scene_of_default_lights()
    light = bpy.data.lights["Point"]
    light.color = (1.0, 0.5, 0.25)
    emission = bu.light_emission_node(light)
    emission.inputs["Color"].default_value = (0.5, 1.0, 0.8, 1.0)
    emission.inputs["Strength"].default_value = 3.0
    result = exported()
    (point,) = [l for l in result.scene.lights if l.type == "point"]
    np.testing.assert_allclose(point.color, np.array([1.0, 0.5, 0.25]) * [0.5, 1.0, 0.8] * 3.0, rtol=1e-6)
    assert point.strength == pytest.approx(light.energy / (4 * np.pi), rel=1e-6)
    assert result.warnings == []


@pytest.mark.parametrize("change", ["linked colour", "other shader", "nothing on the output"])
def test_other_light_trees_are_warned_about_and_use_the_plain_light(change):
    scene_of_default_lights()
    light = bpy.data.lights["Spot"]
    emission = bu.light_emission_node(light)
    tree = light.node_tree
    if change == "linked colour":
        blackbody = tree.nodes.new("ShaderNodeBlackbody")
        tree.links.new(blackbody.outputs[0], emission.inputs["Color"])
    elif change == "other shader":
        (output,) = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputLight"]
        tree.links.new(tree.nodes.new("ShaderNodeBsdfTransparent").outputs[0], output.inputs["Surface"])
    else:
        tree.nodes.remove(emission)
    result = exported()
    assert result.warnings == ["light 'Spot': light node trees other than one Emission node are not modelled; "
                               "colour and power used"]
    (spot,) = [l for l in result.scene.lights if l.type == "spot"]
    np.testing.assert_array_equal(spot.color, (1.0, 1.0, 1.0))
