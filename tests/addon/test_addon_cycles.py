"""Per light type: a diffuse scene lit by one light is as bright with this engine as in Cycles
(direct light only, no denoising), mean brightness within 2%.

The geometry is finely tessellated, smooth-shaded spheres so that Cycles' polygons and the tracer's
analytic spheres agree (a coarse ground sphere sags by tenths of a unit and changes light falloff)."""

import math

import numpy as np
import pytest

import bpy

import blender_util as bu

CYCLES_SAMPLES = 256
TOLERANCE = 0.02
RATIOS = {}   # measured ours / Cycles, printed at the end (-s) and in the docs


def lit_scene(kind, shape=None, scale=None):
    scene = bu.empty_scene()
    bu.set_resolution(scene, 64, 48)
    bu.black_world(scene)
    material = bu.diffuse_material(color=(0.8, 0.7, 0.6))
    for center, radius, name, segments in (((0, 0, 0), 2.0, "Big", 128), ((1.0, -2.2, 1.6), 0.4, "Small", 64)):
        obj = bu.add_sphere(scene, center, radius, material, name, segments, segments // 2)
        for polygon in obj.data.polygons:
            polygon.use_smooth = True
    bu.add_camera(scene, (0, -8, 3), (0, 0, 0), lens=40)
    light = bpy.data.lights.new("Light", kind)
    obj = bpy.data.objects.new("Light", light)
    scene.collection.objects.link(obj)
    obj.visible_camera = False
    light.color = (1.0, 0.9, 0.8)
    if kind == "POINT":
        obj.location = (2, -4, 4)
        light.energy, light.shadow_soft_size = 500.0, 0.1
    elif kind == "SPOT":
        obj.location = (1, -4, 5)
        bu.look_at(obj, (0, 0, 0))
        light.energy, light.shadow_soft_size = 1500.0, 0.1
        light.spot_size, light.spot_blend = math.radians(30), 0.3
    elif kind == "SUN":
        obj.location = (0, 0, 5)
        bu.look_at(obj, (-0.3, 0.6, 4))
        light.energy, light.angle = 3.0, math.radians(4)
    else:
        obj.location = (2, -4, 4)
        bu.look_at(obj, (0, 0, 0))
        light.energy, light.shape, light.size, light.size_y = 400.0, shape, 1.5, 0.7
        if scale:
            obj.scale = scale
    return scene


@pytest.mark.parametrize("kind,shape,scale", [
    ("POINT", None, None), ("SPOT", None, None), ("SUN", None, None),
    ("AREA", "SQUARE", None), ("AREA", "RECTANGLE", None), ("AREA", "DISK", None), ("AREA", "ELLIPSE", None),
    ("AREA", "RECTANGLE", (0.5, 2.0, 1.0)),
])
def test_brightness_matches_cycles(kind, shape, scale):
    scene = lit_scene(kind, shape, scale)
    bu.use_cycles_whitted(scene, max_depth=1, samples=CYCLES_SAMPLES)
    cycles = bu.render(scene)
    scene.render.engine = "WHITTED_GL"
    scene.whitted_gl.samples = 16
    scene.whitted_gl.shadow_samples = 16
    ours = bu.render(scene)
    reference = float(cycles[..., :3].mean())
    assert reference > 0.02, "the Cycles reference is (nearly) black: the test scene is broken"
    ratio = float(ours[..., :3].mean()) / reference
    RATIOS[f"{kind.lower()}{'-' + shape.lower() if shape else ''}{' scaled' if scale else ''}"] = ratio
    print(f"{kind} {shape or ''}: ours / Cycles = {ratio:.4f}")
    assert abs(ratio - 1.0) < TOLERANCE
    # Not only the mean: the lit and shadowed parts agree too (a coarse per-quadrant check).
    h, w = cycles.shape[:2]
    for y in (slice(0, h // 2), slice(h // 2, h)):
        for x in (slice(0, w // 2), slice(w // 2, w)):
            c, o = cycles[y, x, :3].mean(), ours[y, x, :3].mean()
            if c > 0.05:
                assert abs(o / c - 1.0) < 0.06, (kind, shape, o, c)


def test_a_wide_sun_is_as_bright_as_in_cycles():
    """A sun of 60 degrees: its radiance is uniform over its disk, so a surface facing it gets the light's
    strength (sampling the disk's tangent plane without weights gave 0.93 of Cycles)."""
    scene = lit_scene("SUN")
    bpy.data.lights["Light"].angle = math.radians(60)
    bu.use_cycles_whitted(scene, max_depth=1, samples=CYCLES_SAMPLES)
    cycles = bu.render(scene)
    scene.render.engine = "WHITTED_GL"
    scene.whitted_gl.samples = 16
    scene.whitted_gl.shadow_samples = 16
    ratio = float(bu.render(scene)[..., :3].mean()) / float(cycles[..., :3].mean())
    RATIOS["sun 60°"] = ratio
    assert abs(ratio - 1.0) < TOLERANCE / 4, ratio


def test_a_light_node_emission_of_other_color_and_strength_matches_cycles():
    """An unlinked Emission on the Light Output scales the light's colour by its colour x strength, in
    Cycles and here; per channel, so that a wrong colour cannot hide in a right mean."""
    scene = lit_scene("POINT")
    light = bpy.data.lights["Light"]
    emission = bu.light_emission_node(light)
    emission.inputs["Color"].default_value = (0.4, 0.9, 1.0, 1.0)
    emission.inputs["Strength"].default_value = 2.5
    bu.use_cycles_whitted(scene, max_depth=1, samples=CYCLES_SAMPLES)
    cycles = bu.render(scene)
    scene.render.engine = "WHITTED_GL"
    scene.whitted_gl.samples = 16
    ours = bu.render(scene)
    ratios = ours[..., :3].mean(axis=(0, 1)) / cycles[..., :3].mean(axis=(0, 1))
    np.testing.assert_allclose(ratios, 1.0, atol=TOLERANCE)
