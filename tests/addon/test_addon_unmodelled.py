"""Blender settings the tracer does not model are named in a warning (never silently ignored), and a
scene that uses none of them gets none of these warnings."""

import bpy
import pytest

import blender_util as bu
from addon import export


def warnings_of(scene) -> list[str]:
    return export.export_scene(bpy.context.evaluated_depsgraph_get()).warnings


def test_the_committed_scene_uses_nothing_unmodelled():
    scene = bu.open_blend("whitted")
    assert not [w for w in warnings_of(scene) if any(word in w for word in
                                                     ("visibility", "holdout", "linking", "Cast Shadow",
                                                      "motion blur", "pass", "multiview", "clip"))]


@pytest.mark.parametrize("attribute, expected", [
    ("visible_camera", "hidden from camera rays"), ("visible_shadow", "hidden from shadow rays"),
    ("visible_glossy", "hidden from glossy rays"), ("visible_transmission", "hidden from transmission rays")])
def test_ray_visibility_switched_off_is_named(attribute, expected):
    scene = bu.open_blend("whitted")
    setattr(scene.objects["Sphere.03 red"], attribute, False)
    (warning,) = [w for w in warnings_of(scene) if expected in w]
    assert "Sphere.03 red" in warning and "1 (" in warning


def test_holdout_light_linking_and_cast_shadow_are_named():
    scene = bu.open_blend("whitted")
    scene.objects["Sphere.04 blue"].is_holdout = True
    scene.objects["Key"].data.use_shadow = False
    scene.objects["Sphere.05 yellow"].light_linking.receiver_collection = bpy.data.collections.new("receivers")
    text = "\n".join(warnings_of(scene))
    assert "holdout is not modelled" in text and "Sphere.04 blue" in text
    assert "Cast Shadow off" in text and "Key" in text
    assert "light linking" in text and "Sphere.05 yellow" in text


def test_motion_blur_passes_and_stereo_are_named():
    scene = bu.open_blend("whitted")
    scene.render.use_motion_blur = True
    scene.view_layers[0].use_pass_z = scene.view_layers[0].use_pass_normal = True
    scene.render.use_multiview = True
    text = "\n".join(warnings_of(scene))
    assert "motion blur is not modelled" in text
    assert "these passes stay empty: Z, Normal" in text
    assert "multiview is not modelled" in text


def test_a_clip_range_that_cuts_a_sphere_is_named():
    scene = bu.open_blend("whitted")
    scene.camera.data.clip_end = 9.0     # the far spheres reach past 9 m from the camera
    text = "\n".join(warnings_of(scene))
    assert "clip start/end (0.1 m / 9 m) are not modelled" in text
