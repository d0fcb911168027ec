"""A world that lights surfaces in Cycles (Ray Visibility: Diffuse) lights them here: random sphere scenes
under a uniform grey world against Cycles with no bounces (tests/bench/world.py builds and measures them),
and what the export makes of the world's settings."""

import numpy as np
import pytest

import bpy

import blender_util as bu
from addon import export
from tests.bench import world as world_bench

MEAN_TOLERANCE = 0.02
RMSE_LIMIT = 0.05


@pytest.mark.parametrize("name", list(world_bench.SCENES))
def test_world_light_matches_cycles(name):
    seed, glossy = world_bench.SCENES[name]
    scene = world_bench.world_scene(bpy, bu, seed, glossy)
    cycles = world_bench.render_cycles(bu, scene, samples=512)
    ours, _ = world_bench.render_ours(bu, scene, world_samples=16)
    measured = world_bench.errors(ours, cycles)
    print(f"{name}: {measured}")
    assert abs(measured["mean_ratio"] - 1.0) < MEAN_TOLERANCE
    assert measured["relative_rmse"] <= RMSE_LIMIT
    # Without the world's light the spheres are far darker: the comparison measures it.
    scene.world.cycles_visibility.diffuse = scene.world.cycles_visibility.glossy = False
    unlit, _ = world_bench.render_ours(bu, scene, world_samples=16)
    assert world_bench.errors(unlit, cycles)["mean_ratio"] < 0.9


def exported_world(scene):
    scene.render.engine = "WHITTED_GL"
    exported = export.export_scene(bpy.context.evaluated_depsgraph_get())
    return exported.scene.world, exported.warnings


def test_the_world_lights_only_with_diffuse_visibility():
    scene = world_bench.world_scene(bpy, bu, 1, False)
    bpy.context.window.scene = scene
    world, warnings = exported_world(scene)
    np.testing.assert_allclose(world.light, [world_bench.WORLD_GREY] * 3)
    np.testing.assert_allclose(world.background, world.light)
    assert not [w for w in warnings if "Ray Visibility" in w]
    scene.world.cycles_visibility.glossy = False
    world, warnings = exported_world(scene)
    assert np.all(world.light > 0)
    assert any("Ray Visibility Glossy off with Diffuse on is not modelled: it lights glossy reflections too" in w
               for w in warnings)
    scene.world.cycles_visibility.diffuse = False
    world, warnings = exported_world(scene)
    assert np.all(world.light == 0) and np.all(world.background > 0)
    assert not [w for w in warnings if "Ray Visibility" in w]
    scene.world.cycles_visibility.glossy = True   # the Whitted look, as the .blend scenes have it
    world, warnings = exported_world(scene)
    assert np.all(world.light == 0)
    assert not [w for w in warnings if "Ray Visibility" in w]


def test_a_world_through_a_light_path_or_a_texture():
    """Strength through Light Path's Is Camera Ray (the world seen by camera rays only) is followed: the
    background stays, the light is 0, without a warning; a texture is not followed: no light, and said."""
    scene = world_bench.world_scene(bpy, bu, 1, False)
    bpy.context.window.scene = scene
    tree = scene.world.node_tree
    (background,) = [node for node in tree.nodes if node.bl_idname == "ShaderNodeBackground"]
    light_path = tree.nodes.new("ShaderNodeLightPath")
    tree.links.new(light_path.outputs["Is Camera Ray"], background.inputs["Strength"])
    world, warnings = exported_world(scene)
    assert np.all(world.light == 0) and np.all(world.background > 0)
    assert not warnings, warnings
    texture = tree.nodes.new("ShaderNodeTexNoise")
    tree.links.new(texture.outputs["Color"], background.inputs["Color"])
    tree.links.new(light_path.outputs["Is Diffuse Ray"], background.inputs["Strength"])
    world, warnings = exported_world(scene)
    assert np.all(world.light == 0)
    assert any("linked input that is not followed (a texture); it lights no surface" in w for w in warnings)
    assert any("'Noise Texture'" in w for w in warnings), warnings