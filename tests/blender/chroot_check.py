"""Run by a real `blender` binary (make test-blender: Debian trixie's Blender 4.3.2) with the extension
installed: check it is enabled, the batch render it follows wrote a non-black image, the Properties
editor's panels, a stereo render's two eyes, render passes in a multilayer EXR, and the engine's
brightness against Cycles (denoising off: the Debian build has no OpenImageDenoise) for each light type.

    blender -b --python-exit-code 1 --python chroot_check.py -- BATCH_RENDER.png
"""

import math
import os
import sys
import tempfile

import bpy
from mathutils import Vector

MODULE = "bl_ext.user_default.whitted_gl"
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)   # panel_listing.py sits beside this script


def fail(message):
    print(f"FAIL: {message}")
    sys.exit(1)


def pixels_of(path):
    image = bpy.data.images.load(path)
    values = list(image.pixels)
    bpy.data.images.remove(image)
    return values


def check_panels():
    """The tabs' panels for WHITTED_GL on the Whitted scene against panel_listing's expected lists; the tabs
    that differ, each with what it shows."""
    import panel_listing
    bpy.ops.wm.open_mainfile(filepath=os.path.join(HERE, "whitted.blend"))
    differ = {}
    for tab, expected in panel_listing.expected_panels().items():
        shown = panel_listing.shown_in(tab, bpy.context.scene)
        print(f"PANELS {tab}: {shown}")
        if shown != sorted(expected):
            differ[tab] = shown
    return differ


def check_stereo():
    """A stereo 3D render of the Whitted scene: both eyes written, neither black, and they differ (the
    parallax); a failure message, or None."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(HERE, "whitted.blend"))
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 64, 48, 100
    scene.whitted_gl.samples = 1
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.camera.data.stereo.interocular_distance = 0.5
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.views_format = "INDIVIDUAL"
    folder = tempfile.mkdtemp()
    scene.render.filepath = os.path.join(folder, "eye")
    bpy.ops.render.render(write_still=True)
    eyes = []
    for side in "LR":
        path = os.path.join(folder, f"eye_{side}.png")
        if not os.path.exists(path):
            return f"stereo: {path} was not written"
        eyes.append(pixels_of(path))
    means = [mean_rgb(eye) for eye in eyes]
    difference = sum(abs(a - b) for a, b in zip(*eyes)) / len(eyes[0])
    print(f"STEREO: eye means {means[0]:.4f} / {means[1]:.4f}, mean difference {difference:.4f}")
    if min(means) < 0.05:
        return "stereo: an eye is (nearly) black"
    if difference < 0.002:
        return "stereo: the two eyes are the same image"
    return None


def check_passes():
    """A render of the Whitted scene with every pass the engine renders, saved as a multilayer EXR: each
    pass's channels are in the file (its header names them); a failure message, or None."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(HERE, "whitted.blend"))
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 48, 36, 100
    scene.whitted_gl.samples = 1
    layer = scene.view_layers[0]
    layer.use_pass_z = layer.use_pass_mist = layer.use_pass_normal = layer.use_pass_position = True
    layer.use_pass_material_index = layer.use_pass_object_index = True
    scene.whitted_gl.denoising_data = True
    bpy.ops.render.render()
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "MULTI_LAYER_IMAGE"
    else:
        settings.file_format = "OPEN_EXR_MULTILAYER"
    handle, path = tempfile.mkstemp(suffix=".exr")
    os.close(handle)
    bpy.data.images["Render Result"].save_render(path, scene=scene)
    with open(path, "rb") as exr:
        header = exr.read(65536)
    os.unlink(path)
    missing = [name for name in ("Depth.Z", "Mist.Z", "Normal.X", "Position.X", "IndexOB.X", "IndexMA.X",
                                 "Denoising Albedo.R", "Denoising Normal.X")
               if f"{layer.name}.{name}".encode() not in header]
    print(f"PASSES: missing {missing}")
    return f"passes missing from the multilayer EXR: {missing}" if missing else None


def mean_rgb(values):
    total = sum(v for i, v in enumerate(values) if i % 4 != 3)
    return total / (len(values) * 3 / 4)


def render_mean(scene):
    bpy.ops.render.render()
    handle, path = tempfile.mkstemp(suffix=".exr")
    os.close(handle)
    scene.render.image_settings.file_format = "OPEN_EXR"
    bpy.data.images["Render Result"].save_render(path, scene=scene)
    value = mean_rgb(pixels_of(path))
    os.unlink(path)
    return value


def sphere(scene, center, radius, material, segments):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=segments, ring_count=segments // 2, radius=radius, location=center)
    obj = bpy.context.object
    obj.data.materials.append(material)
    for polygon in obj.data.polygons:
        polygon.use_smooth = True


def lit_scene(kind):
    bpy.ops.wm.read_homefile(use_empty=True)  # keeps the preferences: enabled add-ons stay
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 64, 48, 100
    world = bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0, 0, 0, 1)
    world.cycles_visibility.diffuse = False
    material = bpy.data.materials.new("diffuse")
    material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    bsdf = tree.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (0.8, 0.7, 0.6, 1)
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    sphere(scene, (0, 0, 0), 2.0, material, 128)
    sphere(scene, (1.0, -2.2, 1.6), 0.4, material, 64)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.data.lens = 40
    camera.location = (0, -8, 3)
    camera.rotation_euler = (Vector((0, 0, 0)) - camera.location).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(camera)
    scene.camera = camera
    light = bpy.data.lights.new("Light", kind)
    obj = bpy.data.objects.new("Light", light)
    scene.collection.objects.link(obj)
    obj.visible_camera = False
    if kind == "POINT":
        obj.location, light.energy, light.shadow_soft_size = (2, -4, 4), 500.0, 0.1
    elif kind == "SPOT":
        obj.location, light.energy, light.shadow_soft_size = (1, -4, 5), 1500.0, 0.1
        obj.rotation_euler = (-obj.location).to_track_quat("-Z", "Y").to_euler()
        light.spot_size, light.spot_blend = math.radians(30), 0.3
    elif kind == "SUN":
        light.energy, light.angle = 3.0, math.radians(4)
        obj.rotation_euler = Vector((-0.3, 0.6, -1)).to_track_quat("-Z", "Y").to_euler()
    else:
        obj.location, light.energy, light.shape, light.size, light.size_y = (2, -4, 4), 400.0, "RECTANGLE", 1.5, 0.7
        obj.rotation_euler = (-obj.location).to_track_quat("-Z", "Y").to_euler()
    return scene


def main():
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    print(f"Blender {bpy.app.version_string}, Python {sys.version.split()[0]}")
    if MODULE not in [a.module for a in bpy.context.preferences.addons]:
        fail(f"{MODULE} is not enabled")
    if args:
        value = mean_rgb(pixels_of(args[0]))
        print(f"batch render {args[0]}: mean {value:.4f}")
        if value < 0.05:
            fail("the batch render is (nearly) black")
    panels_differ = check_panels()
    render_failure = check_stereo() or check_passes()
    failures = []
    for kind in ("POINT", "SPOT", "SUN", "AREA"):
        scene = lit_scene(kind)
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = 256
        scene.cycles.use_adaptive_sampling = False
        scene.cycles.use_denoising = False
        scene.cycles.max_bounces = 0
        cycles = render_mean(scene)
        scene.render.engine = "WHITTED_GL"
        scene.whitted_gl.samples = 16
        scene.whitted_gl.shadow_samples = 16
        ours = render_mean(scene)
        ratio = ours / cycles
        print(f"RATIO {kind.lower()}: {ratio:.4f} (ours {ours:.4f}, Cycles {cycles:.4f})")
        if abs(ratio - 1) > 0.02:
            failures.append(kind)
    if failures:
        fail(f"brightness differs from Cycles by more than 2% for {failures}")
    if render_failure:
        fail(render_failure)
    if panels_differ:
        fail(f"the Properties editor shows other panels than expected: {panels_differ}")
    print("OK")


main()
