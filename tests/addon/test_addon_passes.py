"""Render passes through Blender: the view layer's switches register Cycles' pass names, the render fills
them, and they hold what the tracer's passes hold (tests/tracer/test_visibility.py holds those to the
float64 reference)."""

import numpy as np

import bpy

import blender_util as bu
from addon import engine, export


def passes_scene():
    scene = bu.open_blend("whitted")
    bu.set_resolution(scene, 48, 36)
    scene.whitted_gl.samples = 2
    layer = scene.view_layers[0]
    layer.use_pass_z = layer.use_pass_mist = layer.use_pass_normal = layer.use_pass_position = True
    layer.use_pass_material_index = layer.use_pass_object_index = True
    scene.whitted_gl.denoising_data = True
    bpy.data.materials["red"].pass_index = 3
    scene.objects["Sphere.04 blue"].pass_index = 5
    return scene


def test_the_view_layer_asks_for_the_tracer_passes():
    scene = passes_scene()
    settings = export.export_scene(bpy.context.evaluated_depsgraph_get()).settings
    assert settings.passes == ("depth", "normal", "position", "mist", "albedo", "object_index", "material_index")
    scene.view_layers[0].use_pass_z = False
    scene.whitted_gl.denoising_data = False
    settings = export.export_scene(bpy.context.evaluated_depsgraph_get()).settings
    assert settings.passes == ("normal", "position", "mist", "object_index", "material_index")


def test_a_render_fills_every_pass_under_cycles_names():
    passes_scene()
    written = {}

    class Recording(engine.WhittedGLRenderEngine):
        bl_idname = engine.WhittedGLRenderEngine.bl_idname

        def write_passes(self, image, passes, layer, view):
            super().write_passes(image, passes, layer, view)
            written.update(passes, Combined=image)

    with engine.engine_class_in_use(Recording):
        bpy.ops.render.render()
    names = {"Combined", "Depth", "Mist", "Normal", "Position", "IndexOB", "IndexMA", "Denoising Normal",
             "Denoising Albedo"}
    assert set(written) == names
    assert written["Combined"].shape == (36, 48, 4) and written["Position"].shape == (36, 48, 3)
    depth, index = written["Depth"][..., 0], written["IndexMA"][..., 0]
    assert depth.min() > 1.0 and depth.max() == 1e10                     # metres along the view; sky 1e10
    assert 3.0 in index and set(np.unique(index)) <= {0.0, 3.0}         # only the red material has an index
    assert set(np.unique(written["IndexOB"])) == {0.0, 5.0}             # only the blue sphere has one
    np.testing.assert_array_equal(written["Normal"], written["Denoising Normal"])
    assert np.all((written["Mist"] >= 0.0) & (written["Mist"] <= 1.0))


def test_blender_saves_the_passes_in_a_multilayer_exr(tmp_path):
    import OpenEXR
    scene = passes_scene()
    bpy.ops.render.render()
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):   # Blender 5.0: a multilayer EXR is a media type
        settings.media_type = "MULTI_LAYER_IMAGE"
    else:
        settings.file_format = "OPEN_EXR_MULTILAYER"
    path = str(tmp_path / "passes.exr")
    bpy.data.images["Render Result"].save_render(path, scene=scene)
    with OpenEXR.File(path) as exr:
        channels = {name for part in exr.parts for name in part.channels}
    layer = scene.view_layers[0].name
    for name in ("Depth.Z", "Mist.Z", "Normal", "Position", "IndexOB.X", "IndexMA.X", "Denoising Albedo",
                 "Denoising Normal"):
        assert any(channel.startswith(f"{layer}.{name}") for channel in channels), (name, sorted(channels))
    with OpenEXR.File(path, separate_channels=True) as exr:
        depth = np.asarray(next(part.channels[f"{layer}.Depth.Z"].pixels for part in exr.parts
                                if f"{layer}.Depth.Z" in part.channels))
    assert depth.min() > 1.0 and depth.max() == np.float32(1e10)   # filled, not left at 0
