"""Stereo 3D and multiview: each view is rendered through its own eye, as Cycles places it (the right eye
used to come out transparent black)."""

import numpy as np
from PIL import Image

import bpy

import blender_util as bu


def stereo_scene():
    scene = bu.open_blend("whitted")
    bu.set_resolution(scene, 64, 48)
    scene.whitted_gl.samples = 1
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.camera.data.stereo.interocular_distance = 0.5   # wide, so that the parallax shows at 64 px
    return scene


def test_each_eye_is_rendered_through_its_own_camera(tmp_path):
    scene = stereo_scene()
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.views_format = "INDIVIDUAL"
    scene.render.filepath = str(tmp_path / "eye")
    from addon import engine
    with engine.recorded_renders() as renders:
        bpy.ops.render.render(write_still=True)
    assert len(renders) == 2
    (left, _), (right, _) = renders
    right_axis = np.array(scene.camera.matrix_world.to_3x3().col[0])
    offset = right.scene.camera.position - left.scene.camera.position
    np.testing.assert_allclose(offset, 0.5 * right_axis, atol=1e-5)   # Blender's default: off-axis, converging
    eyes = [np.asarray(Image.open(tmp_path / f"eye_{side}.png"), dtype=np.float64) for side in "LR"]
    for eye in eyes:
        assert eye.shape[:2] == (48, 64) and eye[..., :3].mean() > 20   # neither eye is black
    assert np.abs(eyes[0] - eyes[1]).mean() > 1.0                     # parallax


def test_multiview_renders_every_view_in_use():
    scene = stereo_scene()
    scene.render.views_format = "MULTIVIEW"
    scene.render.views["right"].use = False
    from addon import engine
    with engine.recorded_renders() as renders:
        bpy.ops.render.render()
    assert len(renders) == 1


def test_the_command_line_writes_every_view_and_exits_0(tmp_path):
    """Blender's save_render writes each view of a multiview image and then reports a failure: python -m
    addon read each view back and failed with exit 1 on the written pair."""
    scene = stereo_scene()
    scene.render.image_settings.views_format = "INDIVIDUAL"
    stereo = tmp_path / "stereo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(stereo), copy=True)
    scene.render.views_format = "MULTIVIEW"
    scene.render.views["right"].use = False
    left_only = tmp_path / "left_only.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(left_only), copy=True)
    for blend, sides in ((stereo, "LR"), (left_only, "L")):
        done = bu.run_cli(blend, "-o", tmp_path / f"{blend.stem}.png")
        assert done.returncode == 0, done.stderr
        written = sorted(p.name for p in tmp_path.glob(f"{blend.stem}*.png"))
        assert written == [f"{blend.stem}_{side}.png" for side in sides]
    eyes = [np.asarray(Image.open(tmp_path / f"stereo_{side}.png"), dtype=np.float64) for side in "LR"]
    assert np.abs(eyes[0] - eyes[1]).mean() > 1.0   # two eyes, not one image twice
