"""The engine end to end through bpy.ops.render.render: equal to the tracer's own render of the
exported scene, border renders, transparent film, errors, cancel, animation, Blender's own renders
before and after, the panels, unregister and Reload Scripts, and the command line. And
engine.render_scene on its own: its tiles, its errors, its cancel."""

import json
import re
import time

import numpy as np
import pytest

import bpy

import blender_util as bu
from addon import engine, export, renderers
from addon.export import meshes
import tracer
from tracer import with_settings


def direct_render(exported):
    """The tracer's render of an export, as Blender stores it (rows top first as read back)."""
    with renderers.final_renderer() as renderer:
        return renderer.render(exported.scene, exported.settings).image


def small_whitted(percentage=25):
    scene = bu.open_blend("whitted")
    scene.render.resolution_percentage = percentage
    scene.whitted_gl.samples = 2
    scene.whitted_gl.adaptive_samples = 0   # a border's adaptive marks see no neighbour outside it
    return scene


def test_render_equals_the_tracers_direct_render():
    scene = small_whitted()
    ours, exported, _ = bu.render_recorded(scene)
    assert ours.shape == (120, 160, 4)
    reference = direct_render(exported)
    assert float(reference[..., :3].mean()) > 0.05
    np.testing.assert_allclose(ours[..., :3], reference[..., :3], atol=1e-6)
    assert np.all(ours[..., 3] == 1.0)            # opaque film


def test_render_of_every_blend_scene_is_not_black():
    for name in ("lights", "materials", "instances", "mixed"):
        scene = bu.open_blend(name)
        scene.render.resolution_percentage = 20
        scene.whitted_gl.samples = 1
        ours, exported, _ = bu.render_recorded(scene)
        reference = direct_render(exported)
        np.testing.assert_allclose(ours[..., :3], reference[..., :3], atol=1e-6, err_msg=name)
        assert ours[..., :3].mean() > 0.02, name


def test_transparent_film_takes_the_background_out():
    scene = small_whitted()
    scene.render.film_transparent = True
    ours, exported, _ = bu.render_recorded(scene)
    reference = direct_render(exported)
    background = exported.scene.world.background
    np.testing.assert_allclose(ours[..., 3], reference[..., 3], atol=1e-6)
    expected = reference[..., :3] - (1 - reference[..., 3:4]) * background
    np.testing.assert_allclose(ours[..., :3], np.maximum(expected, 0), atol=1e-5)
    sky = reference[..., 3] == 0
    assert sky.any() and np.all(ours[sky][:, :3] == 0.0)


@pytest.mark.parametrize("crop,border,resolution", [
    (True, (0.2, 0.7, 0.1, 0.6), (160, 120)), (False, (0.2, 0.7, 0.1, 0.6), (160, 120)),
    (True, (0.13, 0.61, 0.27, 0.93), (97, 61)), (False, (0.31, 0.77, 0.05, 0.55), (97, 61)),
    (True, (0.0, 0.35, 0.4, 1.0), (101, 67)),
])
def test_border_render(crop, border, resolution):
    scene = small_whitted()
    bu.set_resolution(scene, *resolution)
    full = bu.render(scene)
    scene.render.use_border = True
    scene.render.use_crop_to_border = crop
    (scene.render.border_min_x, scene.render.border_max_x,
     scene.render.border_min_y, scene.render.border_max_y) = border
    part, exported, _ = bu.render_recorded(scene)
    x, y, w, h = exported.settings.region
    region = direct_render(exported)
    assert region.shape[:2] == (h, w)
    if crop:
        assert part.shape[:2] == (h, w)
        np.testing.assert_allclose(part[..., :3], region[..., :3], atol=1e-6)
    else:
        assert part.shape == full.shape
        np.testing.assert_allclose(part[y:y + h, x:x + w, :3], region[..., :3], atol=1e-6)
    # The same pixels as the full render (the region is a crop of the same frame).
    np.testing.assert_allclose(region[..., :3], full[y:y + h, x:x + w, :3], atol=1e-5)


def test_unit_scale_does_not_change_the_image():
    scene = small_whitted()
    before = bu.render(scene)
    scene.unit_settings.scale_length = 0.001
    after = bu.render(scene)
    np.testing.assert_array_equal(before, after)


def workbench(scene):
    scene.render.engine = "BLENDER_WORKBENCH"
    return bu.render(scene)


def ours(scene):
    scene.render.engine = "WHITTED_GL"
    image, exported, _ = bu.render_recorded(scene)
    return image, direct_render(exported)


def test_blenders_own_renders_before_and_after():
    scene = small_whitted()
    wb_first = workbench(scene)
    assert wb_first[..., :3].mean() > 0.05
    image, reference = ours(scene)                      # after Workbench: still right
    np.testing.assert_allclose(image[..., :3], reference[..., :3], atol=1e-6)
    wb_second = workbench(scene)                        # Workbench after us: unchanged
    np.testing.assert_allclose(wb_second, wb_first, atol=1e-6)
    image, reference = ours(scene)
    np.testing.assert_allclose(image[..., :3], reference[..., :3], atol=1e-6)
    bu.use_cycles_whitted(scene, max_depth=1, samples=4)
    scene.render.resolution_percentage = 10
    cycles_first = bu.render(scene)
    image, reference = ours(scene)
    np.testing.assert_allclose(image[..., :3], reference[..., :3], atol=1e-6)
    scene.render.engine = "CYCLES"
    cycles_second = bu.render(scene)                    # Cycles after us: unchanged
    assert cycles_first[..., :3].mean() > 0.05
    np.testing.assert_allclose(cycles_second, cycles_first, atol=1e-6)


def test_errors_are_reported_not_black_frames():
    scene = bu.empty_scene()
    bu.set_resolution(scene, 32, 24)
    scene.render.engine = "WHITTED_GL"
    bu.add_camera(scene, (0, -5, 0), (0, 0, 0))
    with pytest.raises(RuntimeError, match="nothing to render"):
        bpy.ops.render.render()
    bu.add_sphere(scene, (0, 0, 0), 1.0)
    scene.camera = None
    with pytest.raises(RuntimeError, match="no camera"):
        bpy.ops.render.render()


def full_hd_whitted():
    scene = bu.open_blend("whitted")
    bu.set_resolution(scene, 1920, 1080)
    scene.whitted_gl.samples = 1
    scene.whitted_gl.tile_size = 128
    return scene


def test_esc_stops_the_render_between_tiles_within_a_second_at_1080p():
    full_hd_whitted()
    asked = []

    class EscAfterThreeTiles(engine.WhittedGLRenderEngine):
        bl_idname = engine.WhittedGLRenderEngine.bl_idname

        def cancel_requested(self):
            asked.append(time.perf_counter())
            return len(asked) > 3

    with engine.recorded_renders(EscAfterThreeTiles) as renders:
        start = time.perf_counter()
        bpy.ops.render.render()
        end = time.perf_counter()
    ((exported, stats),) = renders
    assert stats["cancelled"] is True
    assert re.fullmatch(r"Whitted GL \| cancelled after \d+\.\d\d s", engine.status_line(exported, stats))
    assert len(asked) == 4
    assert end - asked[-1] < 1.0, f"took {end - asked[-1]:.2f} s to stop after the cancel"
    assert end - start < 60


def test_the_status_line_says_what_the_render_did():
    scene = bu.open_blend("mixed")
    scene.render.resolution_percentage = 10
    _, exported, stats = bu.render_recorded(scene)
    assert re.fullmatch(r"Whitted GL \| \d+\.\d\d s \| 3 spheres, 1 light \| 3 objects left out \(see Info\)",
                        engine.status_line(exported, stats))
    bpy.data.objects["Point"].data.diffuse_factor = 0.5
    for name in ("Cube", "Torus", "Ellipsoid"):
        bpy.data.objects.remove(bpy.data.objects[name])
    _, exported, stats = bu.render_recorded(scene)
    assert re.fullmatch(r"Whitted GL \| \d+\.\d\d s \| 3 spheres, 1 light \| 1 warning \(see Info\)",
                        engine.status_line(exported, stats))
    bpy.data.objects["Point"].data.diffuse_factor = 1.0
    _, exported, stats = bu.render_recorded(scene)
    assert re.fullmatch(r"Whitted GL \| \d+\.\d\d s \| 3 spheres, 1 light", engine.status_line(exported, stats))


def test_an_animation_reports_each_warning_on_the_first_frame_that_has_it(tmp_path, capfd):
    scene = bu.open_blend("mixed")
    scene.render.resolution_percentage = 10
    scene.frame_start, scene.frame_end = 1, 3
    scene.render.filepath = str(tmp_path / "frame_")
    light = bpy.data.objects["Point"].data       # a warning from frame 2 on
    light.keyframe_insert("diffuse_factor", frame=1)
    light.diffuse_factor = 0.5
    light.keyframe_insert("diffuse_factor", frame=2)
    capfd.readouterr()
    with engine.recorded_renders() as renders:
        bpy.ops.render.render(animation=True)
    printed = capfd.readouterr().out.splitlines()
    assert [stats["frame"] for _, stats in renders] == [1, 2, 3]
    warnings = [line for line in printed if line.startswith("Whitted GL: warning:")]
    assert len(warnings) == 2, warnings
    assert warnings[0].startswith("Whitted GL: warning: left out 3 objects")
    assert warnings[1] == "Whitted GL: warning: light 'Point': diffuse factor 0.5 is not modelled (1 used)"
    assert all(exported.warnings for exported, _ in renders)      # each frame's export still holds its own
    scene.frame_set(3)
    bpy.ops.render.render()                                       # a new render reports them again
    again = [line for line in capfd.readouterr().out.splitlines() if line.startswith("Whitted GL: warning:")]
    assert again == warnings


def test_render_scene_cancels_between_tiles_within_a_second_at_1080p():
    full_hd_whitted()
    asked, tiles = [], []

    def cancel_after_three_tiles():
        asked.append(time.perf_counter())
        return len(asked) > 3

    exported, stats = engine.render_scene(bpy.context.evaluated_depsgraph_get(), progress=tiles.append,
                                          should_cancel=cancel_after_three_tiles)
    end = time.perf_counter()
    assert stats["cancelled"] is True and len(asked) == 4
    assert [tile.done for tile in tiles] == [1, 2, 3]
    assert tiles[0].total == 2 * 15 * 9 and stats["tiles"] == 15 * 9   # the refine pass's tiles at most
    assert end - asked[-1] < 1.0, f"took {end - asked[-1]:.2f} s to stop after the cancel"


def test_render_scene_gives_every_tile_in_blenders_layout():
    scene = small_whitted()
    scene.whitted_gl.tile_size = 48           # 4 x 3 tiles, the last row and column partial
    tiles = []
    exported, stats = engine.render_scene(bpy.context.evaluated_depsgraph_get(), progress=tiles.append)
    assert not stats["cancelled"] and stats["export_ms"] > 0 and stats["frame"] == scene.frame_current
    assert [tile.done for tile in tiles] == list(range(1, 13)) and {tile.total for tile in tiles} == {12}
    assembled = np.full((120, 160, 4), np.nan, dtype=np.float32)
    for tile in tiles:
        x, y, w, h = tile.rect                # from the bottom-left
        assert tile.pixels.shape == (h, w, 4) and tile.pixels.dtype == np.float32
        assert np.isnan(assembled[y:y + h, x:x + w]).all(), f"tile {tile.rect} overlaps another"
        assembled[y:y + h, x:x + w] = tile.pixels
    reference = direct_render(exported)
    np.testing.assert_allclose(assembled[::-1, :, :3], reference[..., :3], atol=1e-6)
    assert np.all(assembled[..., 3] == 1.0)    # opaque film


def test_render_scene_raises_what_the_engine_reports():
    scene = bu.empty_scene()
    bu.set_resolution(scene, 32, 24)
    bu.add_camera(scene, (0, -5, 0), (0, 0, 0))
    cube = bpy.data.objects.new("Cube", bpy.data.meshes.new("Cube"))
    cube.data.from_pydata([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], [], [])
    scene.collection.objects.link(cube)
    heard = []
    with pytest.raises(engine.RenderFailed) as failure:
        engine.render_scene(bpy.context.evaluated_depsgraph_get(), warn=heard.append)
    assert str(failure.value) == ("nothing to render: no spheres in the scene; add a UV sphere, an Ico sphere or a "
                                  "metaball (1 object left out: 1 mesh, 8 vertices, not a sphere (Cube))")
    assert heard == ["left out 1 object it cannot model (only spheres are rendered): 1 mesh, 8 vertices, not a "
                     "sphere (Cube)"]
    bu.add_sphere(scene, (0, 0, 0), 1.0)
    scene.camera = None
    with pytest.raises(engine.RenderFailed, match="cannot export the scene: the scene has no camera"):
        engine.render_scene(bpy.context.evaluated_depsgraph_get())


def test_animation_reexports_and_reuses_programs():
    scene = small_whitted(percentage=10)
    ball = next(o for o in scene.objects if "red" in o.name)
    scene.frame_set(1)
    ball.location = (2.6, 1.6, 0.7)
    ball.keyframe_insert("location", frame=1)
    ball.location = (2.6, 1.6, 2.0)
    ball.keyframe_insert("location", frame=2)
    scene.whitted_gl.max_depth = 5
    scene.whitted_gl.keyframe_insert("max_depth", frame=1)   # the settings are animatable
    scene.whitted_gl.samples = 1
    scene.whitted_gl.keyframe_insert("samples", frame=1)
    scene.whitted_gl.samples = 3
    scene.whitted_gl.keyframe_insert("samples", frame=2)
    with engine.recorded_renders() as renders:
        scene.frame_set(1)
        bpy.ops.render.render()
        scene.frame_set(2)
        bpy.ops.render.render()
    (first, first_stats), (second, second_stats) = renders
    assert (first_stats["frame"], second_stats["frame"]) == (1, 2)
    assert second_stats["compile_ms"] == 0.0                # the same program serves frame 2
    assert (first_stats["spp"], second_stats["spp"]) == (1, 3)
    heights = sorted(c[2] for c in first.scene.spheres.centers), sorted(c[2] for c in second.scene.spheres.centers)
    assert 2.0 in [round(z, 4) for z in heights[1]] and 2.0 not in [round(z, 4) for z in heights[0]]


def test_panels_and_settings():
    import bl_ui  # noqa: F401
    for name in ("RENDER_PT_format", "RENDER_PT_output", "RENDER_PT_color_management", "DATA_PT_lens",
                 "DATA_PT_camera", "WHITTED_GL_LIGHT_PT_light", "WHITTED_GL_MATERIAL_PT_surface",
                 "WHITTED_GL_WORLD_PT_surface", "WHITTED_GL_CAMERA_PT_dof"):
        panel = getattr(bpy.types, name)
        assert "WHITTED_GL" in panel.COMPAT_ENGINES, name
    assert "WHITTED_GL" in bpy.types.WHITTED_GL_PT_settings.COMPAT_ENGINES
    settings = bpy.types.Scene.bl_rna.properties["whitted_gl"].fixed_type
    for prop in ("max_depth", "min_contribution", "samples", "adaptive_samples", "adaptive_threshold",
                 "shadow_samples", "specular_model", "tile_size"):
        assert prop in settings.properties and settings.properties[prop].is_animatable, prop


def test_panel_settings_reach_the_tracer():
    from addon.export.settings import render_settings
    scene = bpy.context.scene
    props = scene.whitted_gl
    saved = (props.samples, props.adaptive_samples, props.adaptive_threshold, props.max_depth)
    try:
        props.samples, props.adaptive_samples, props.adaptive_threshold, props.max_depth = 3, 12, 0.2, 7
        settings = render_settings(scene, 40, 30)
        assert (settings.spp, settings.adaptive_spp, settings.max_depth) == (3, 12, 7)
        assert abs(settings.adaptive_threshold - 0.2) < 1e-6
    finally:
        props.samples, props.adaptive_samples, props.adaptive_threshold, props.max_depth = saved


def test_unregister_removes_the_engine_and_panels_and_releases_the_renderer():
    import addon
    scene = small_whitted(percentage=10)
    bu.render(scene)
    with renderers.final_renderer() as used:   # the one the render made
        pass
    viewport_renderer = renderers.viewport_renderer()
    addon.unregister()
    try:
        assert "WHITTED_GL" not in bpy.types.RENDER_PT_format.COMPAT_ENGINES
        assert not hasattr(bpy.types.Scene, "whitted_gl")
        assert used.closed and viewport_renderer.closed   # their OpenGL contexts released
    finally:
        addon.register()
    assert "WHITTED_GL" in bpy.types.RENDER_PT_format.COMPAT_ENGINES
    image, exported, _ = bu.render_recorded(scene)     # a new renderer
    np.testing.assert_allclose(image[..., :3], direct_render(exported)[..., :3], atol=1e-6)
    with renderers.final_renderer() as renderer:
        assert renderer is not used and not renderer.closed


def test_reload_scripts_reloads_the_addons_modules():
    import importlib

    import addon
    from addon import materials, properties, ui
    before = {module: vars(module).copy() for module in (materials, meshes, export, engine, properties, ui)}
    meshes.SPHERE_TOLERANCE = 0.5                       # a stale value that a reload must reset
    addon.unregister()                                  # what Reload Scripts does: unregister,
    importlib.reload(addon)                             # re-execute the package, register
    addon.register()
    assert meshes.SPHERE_TOLERANCE == 1e-3
    for module, old in before.items():
        functions = [name for name, value in old.items() if callable(value)
                     and getattr(value, "__module__", None) == module.__name__]
        assert functions, module.__name__
        for name in functions:
            assert getattr(module, name) is not old[name], f"{module.__name__}.{name} was not reloaded"
    assert engine.WhittedGLRenderEngine.is_registered
    assert not before[engine]["WhittedGLRenderEngine"].is_registered
    scene = small_whitted(percentage=10)
    assert type(scene.whitted_gl) is properties.WhittedGLSceneSettings
    image, exported, _ = bu.render_recorded(scene)
    np.testing.assert_allclose(image[..., :3], direct_render(exported)[..., :3], atol=1e-6)


def test_command_line_render(tmp_path):
    from PIL import Image
    out = tmp_path / "mixed.png"
    done = bu.run_cli(str(bu.BLEND_SCENES / "mixed.blend"), "-o", str(out), "--frame", "1", "--stats")
    assert done.returncode == 0, done.stderr + done.stdout
    stats = json.loads([line for line in done.stdout.splitlines() if line.startswith("{")][-1])
    assert stats["spheres"] == 3 and stats["frame"] == 1 and stats["width"] == 320
    assert "left out 3 objects it cannot model" in done.stdout
    image = np.asarray(Image.open(out))
    assert image.shape[:2] == (180, 320) and image[..., :3].mean() > 5


def test_command_line_errors(tmp_path):
    done = bu.run_cli(str(tmp_path / "missing.blend"), "-o", str(tmp_path / "x.png"))
    assert done.returncode == 1 and "no such file" in done.stderr
    scene = bu.empty_scene()
    scene.render.engine = "WHITTED_GL"
    bu.add_camera(scene, (0, -5, 0), (0, 0, 0))
    empty = tmp_path / "empty.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(empty), copy=True)
    done = bu.run_cli(str(empty), "-o", str(tmp_path / "x.png"))
    assert done.returncode == 1
    assert done.stderr.splitlines() == ["error: Whitted GL: nothing to render: no spheres in the scene; add a UV "
                                        "sphere, an Ico sphere or a metaball"]
    assert "nothing to render" not in done.stdout   # once in all: it was printed 5 times
    assert not (tmp_path / "x.png").exists()
    not_blend = tmp_path / "notes.blend"
    not_blend.write_text("not a blend file")
    (tmp_path / "a_file").write_text("")
    for args, message in (((not_blend, tmp_path / "x.png"), "cannot open it"),
                          ((bu.BLEND_SCENES / "whitted.blend", tmp_path / "a_file" / "x.png"), "cannot write there")):
        done = bu.run_cli(str(args[0]), "-o", str(args[1]))
        assert done.returncode == 1 and message in done.stderr and "Traceback" not in done.stderr, done.stderr


def test_a_full_disk_fails_naming_the_file_and_keeps_the_previous_one(full_disk):
    """Blender's own writer reports nothing when the disk fills: the image is read back before it replaces
    the previous one."""
    target = full_disk / "previous.png"
    previous = target.read_bytes()
    done = bu.run_cli(str(bu.BLEND_SCENES / "whitted.blend"), "-o", str(target))
    assert done.returncode == 1 and f"error: {target}: the image written is incomplete" in done.stderr, done.stderr
    assert target.read_bytes() == previous
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler", "previous.png"]


def test_an_immutable_or_read_only_output_fails_before_the_render(unwritable_outputs):
    for output in unwritable_outputs:
        done = bu.run_cli(bu.BLEND_SCENES / "whitted.blend", "-o", output)
        assert done.returncode == 1 and f"error: {output}: cannot write there" in done.stderr, done.stderr
        assert "Whitted GL |" not in done.stdout   # the render never started


def test_ctrl_c_cancels_the_render_with_one_line_and_keeps_the_previous_output(tmp_path):
    """It stopped, but printed a traceback ("Python script error in WHITTED_GL.render") and "Exception
    ignored in __del__: ReferenceError"."""
    import os
    import signal
    import subprocess
    import sys
    scene = bu.open_blend("whitted")
    scene.whitted_gl.samples = 4096   # minutes of samples
    slow = tmp_path / "slow.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(slow), copy=True)
    output = tmp_path / "kept.png"
    output.write_bytes(b"the previous image")
    process = subprocess.Popen([sys.executable, "-m", "addon", str(slow), "-o", str(output)], cwd=bu.ROOT,
                               env=dict(os.environ, PYTHONPATH=str(bu.ROOT)), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)   # started, opened and rendering (its status lines reach a pipe only at the end)
    start = time.monotonic()
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 130 and time.monotonic() - start < 30
    assert err == f"interrupted: {output} was not written\n", err
    assert "Traceback" not in out and "Exception ignored" not in out + err
    assert output.read_bytes() == b"the previous image"


def test_a_folder_as_the_output_fails_before_the_render(tmp_path):
    (tmp_path / "adir.png").mkdir()
    done = bu.run_cli(str(bu.BLEND_SCENES / "whitted.blend"), "-o", str(tmp_path / "adir.png"))
    assert done.returncode == 1 and "is a folder" in done.stderr and "Whitted GL |" not in done.stdout, done.stdout


def test_the_loop_limit_names_blenders_settings(monkeypatch):
    """Not the tracer's command-line options: Blender has no --accel, and the BVH may be in use already."""
    scene = small_whitted(percentage=10)

    def overran(*args, **kwargs):
        raise tracer.LoopLimitError(7, 1200, "llvmpipe", "bvh")
    monkeypatch.setattr(tracer.Renderer, "render", overran)
    with pytest.raises(RuntimeError) as raised:
        bpy.ops.render.render()
    message = str(raised.value)
    assert "7 of 1200 pixels needed more loop iterations" in message and "--accel" not in message
    for setting in ("Samples", "Max Depth", "Min Contribution"):
        assert setting in message
    assert scene.render.engine == "WHITTED_GL"


def test_a_frame_beyond_the_machines_memory_is_refused_at_once():
    """65536 x 65536 at 100% (128 GiB): an error in the render's report within a second, not a MemoryError."""
    scene = bu.open_blend("whitted")
    scene.render.resolution_x = scene.render.resolution_y = 65536
    scene.render.resolution_percentage = 100
    start = time.monotonic()
    with pytest.raises(RuntimeError, match=r"a 65536x65536 region needs about .* GiB of memory, and .* is available"):
        bpy.ops.render.render()
    assert time.monotonic() - start < 10.0


def test_an_internal_error_is_reported(monkeypatch):
    scene = small_whitted(percentage=10)

    def broken(*args, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(export, "export_scene", broken)
    with pytest.raises(RuntimeError, match="internal error: ZeroDivisionError: boom"):
        bpy.ops.render.render()
