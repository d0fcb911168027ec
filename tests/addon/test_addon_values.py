"""Values Blender accepts never fail the render: Spot Size at its 180° maximum, negative light power (a
negative light), area lights of size 0, objects, lights and cameras at scale 0. Each is modelled, left out as Cycles
renders it (nothing), or named in a warning or an error in Blender's terms: the object's name, degrees,
W, m."""

import math

import numpy as np
import pytest

import bpy

import blender_util as bu
from addon import engine, export
from addon.export.reader import SceneReader


def sphere_scene():
    scene = bu.empty_scene()
    bu.set_resolution(scene, 32, 24)
    scene.render.engine = "WHITTED_GL"
    bu.add_camera(scene, (0, -5, 0), (0, 0, 0))
    bu.add_sphere(scene, (0, 0, 0), 1.0, bu.diffuse_material())
    return scene


def add_light(scene, kind, name="Lamp", scale=(1, 1, 1), **settings):
    light = bpy.data.lights.new(name, kind)
    for attribute, value in settings.items():
        setattr(light, attribute, value)
    obj = bpy.data.objects.new(name, light)
    obj.location = (0, -2, 2)
    bu.look_at(obj, (0, 0, 0))
    obj.scale = scale
    scene.collection.objects.link(obj)
    return obj


def exported():
    return export.export_scene(bpy.context.evaluated_depsgraph_get())


def test_spot_size_at_the_slider_maximum_is_a_180_degree_cone():
    scene = sphere_scene()
    add_light(scene, "SPOT", spot_size=bpy.types.SpotLight.bl_rna.properties["spot_size"].hard_max, energy=500.0)
    (spot,) = exported().scene.lights          # float32 pi is 180.000005 degrees: clamped to 180
    assert spot.type == "spot" and spot.spot_angle_deg == 180.0
    image, _, _ = bu.render_recorded(scene)
    assert image[..., :3].mean() > 0.01


@pytest.mark.parametrize("kind,energy", [("POINT", -100.0), ("SPOT", -50.0), ("AREA", -10.0), ("SUN", -2.0)])
def test_a_negative_light_is_a_negative_light(kind, energy):
    scene = sphere_scene()
    add_light(scene, "POINT", name="Key", energy=1000.0)
    lit = bu.render(scene)
    add_light(scene, kind, name="Darkness", energy=energy)
    result = exported()
    assert sorted(light.strength < 0 for light in result.scene.lights) == [False, True]
    assert not [w for w in result.warnings if "Darkness" in w]
    darker = bu.render(scene)
    assert darker[..., :3].mean() < lit[..., :3].mean()


@pytest.mark.parametrize("shape,size,size_y,shown", [("SQUARE", 0.0, 1.0, "0 m × 0 m"),
                                                     ("RECTANGLE", 0.5, 0.0, "0.5 m × 0 m"),
                                                     ("DISK", 0.0, 0.0, "0 m × 0 m")])
def test_an_area_light_of_size_0_is_left_out_as_cycles_renders_it(shape, size, size_y, shown):
    scene = sphere_scene()
    add_light(scene, "AREA", name="Panel", shape=shape, size=size, size_y=size_y, energy=100.0)
    result = exported()
    assert result.scene.lights == []
    assert f"light 'Panel': an area light of size {shown} emits no light (as in Cycles); left out" in result.warnings


@pytest.mark.parametrize("kind,scale", [("SPOT", (0, 0, 0)), ("SPOT", (1, 0, 1)), ("SUN", (1, 1, 0)),
                                        ("AREA", (0, 0, 0)), ("AREA", (1, 1, 0))])
def test_a_light_at_scale_0_is_left_out_as_cycles_renders_it(kind, scale):
    scene = sphere_scene()
    add_light(scene, kind, name="Flat lamp", scale=scale, energy=100.0 if kind != "SUN" else 3.0)
    result = exported()
    assert result.scene.lights == []
    shown = ", ".join(f"{v:g}" for v in scale)
    assert (f"light 'Flat lamp': scale ({shown}) is 0 along an axis, so it emits no light (as in Cycles); "
            f"left out") in result.warnings


def test_a_point_light_at_scale_0_still_lights():
    scene = sphere_scene()
    add_light(scene, "POINT", scale=(0, 0, 0), energy=100.0)
    (point,) = exported().scene.lights
    np.testing.assert_allclose(point.position, (0, -2, 2), atol=1e-6)


@pytest.mark.parametrize("kind,scale,settings", [("AREA", (1, 1, 1), dict(size=0.0)),
                                                 ("AREA", (1, 1, 0), {}), ("SPOT", (0, 1, 1), {}),
                                                 ("SUN", (1, 1, 0), dict(energy=3.0))])
def test_cycles_renders_no_light_from_what_the_export_leaves_out(kind, scale, settings):
    """The lights left out above as Cycles renders them: the same scene in Cycles is black."""
    scene = sphere_scene()
    bu.black_world(scene)
    bu.use_cycles_whitted(scene, max_depth=1, samples=4)
    lamp = add_light(scene, kind, scale=scale, **{"energy": 100.0, **settings})
    assert bu.render(scene)[..., :3].max() == 0.0
    lamp.scale = (1, 1, 1)
    if kind == "AREA":
        lamp.data.size = 1.0
    assert bu.render(scene)[..., :3].max() > 0.0      # the same light, unflattened, lights the sphere


def test_a_sphere_at_scale_0_is_left_out_by_name():
    scene = sphere_scene()
    bu.add_sphere(scene, (2, 0, 0), 1.0, name="Vanished").scale = (0, 0, 0)
    result = exported()
    assert len(result.scene.spheres) == 1
    assert result.left_out == ["Vanished (sphere at scale 0)"]
    assert result.warnings == ["left out 1 object it cannot model (only spheres are rendered): "
                               "1 sphere at scale 0 (Vanished)"]


@pytest.mark.parametrize("scale", [(0, 0, 0), (1, 0, 1), (0, 1, 1)])
def test_a_camera_at_scale_0_is_an_error_naming_it(scale):
    scene = sphere_scene()
    scene.camera.name = "Shot cam"
    scene.camera.scale = scale
    shown = ", ".join(f"{v:g}" for v in scale)
    message = (f"cannot export the scene: camera 'Shot cam' cannot see: its world scale ({shown}) is 0 along an "
               f"axis, or its axes lie in one plane; give it a non-zero Scale (Object Properties > Transform)")
    with pytest.raises(engine.RenderFailed) as failure:
        engine.render_scene(bpy.context.evaluated_depsgraph_get())
    assert str(failure.value) == message
    with pytest.raises(RuntimeError, match="camera 'Shot cam' cannot see"):
        bpy.ops.render.render()
    bu.use_cycles_whitted(scene, max_depth=1, samples=1)
    assert bu.render(scene)[..., :3].max() == 0.0       # Cycles: a black frame, no lit sphere in it


def test_a_scaled_camera_still_sees():
    scene = sphere_scene()
    scene.camera.scale = (2, 3, 0.5)
    camera = exported().scene.camera
    np.testing.assert_allclose(camera.forward, (0, 1, 0), atol=1e-6)
    np.testing.assert_allclose(camera.up, (0, 0, 1), atol=1e-6)


def test_a_light_moved_to_scale_0_makes_the_viewport_collect_again():
    scene = sphere_scene()
    lamp = add_light(scene, "SPOT", energy=100.0)
    reader = SceneReader()
    reader.collect(bpy.context.evaluated_depsgraph_get())
    lamp.scale = (0, 0, 0)
    assert reader.move(bpy.context.evaluated_depsgraph_get(), ["Lamp"]) is False
    assert reader.lights[0].spot_angle_deg == pytest.approx(math.degrees(lamp.data.spot_size))   # unchanged
    lamp.scale = (1, 0, 1)               # a light left out is collected again once it moves
    reader = SceneReader()
    reader.collect(bpy.context.evaluated_depsgraph_get())
    lamp.location.x += 1.0
    assert reader.move(bpy.context.evaluated_depsgraph_get(), ["Lamp"]) is False


def test_a_scene_of_every_odd_value_renders_with_one_warning_each():
    scene = sphere_scene()
    add_light(scene, "SPOT", name="Wide", spot_size=math.pi, energy=200.0)
    add_light(scene, "POINT", name="Negative", energy=-100.0)
    add_light(scene, "AREA", name="Zero panel", size=0.0)
    add_light(scene, "SPOT", name="Flat spot", scale=(0, 0, 0))
    bu.add_sphere(scene, (2, 0, 0), 1.0, name="Vanished").scale = (0, 0, 0)
    image, result, stats = bu.render_recorded(scene)
    assert image[..., :3].mean() > 0.01 and not stats["cancelled"]
    assert [(light.type, light.strength < 0) for light in result.scene.lights] == [("spot", False), ("point", True)]
    assert not [warning for warning in result.warnings if "Negative" in warning]   # a negative light
    for name in ("Zero panel", "Flat spot", "Vanished"):
        assert sum(name in warning for warning in result.warnings) == 1, (name, result.warnings)
