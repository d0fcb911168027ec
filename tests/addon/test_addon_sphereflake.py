"""The BVH serves the add-on: blend_scenes/sphereflake.blend (tracer.sphereflake(4) as 7,381 geometry-nodes
instances of one sphere mesh) through bpy.ops.render.render. The export finds every instance as one
analytic sphere (the tracer's own sphereflake geometry), the engine's stats say the BVH rendered it, and
the image equals the tracer's direct render of the exported scene. No time is asserted."""

import numpy as np

import bpy

import blender_util as bu
from addon import renderers
from tracer.sphereflake import sphereflake

SPHERES = 7381


def small_flake(size=64, samples=1):
    scene = bu.open_blend("sphereflake")
    bu.set_resolution(scene, size, size)
    scene.whitted_gl.samples = samples
    return scene


def test_the_blend_holds_one_instanced_sphere_mesh_not_7381_objects():
    bu.open_blend("sphereflake")
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    assert len(meshes) == 1 and meshes[0].modifiers[0].type == "NODES"
    assert len(meshes[0].data.vertices) == SPHERES      # the points the sphere is instanced on


def test_sphereflake_blend_renders_7381_spheres_with_the_bvh_equal_to_the_direct_render():
    scene = small_flake()
    image, exported, stats = bu.render_recorded(scene)
    assert len(exported.scene.spheres) == SPHERES
    assert exported.warnings == [] and exported.left_out == []
    assert len(exported.scene.materials) == 1
    assert stats["spheres"] == SPHERES and stats["accel"] == "bvh" and stats["bvh_nodes"] > 0
    assert not stats["cancelled"]

    # The exported geometry is the tracer's own sphereflake(4): each exported sphere's nearest generated
    # sphere is within float32 rounding, radius included, and every generated sphere is matched once.
    flake, _ = sphereflake(4)
    got = np.column_stack([exported.scene.spheres.centers, exported.scene.spheres.radii])
    want = np.column_stack([flake.spheres.centers, flake.spheres.radii])
    nearest, distance = [], []
    for chunk in np.array_split(got, 64):
        d = np.linalg.norm(chunk[:, None, :] - want[None, :, :], axis=2)
        nearest.append(d.argmin(axis=1))
        distance.append(d.min(axis=1))
    assert float(np.concatenate(distance).max()) < 1e-6
    assert len(np.unique(np.concatenate(nearest))) == SPHERES

    with renderers.final_renderer() as renderer:
        reference = renderer.render(exported.scene, exported.settings)
    assert reference.stats["accel"] == "bvh"
    assert image.shape == (64, 64, 4)
    np.testing.assert_allclose(image[..., :3], reference.image[..., :3], atol=1e-6)
    # Not a blank frame: the flake covers the middle, the background the corners.
    background = exported.scene.world.background
    assert float(np.abs(image[32, 32, :3] - background).max()) > 0.05
    np.testing.assert_allclose(image[0, 0, :3], background, atol=1e-5)
    assert 0.2 < float(reference.image[..., 3].mean()) < 0.9          # coverage of the flake

