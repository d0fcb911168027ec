"""The evaluated depsgraph -> the tracer's scene model (spheres, lights, camera, world, settings).

One job a module, as mitsuba-blender's exporter and BlendLuxCore's ``export/``: ``meshes`` (spheres from
meshes), ``points`` (point clouds and metaballs), ``objects`` (what a sphere takes from its object),
``lights``, ``camera``, ``settings``, ``reader`` (one read of every object instance), ``result`` (the
:class:`Export`), ``exporter`` (the viewport's cache, which says what changed). :func:`export_scene` is F12's.

Geometry comes from ``depsgraph.object_instances``, so collection instances, geometry-nodes and
particle instances are seen as the renderer sees them. Only what the tracer models is exported; the
rest is named in ``Export.left_out`` (and in one warning). Units: Blender units are used as they are,
``unit_settings.scale_length`` is ignored (as Cycles ignores it for lighting), so it cannot change the
image. See docs/blender.md for the light-unit conversions.
"""

from __future__ import annotations

from dataclasses import replace

from .. import passes as render_passes, unmodelled
from ..tracer_link import tracer
from .camera import StereoEye, clip_range, convert_camera
from .exporter import SceneExporter
from .objects import matrix_of
from .reader import SceneReader
from .result import Export
from .settings import frame_size, render_settings

__all__ = ["Export", "SceneExporter", "StereoEye", "export_scene"]


def export_scene(depsgraph, camera_object=None, eye: StereoEye | None = None, preview: bool = False) -> Export:
    """Export what ``depsgraph`` (evaluated, e.g. the render's) shows through ``camera_object``
    (default: the scene's camera, evaluated), or through one ``eye`` of it in a stereo render; a
    ``preview`` (Blender's preview scene) with stand-ins for what is not a sphere (preview.py)."""
    scene = depsgraph.scene
    if camera_object is None and scene.camera is not None:
        camera_object = scene.camera.evaluated_get(depsgraph)
    if camera_object is None:
        raise tracer.SceneError("the scene has no camera (set Scene > Camera)")
    reader = SceneReader(matrix_of(camera_object.matrix_world)[:3, 3] if preview else None)
    reader.collect(depsgraph)
    exported = reader.export(scene)
    width, height = frame_size(scene.render)
    camera_warnings: list[str] = []
    camera = convert_camera(camera_object, scene.render, width, height, camera_warnings, eye)
    camera.clip_start, camera.clip_end = clip_range(camera_object.data, camera, width, height, exported.scene.spheres)
    settings = render_settings(scene, width, height, render_passes.tracer_passes(scene, depsgraph.view_layer))
    return replace(exported, scene=replace(exported.scene, camera=camera).validate(), settings=settings,
                   found=exported.found + camera_warnings,
                   unmodelled=(unmodelled.light_linking(depsgraph.objects)
                               + unmodelled.render_features(scene.render, depsgraph.view_layer)))
