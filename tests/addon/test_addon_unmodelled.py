"""Blender settings the tracer does not model are named in a warning (never silently ignored), and a
scene that uses none of them gets none of these warnings."""

import bpy

import blender_util as bu
from addon import export


def warnings_of(scene) -> list[str]:
    return export.export_scene(bpy.context.evaluated_depsgraph_get()).warnings


def test_the_committed_scene_uses_nothing_unmodelled():
    scene = bu.open_blend("whitted")
    assert not [w for w in warnings_of(scene) if any(word in w for word in
                                                     ("linking", "motion blur", "pass"))]


def test_light_linking_is_named():
    scene = bu.open_blend("whitted")
    scene.objects["Sphere.05 yellow"].light_linking.receiver_collection = bpy.data.collections.new("receivers")
    (warning,) = [w for w in warnings_of(scene) if "light linking" in w]
    assert "Sphere.05 yellow" in warning and "1 (" in warning


def test_motion_blur_and_passes_are_named():
    scene = bu.open_blend("whitted")
    scene.render.use_motion_blur = True
    scene.view_layers[0].use_pass_vector = scene.view_layers[0].use_pass_uv = True
    scene.view_layers[0].use_pass_z = True   # rendered: not named
    text = "\n".join(warnings_of(scene))
    assert "motion blur is not modelled" in text
    assert "these passes are not rendered and stay empty: Vector, UV" in text
