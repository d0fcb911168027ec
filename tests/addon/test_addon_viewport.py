"""Rendered mode without a screen: the view's camera against Blender's own ray helpers, the viewport's
image against F12, and what an edit exports and sends (the drawing itself is checked in the real UI by
make test-blender)."""

import threading
from types import SimpleNamespace

import numpy as np
import pytest

import bpy
from bpy_extras import view3d_utils
from mathutils import Matrix, Vector

import blender_util as bu
from addon import renderers, viewport
from addon.export.settings import frame_size
from addon.view import ViewParameters, border_region, view_camera
from tracer import Change


def look_at_matrix(eye, target) -> np.ndarray:
    """A view matrix (world -> view) for an eye looking at ``target``, z up."""
    rotation = (Vector(target) - Vector(eye)).to_track_quat("-Z", "Y").to_matrix().to_4x4()
    return np.array((Matrix.Translation(eye) @ rotation).inverted())


def perspective(half_width, aspect, near=0.1, far=100.0) -> np.ndarray:
    half_height = half_width / aspect
    return np.array([[near / half_width, 0, 0, 0], [0, near / half_height, 0, 0],
                     [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)], [0, 0, -1, 0]])


def orthographic(half_width, aspect, near=-50.0, far=50.0) -> np.ndarray:
    return np.array([[1 / half_width, 0, 0, 0], [0, aspect / half_width, 0, 0],
                     [0, 0, -2 / (far - near), -(far + near) / (far - near)], [0, 0, 0, 1]])


def camera_view_matrix(camera, region_size, zoom, offset) -> np.ndarray:
    """Camera view: Blender's projection of ``camera`` for the region's aspect (shift and sensor fit
    included), zoomed and offset in the view plane as the camera view's zoom and offset do."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    projection = np.array(camera.calc_matrix_camera(depsgraph, x=region_size[0], y=region_size[1]))
    plane = np.eye(4)
    plane[0, 0] = plane[1, 1] = zoom
    plane[:2, 3] = offset   # on clip coordinates: NDC = zoom * ndc + offset after the divide by w
    return plane @ projection


def assert_rays_match_blender(view: ViewParameters, view_perspective: str):
    """The tracer camera's rays through a grid of frame pixels equal Blender's through the same region
    points: directions within 1e-5, and origins on the same lines."""
    camera = view_camera(view)
    camera.validate()
    frame_width, frame_height = view.frame_size()
    columns, rows = np.meshgrid(np.linspace(0, frame_width - 1, 7).round(), np.linspace(0, frame_height - 1, 5).round())
    film_x, film_y = columns.ravel() + 0.5, rows.ravel() + 0.5
    origins, directions = camera.pinhole_rays(film_x, film_y, frame_width, frame_height)
    region = SimpleNamespace(width=view.region_size[0], height=view.region_size[1])
    rv3d = SimpleNamespace(view_matrix=Matrix(view.view_matrix.tolist()),
                           perspective_matrix=Matrix((view.window_matrix @ view.view_matrix).tolist()),
                           is_perspective=view.is_perspective, view_perspective=view_perspective)
    size = view.pixel_size
    for x, y, origin, direction in zip(film_x, film_y, origins, directions):
        coord = (x * size, (frame_height - y) * size)   # Blender's region pixels, from the bottom
        expected = np.array(view3d_utils.region_2d_to_vector_3d(region, rv3d, coord))
        start = np.array(view3d_utils.region_2d_to_origin_3d(region, rv3d, coord))
        assert np.abs(direction - expected).max() < 1e-5, (x, y)
        assert np.linalg.norm(np.cross(origin - start, direction)) < 1e-5 * max(1.0, np.linalg.norm(start))
        if not view.in_camera and not view.is_perspective:   # free ortho: from the near clip plane
            np.testing.assert_allclose(origin, start, atol=1e-5 * max(1.0, np.linalg.norm(start)))


@pytest.mark.parametrize("pixel_size", [1, 2, 3])
def test_free_perspective_and_orthographic_views_cast_blenders_rays(pixel_size):
    view_matrix = look_at_matrix((4.0, -7.0, 3.0), (0.0, 0.5, 0.8))
    region = (961, 541)
    for window, is_perspective in ((perspective(0.072, 961 / 541), True), (orthographic(6.5, 961 / 541), False)):
        view = ViewParameters(view_matrix, window, is_perspective, False, region, pixel_size, None)
        assert_rays_match_blender(view, "PERSP" if is_perspective else "ORTHO")


@pytest.mark.parametrize("kind, fit, zoom, offset", [("PERSP", "AUTO", 1.0, (0.0, 0.0)),
                                                     ("PERSP", "VERTICAL", 1.7, (0.3, -0.2)),
                                                     ("ORTHO", "HORIZONTAL", 0.6, (-0.1, 0.25))])
def test_camera_view_with_zoom_offset_and_shift_casts_blenders_rays(kind, fit, zoom, offset):
    bu.open_blend("whitted")
    camera = bpy.context.scene.camera
    camera.data.type, camera.data.sensor_fit = kind, fit
    camera.data.shift_x, camera.data.shift_y = 0.12, -0.07
    for region, pixel_size in (((800, 700), 1), ((1203, 611), 2)):
        window = camera_view_matrix(camera, region, zoom, offset)
        view = ViewParameters(np.array(camera.matrix_world.inverted()), window, kind == "PERSP", True, region,
                              pixel_size, None)
        assert_rays_match_blender(view, "CAMERA")


def test_the_render_border_is_a_region_of_the_frame():
    view = ViewParameters(np.eye(4), perspective(0.1, 2.0), True, False, (800, 400), 2, (0.25, 0.5, 0.75, 1.0))
    assert border_region(view) == (100, 0, 200, 100)   # from the top-left of the 400 x 200 frame
    assert border_region(view._replace(border=(0.0, 0.0, 1.0, 1.0))) is None


def camera_view(scene, pixel_size=1) -> ViewParameters:
    """The view through the scene camera with its frame filling the region exactly (Blender's camera
    view at 1:1 zoom, centred)."""
    width, height = frame_size(scene.render)
    region = (width * pixel_size, height * pixel_size)
    camera = scene.camera
    window = camera_view_matrix(camera, region, 1.0, (0.0, 0.0))
    return ViewParameters(np.array(camera.matrix_world.inverted()), window, True, True, region, pixel_size, None)


def converged(render: viewport.ViewportRender, view: ViewParameters) -> viewport.ViewportFrame:
    frames = []
    while render.refining:
        frames.append(render.advance(view, budget_ms=5.0))
    shown = [frame for frame in frames if frame is not None]
    assert shown[-1].converged and not any(frame.converged for frame in shown[:-1])
    assert render.advance(view) is None   # converged and shown: nothing more to draw
    return shown[-1]


@pytest.mark.parametrize("clip_end", [None, 9.0])
def test_the_converged_camera_view_equals_the_f12_render(clip_end):
    """Also where the camera's clip range cuts spheres (clip end 9 m: the far ones), which both clip."""
    scene = bu.open_blend("whitted")
    bu.set_resolution(scene, 160, 120)
    scene.whitted_gl.viewport_samples = 4
    if clip_end is not None:
        scene.camera.data.clip_end = clip_end
    f12 = bu.render(scene_with_samples(scene, 4))
    render = viewport.ViewportRender()
    try:
        render.sync(bpy.context.evaluated_depsgraph_get())
        view = camera_view(scene)
        render.update(scene, view, scene.camera)
        frame = converged(render, view)
    finally:
        render.close()
    assert frame.samples == 4 and frame.origin == (0, 0)
    # Bit for bit but for the rays' float rounding: the camera came through a projection matrix.
    difference = np.abs(frame.pixels[::-1] - f12)   # (the viewport's rows go bottom-up)
    # Measured: mean 3e-8, largest 2e-5 (of values up to ~1).
    assert difference.mean() < 1e-6 and difference.max() < 1e-3, (difference.mean(), difference.max())


class Recorder:
    """Calls ``render.sync`` from Blender's depsgraph handler, where ``depsgraph.updates`` lists the
    edit, as Blender calls ``view_update``."""

    def __init__(self, render):
        self.render = render
        self.synced = Change.NONE   # what the syncs since the last changes() said
        bpy.app.handlers.depsgraph_update_post.append(self)

    def __call__(self, scene, depsgraph):
        self.synced |= self.render.sync(depsgraph)

    def changes(self, change) -> tuple:
        """Apply ``change``: (what the exporter said changed, what the view then told the session)."""
        self.synced = Change.NONE
        change()
        bpy.context.view_layer.update()
        scene = bpy.context.scene
        return self.synced, self.render.update(scene, camera_view(scene), scene.camera)

    def edit(self, change) -> set:
        """Apply ``change``, let the depsgraph see it, and hand the session the result: what it sent."""
        before = self.render.session.uploads.copy()
        change()
        bpy.context.view_layer.update()
        scene = bpy.context.scene
        self.render.update(scene, camera_view(scene), scene.camera)
        return set(self.render.session.uploads - before)

    def close(self):
        bpy.app.handlers.depsgraph_update_post.remove(self)
        self.render.close()


def opened(name: str, width: int, height: int, samples: int):
    """blend_scenes/``name``.blend at ``width`` x ``height`` with ``samples`` viewport samples."""
    scene = bu.open_blend(name)
    bu.set_resolution(scene, width, height)
    scene.whitted_gl.viewport_samples = samples
    return scene


def recorded(scene) -> tuple[viewport.ViewportRender, "Recorder"]:
    """A view's render of ``scene``, synced, and a Recorder that syncs it at each later edit."""
    render = viewport.ViewportRender()
    recorder = Recorder(render)
    render.sync(bpy.context.evaluated_depsgraph_get())
    return render, recorder


def test_edits_send_only_what_changed_and_selection_sends_nothing():
    scene = opened("whitted", 64, 48, 2)
    render, recorder = recorded(scene)
    try:
        view = camera_view(scene)
        render.update(scene, view, scene.camera)
        converged(render, view)
        spheres = {obj.name: obj for obj in scene.objects if obj.type == "MESH"}
        red, mirror = spheres["Sphere.03 red"], spheres["Sphere.01 mirror"]
        exports = render.exporter.exports

        assert recorder.edit(lambda: red.select_set(not red.select_get())) == set()
        assert render.session.converged and render.exporter.exports == exports   # samples kept, nothing read

        assert recorder.edit(lambda: setattr(red, "location", red.location + Vector((0.3, 0, 0)))) == {"spheres"}
        assert render.exporter.exports == exports and not render.session.converged   # moved, not exported again

        key = scene.objects["Key"]
        assert recorder.edit(lambda: setattr(key, "location", key.location + Vector((0, 0, 1)))) == {"lights"}

        bsdf = next(n for n in mirror.active_material.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
        assert recorder.edit(lambda: setattr(bsdf.inputs["Base Color"], "default_value", (0.2, 0.9, 0.2, 1))) \
            == {"materials"}
        assert render.exporter.exports == exports + 1

        camera = scene.camera
        assert recorder.edit(lambda: setattr(camera, "location", camera.location + Vector((0.2, 0, 0)))) == set()
        assert not render.session.converged   # a new view: the samples start over, nothing is sent

        image = converged(render, camera_view(scene)).pixels
    finally:
        recorder.close()
    f12 = bu.render(scene_with_samples(scene, 2))
    assert np.abs(image[::-1] - f12).mean() < 1e-4


def scene_with_samples(scene, samples):
    """F12 at the viewport's samples: uniform ones (the viewport takes no adaptive samples)."""
    scene.whitted_gl.samples = samples
    scene.whitted_gl.adaptive_samples = 0
    return scene


def test_moving_a_sphere_in_the_sphereflake_refits_without_exporting_again():
    scene = opened("sphereflake", 48, 36, 1)
    extra = bu.add_sphere(scene, (0.0, 0.0, 3.0), 0.2, name="Extra")
    render, recorder = recorded(scene)
    try:
        render.update(scene, camera_view(scene), scene.camera)
        exports = render.exporter.exports
        assert recorder.edit(lambda: extra.select_set(not extra.select_get())) == set()
        sent = recorder.edit(lambda: setattr(extra, "location", (0.1, 0.0, 3.0)))
        assert sent <= {"spheres", "BVH nodes"} and "spheres" in sent
        assert render.exporter.exports == exports
        assert len(render.exporter.exported.scene.spheres) == 7382
        cached = renderers.viewport_renderer()._bvh_cache
        assert cached.bvh.cost != cached.built_cost   # the tree was refitted, not built again
    finally:
        recorder.close()


def principled(obj):
    return next(n for n in obj.active_material.node_tree.nodes if n.type == "BSDF_PRINCIPLED")


def moved(obj, offset):
    return lambda: setattr(obj, "location", obj.location + Vector(offset))


def test_each_kind_of_edit_reports_exactly_its_change():
    """The exporter's change (from the depsgraph's updates, compared by value) and the view's (camera and
    settings by value) for each kind of edit: exactly the expected flags, nothing for a selection; and
    which edits read every object again (not a move, nor the view's own inputs)."""
    scene = opened("whitted", 32, 24, 1)
    render = viewport.ViewportRender()
    recorder = Recorder(render)
    objects = scene.objects
    red, key, camera = objects["Sphere.03 red"], objects["Key"], scene.camera
    edits = [
        ("select", lambda: red.select_set(not red.select_get()), Change.NONE, Change.NONE, 0),
        ("move a sphere", moved(red, (0.3, 0, 0)), Change.TRANSFORMS, Change.TRANSFORMS, 0),
        ("scale a sphere", lambda: setattr(red, "scale", (1.5, 1.5, 1.5)), Change.TRANSFORMS, Change.TRANSFORMS, 0),
        ("move a light", moved(key, (0, 0, 1)), Change.LIGHTS, Change.LIGHTS, 0),
        ("light power", lambda: setattr(key.data, "energy", key.data.energy * 2), Change.LIGHTS, Change.LIGHTS, 1),
        ("material colour", lambda: setattr(principled(red).inputs["Base Color"], "default_value", (0.2, 0.9, 0.2, 1)),
         Change.MATERIALS, Change.MATERIALS, 1),
        ("world colour", lambda: setattr(scene.world.node_tree.nodes["Background"].inputs["Color"], "default_value",
                                         (0.1, 0.2, 0.3, 1)), Change.WORLD, Change.WORLD, 0),
        ("hide a sphere", lambda: setattr(objects["Sphere.04 blue"], "hide_viewport", True),
         Change.SPHERES | Change.MATERIALS, Change.SPHERES | Change.MATERIALS, 1),
        ("add a sphere of a shared material",
         lambda: bu.add_sphere(scene, (0.0, 3.0, 0.5), 0.4, material=red.active_material, name="Extra"),
         Change.SPHERES, Change.SPHERES, 1),
        ("move the camera", moved(camera, (0.2, 0, 0)), Change.NONE, Change.CAMERA, 0),
        ("camera clip end", lambda: setattr(camera.data, "clip_end", 9.0), Change.NONE, Change.CAMERA, 0),
        ("max depth", lambda: setattr(scene.whitted_gl, "max_depth", 3), Change.NONE, Change.SETTINGS, 0),
        ("film transparent", lambda: setattr(scene.render, "film_transparent", True), Change.NONE, Change.NONE, 0),
    ]
    try:
        render.sync(bpy.context.evaluated_depsgraph_get())
        assert render.update(scene, camera_view(scene), scene.camera) == Change.ALL
        for name, edit, synced, sent, reads in edits:   # reads: 1 where every object is read again
            exports = render.exporter.exports
            assert recorder.changes(edit) == (synced, sent), name
            assert render.exporter.exports == exports + reads, name
    finally:
        recorder.close()


def test_a_view_released_from_another_thread_closes_at_the_next_main_thread_use():
    """An engine's __del__ may run on any thread: its view's session is closed on the main thread, at
    the next use of the viewport renderer, whose context must not be current on two threads."""
    scene = opened("whitted", 16, 12, 1)
    render = viewport.ViewportRender()
    render.sync(bpy.context.evaluated_depsgraph_get())
    render.update(scene, camera_view(scene), scene.camera)
    session = render.session
    worker = threading.Thread(target=renderers.release_later, args=(render,))
    worker.start()
    worker.join()
    assert render.session is session   # not on that thread
    renderers.viewport_renderer()
    assert render.session is None and not render.synced   # closed, the export forgotten
    assert session.renderer is renderers.viewport_renderer() and not session.renderer.closed


def test_a_large_scenes_moved_spheres_reach_the_view_once_their_bvh_is_built_off_the_main_thread(monkeypatch):
    """From BACKGROUND_BVH_SPHERES spheres (here: any) the view tells the session of moved spheres only
    when the worker thread has their BVH ready, and keeps its last frame meanwhile; the image is then F12's."""
    monkeypatch.setattr(viewport, "BACKGROUND_BVH_SPHERES", 1)
    scene = opened("sphereflake", 48, 36, 1)
    render, recorder = recorded(scene)
    try:
        view = camera_view(scene)
        assert render.update(scene, view, scene.camera) == Change.NONE and render.building
        assert render.session is None and render.advance(view) is None and render.refining
        render._bvh_job.result()
        assert render.update(scene, view, scene.camera) == Change.ALL and not render.building
        converged(render, view)
        flake = next(obj for obj in scene.objects if obj.type == "MESH" and obj.modifiers)
        synced, told = recorder.changes(lambda: setattr(flake, "location", flake.location + Vector((0.0, 0.0, 0.1))))
        assert synced == Change.TRANSFORMS and told == Change.NONE and render.building
        assert render.session.converged   # the last frame stays
        render._bvh_job.result()
        assert render.update(scene, view, scene.camera) == Change.TRANSFORMS
        image = converged(render, view).pixels
    finally:
        recorder.close()
    np.testing.assert_allclose(image[::-1], bu.render(scene_with_samples(scene, 1)), atol=1e-3)


def test_redraws_waiting_for_a_moves_bvh_test_the_clip_range_once(monkeypatch):
    """The camera view's clip test looks at every sphere: a move's redraws that wait for its BVH on the
    worker thread do it once, not at every redraw (at a million points each took 84 ms)."""
    monkeypatch.setattr(viewport, "BACKGROUND_BVH_SPHERES", 1)
    scene = opened("sphereflake", 48, 36, 1)
    render, recorder = recorded(scene)
    clip_tests = []
    clip_range = viewport.export_camera.clip_range
    monkeypatch.setattr(viewport.export_camera, "clip_range", lambda *args: clip_tests.append(1) or clip_range(*args))
    try:
        view = camera_view(scene)
        render.update(scene, view, scene.camera)
        render._bvh_job.result()
        render.update(scene, view, scene.camera)
        converged(render, view)
        flake = next(obj for obj in scene.objects if obj.type == "MESH" and obj.modifiers)
        clip_tests.clear()
        recorder.changes(lambda: setattr(flake, "location", flake.location + Vector((0.0, 0.0, 0.1))))
        assert render.building
        for _ in range(5):   # redraws while the worker builds (or once it is done)
            render.update(scene, view, scene.camera)
        if render.building:
            render._bvh_job.result()
            render.update(scene, view, scene.camera)
        converged(render, view)
    finally:
        recorder.close()
    assert len(clip_tests) == 1
