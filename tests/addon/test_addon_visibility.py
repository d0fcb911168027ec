"""Blender's object Ray Visibility, Holdout, a light's Cast Shadow and the camera's clip range reach the
tracer's scene model (tests/tracer/test_visibility.py holds the tracer to its float64 reference), and
render as Cycles renders them."""

import numpy as np

import bpy

import blender_util as bu
from addon import export
from tracer import VISIBILITY_BITS, VISIBLE_TO_ALL


def exported():
    return export.export_scene(bpy.context.evaluated_depsgraph_get())


def sphere_index(spheres, obj) -> int:
    return int(np.argmin(np.linalg.norm(spheres.centers - np.array(obj.matrix_world.translation), axis=1)))


def test_ray_visibility_and_holdout_are_exported():
    scene = bu.open_blend("whitted")
    red, blue = scene.objects["Sphere.03 red"], scene.objects["Sphere.04 blue"]
    red.visible_camera = red.visible_glossy = False
    blue.visible_shadow = blue.visible_transmission = False
    blue.is_holdout = True
    result = exported()
    spheres = result.scene.spheres
    i_red, i_blue = sphere_index(spheres, red), sphere_index(spheres, blue)
    assert spheres.visibility_bits()[i_red] == VISIBLE_TO_ALL - VISIBILITY_BITS["camera"] - VISIBILITY_BITS["reflection"]
    assert spheres.visibility_bits()[i_blue] == VISIBLE_TO_ALL - VISIBILITY_BITS["shadow"] - VISIBILITY_BITS["transmission"]
    assert spheres.holdouts().tolist() == [i == i_blue for i in range(len(spheres))]
    others = [i for i in range(len(spheres)) if i not in (i_red, i_blue)]
    assert (spheres.visibility_bits()[others] == VISIBLE_TO_ALL).all()
    assert not [w for w in result.warnings if "visib" in w or "holdout" in w]


def test_instances_are_hidden_where_their_instancer_is():
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -8, 0), (0, 0, 0))
    source = bpy.data.collections.new("Source")
    ball = bu.add_sphere(scene, (0, 0, 0), 1.0, name="Ball")
    scene.collection.objects.unlink(ball)
    source.objects.link(ball)
    instancer = bpy.data.objects.new("Instancer", None)
    instancer.instance_type, instancer.instance_collection = "COLLECTION", source
    instancer.visible_camera = False
    scene.collection.objects.link(instancer)
    (visibility,) = exported().scene.spheres.visibility_bits()
    assert visibility == VISIBLE_TO_ALL - VISIBILITY_BITS["camera"]


def test_cast_shadow_off_is_exported():
    scene = bu.open_blend("whitted")
    scene.objects["Key"].data.use_shadow = False
    assert sorted(light.cast_shadow for light in exported().scene.lights) == [False, True]


def test_the_clip_range_clips_only_where_it_cuts_a_sphere():
    """A clipping camera costs every camera ray a little: the default range (0.1 m to 5 km) cuts
    nothing and exports none; a clip end at 9 m cuts the far spheres, and is exported."""
    scene = bu.open_blend("whitted")
    camera = exported().scene.camera
    assert (camera.clip_start, camera.clip_end) == (0.0, None)
    scene.camera.data.clip_end = 9.0
    camera = exported().scene.camera
    assert (camera.clip_start, camera.clip_end) == (np.float32(0.1), 9.0)


def test_holdout_and_hidden_objects_render_as_in_cycles():
    """Film Transparent: the holdout's pixels are transparent in both engines, and a sphere hidden from
    the camera leaves the same hole."""
    scene = bu.open_blend("whitted")
    bu.set_resolution(scene, 80, 60)
    scene.render.film_transparent = True
    scene.objects["Sphere.04 blue"].is_holdout = True
    scene.objects["Sphere.03 red"].visible_camera = False
    ours = bu.render(scene)
    bu.use_cycles_whitted(scene, max_depth=4, samples=16)
    cycles = bu.render(scene)
    # Alpha differs only on edges: Cycles' spheres are polygons, and the sample positions differ.
    differs = np.abs(ours[..., 3] - cycles[..., 3]) > 0.5
    assert differs.mean() < 0.02
    assert (ours[..., 3] < 0.5).sum() > 0.1 * ours[..., 3].size   # the sky, the hole and the red one's place
