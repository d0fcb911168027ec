"""Helpers for the add-on tests: a registered add-on, fresh scenes, renders read back as linear RGBA."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

import bpy
from mathutils import Vector

from blend_scenes.build import node_material

ROOT = Path(__file__).resolve().parents[2]
BLEND_SCENES = ROOT / "blend_scenes"


def ensure_registered() -> None:
    if not hasattr(bpy.types.Scene, "whitted_gl"):
        import addon
        addon.register()


def run_cli(*args):
    """``python -m addon ARGS`` in a fresh process, from the checkout."""
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "addon", *map(str, args)], cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True, timeout=300)


def ensure_unregistered() -> None:
    if hasattr(bpy.types.Scene, "whitted_gl"):
        import addon
        addon.unregister()


def open_blend(name: str):
    ensure_registered()
    bpy.ops.wm.open_mainfile(filepath=str(BLEND_SCENES / f"{name}.blend"))
    return bpy.context.scene


def empty_scene():
    ensure_registered()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def look_at(obj, target) -> None:
    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def add_camera(scene, position, target, lens=35.0):
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.location = position
    camera.data.lens = lens
    camera.data.clip_end = 5000.0
    scene.collection.objects.link(camera)
    look_at(camera, target)
    scene.camera = camera
    return camera


def add_sphere(scene, center, radius, material=None, name="Sphere", segments=32, rings=16):
    import bmesh
    return add_bmesh_object(scene, name, lambda bm: bmesh.ops.create_uvsphere(
        bm, u_segments=segments, v_segments=rings, radius=radius), center, material)


def diffuse_material(name="diffuse", color=(0.8, 0.8, 0.8)):
    material, shader, _ = node_material(name, "ShaderNodeBsdfDiffuse")
    shader.inputs["Color"].default_value = (*color, 1.0)
    shader.inputs["Roughness"].default_value = 0.0
    return material


def light_emission_node(light):
    """The Emission node of a light's node tree: Blender's default tree (5.1 gives every light one;
    before, use_nodes makes it)."""
    if bpy.app.version < (5, 1, 0):
        light.use_nodes = True
    (emission,) = [node for node in light.node_tree.nodes if node.bl_idname == "ShaderNodeEmission"]
    return emission


def black_world(scene):
    world = bpy.data.worlds.new("World")
    scene.world = world
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    for node in world.node_tree.nodes:
        if node.bl_idname == "ShaderNodeBackground":
            node.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    world.color = (0.0, 0.0, 0.0)
    world.cycles_visibility.diffuse = False
    return world


def set_resolution(scene, width, height):
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100


def use_cycles_whitted(scene, max_depth: int, samples: int | None = None) -> None:
    """Cycles with light paths matched to Whitted transport: no diffuse bounces, glossy and transmission
    bounces = max_depth - 1 (1: direct light only), caustics off, no denoising, CPU, fixed seed."""
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device = "CPU"
    if samples is not None:
        cycles.samples = samples
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = False
    cycles.diffuse_bounces = 0
    cycles.max_bounces = cycles.glossy_bounces = cycles.transmission_bounces = max_depth - 1
    cycles.transparent_max_bounces = 0
    cycles.volume_bounces = 0
    cycles.caustics_reflective = cycles.caustics_refractive = False
    cycles.seed = 1
    scene.render.threads_mode = "AUTO"


def render(scene) -> np.ndarray:
    """Render the scene with its engine through bpy.ops.render.render; the Combined pass as linear
    float RGBA, row 0 at the top."""
    bpy.ops.render.render()
    return read_render_result(scene)


def render_recorded(scene):
    """Render through bpy.ops.render.render with WHITTED_GL: the image as :func:`render` reads it, the
    render's Export and its stats."""
    from addon import engine
    with engine.recorded_renders() as renders:
        image = render(scene)
    ((exported, stats),) = renders
    return image, exported, stats


def read_render_result(scene) -> np.ndarray:
    import OpenEXR
    settings = scene.render.image_settings
    previous = settings.file_format
    handle, name = tempfile.mkstemp(suffix=".exr")
    os.close(handle)
    try:
        settings.file_format = "OPEN_EXR"
        settings.color_depth = "32"
        bpy.data.images["Render Result"].save_render(name, scene=scene)
        with OpenEXR.File(name) as exr:
            channels = exr.parts[0].channels
            if "RGBA" in channels:
                pixels = np.array(channels["RGBA"].pixels, dtype=np.float32)
            else:
                pixels = np.dstack([channels[c].pixels for c in "RGBA"]).astype(np.float32)
    finally:
        settings.file_format = previous
        os.unlink(name)
    return pixels


def add_bmesh_object(scene, name, build, location=(0.0, 0.0, 0.0), material=None):
    """A mesh object whose mesh ``build(bm)`` makes with bmesh."""
    import bmesh
    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    build(bm)
    bm.to_mesh(mesh)
    bm.free()
    if material is not None:
        mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    scene.collection.objects.link(obj)
    return obj


# Blender 4.2 and 4.3 cannot make a point cloud object with points from Python (Object > Convert has no
# Point Cloud target, and PointCloud.points cannot grow); there point clouds come from geometry nodes, which
# test_geometry_nodes_mesh_to_points_are_spheres covers on every version.
POINT_CLOUD_OBJECTS = "POINTCLOUD" in bpy.ops.object.convert.get_rna_type().properties["target"].enum_items
needs_point_cloud_objects = pytest.mark.skipif(
    not POINT_CLOUD_OBJECTS, reason=f"Blender {bpy.app.version_string} cannot make a point cloud object from "
                                    f"Python (Object > Convert has no Point Cloud); geometry-nodes clouds are tested")


def add_point_cloud(scene, name, positions, radii=None, material=None):
    """A PointCloud object (a vertex mesh converted, as Object > Convert > Point Cloud does) with the
    (n, 3) ``positions`` and, if given, a ``radius`` attribute."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(positions))
    mesh.vertices.foreach_set("co", np.asarray(positions, dtype=np.float32).ravel())
    obj = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(obj)
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.convert(target="POINTCLOUD")
    cloud = bpy.context.view_layer.objects.active
    cloud.name = name
    if radii is not None:
        cloud.data.attributes.new("radius", "FLOAT", "POINT").data.foreach_set(
            "value", np.asarray(radii, dtype=np.float32))
    if material is not None:
        cloud.data.materials.append(material)
    return cloud


def add_node_tree(obj, name):
    """A geometry-nodes modifier on ``obj`` with a new tree: (tree, group input node, group output node)."""
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    obj.modifiers.new(name, "NODES").node_group = tree
    return tree, tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
