"""Blender's camera -> the tracer's: placement, projection, lens shift, depth of field, and the clip
range where it cuts a sphere (tracer.clip_where_it_cuts), for F12 and the viewport's camera view alike."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..tracer_link import tracer
from .objects import matrix_of


def focus_distance(data, position: np.ndarray, forward: np.ndarray) -> float:
    dof = data.dof
    target = dof.focus_object
    if target is not None:
        location = np.array(target.matrix_world.translation, dtype=np.float64)
        return max(float((location - position) @ forward), 1e-4)
    return max(float(dof.focus_distance), 1e-4)


def apply_depth_of_field(camera_object, camera: "tracer.Camera", warnings: list) -> None:
    """Give ``camera``, placed as ``camera_object`` (or one view of it), the thin lens of its depth of
    field where that is on: an aperture radius and a focus distance."""
    data = camera_object.data
    if not data.dof.use_dof:
        return
    if camera.projection != "perspective":
        warnings.append("camera: depth of field needs a perspective camera; ignored")
        return
    fstop = max(float(data.dof.aperture_fstop), 1e-5)
    if data.dof.aperture_blades >= 3:
        warnings.append("camera: polygonal bokeh (aperture blades) is not modelled; round aperture used")
    camera.aperture_radius = data.lens * 1e-3 / (2.0 * fstop)
    camera.focus_distance = focus_distance(data, camera.position, camera.forward)


def clip_range(camera_data, camera: "tracer.Camera", width: int, height: int,
               spheres: "tracer.Spheres") -> tuple[float, float | None]:
    """The clip range ``camera`` renders with: that of Blender's ``camera_data`` where it cuts one of
    ``spheres`` (tracer.clip_where_it_cuts), else none."""
    return tracer.clip_where_it_cuts(camera, camera_data.clip_start, camera_data.clip_end, width, height, spheres)


class StereoEye(NamedTuple):
    """The camera of one view of a stereo or multiview render, as Blender places it for the view
    (RenderEngine.camera_model_matrix and camera_shift_x): a world matrix and a horizontal lens shift."""
    matrix: np.ndarray
    shift_x: float


def camera_axes(camera_object, eye: StereoEye | None = None) -> np.ndarray:
    """The camera's world matrix (the eye's, for one view of a stereo render) with unit axes; a
    SceneError naming the camera where its scale is 0 along an axis or its axes lie in one plane (Cycles
    renders a black frame through such a camera)."""
    matrix = matrix_of(camera_object.matrix_world) if eye is None else np.array(eye.matrix, dtype=np.float64)
    lengths = np.linalg.norm(matrix[:3, :3], axis=0)
    if np.all(lengths > 0):
        matrix[:3, :3] /= lengths
        if abs(np.linalg.det(matrix[:3, :3])) > 1e-6:
            return matrix
    raise tracer.SceneError(f"camera {camera_object.name!r} cannot see: its world scale "
                            f"({', '.join(f'{v:g}' for v in lengths)}) is 0 along an axis, or its axes lie in "
                            f"one plane; give it a non-zero Scale (Object Properties > Transform)")


def convert_camera(camera_object, render, width: int, height: int, warnings: list,
                   eye: StereoEye | None = None) -> "tracer.Camera":
    matrix = camera_axes(camera_object, eye)
    position = matrix[:3, 3].copy()
    forward = -matrix[:3, 2]
    up = matrix[:3, 1]
    data = camera_object.data
    x_aspect = render.pixel_aspect_x * width
    y_aspect = render.pixel_aspect_y * height
    if abs(render.pixel_aspect_x - render.pixel_aspect_y) > 1e-6:
        warnings.append("camera: non-square pixel aspect is not modelled (square pixels used)")
    fit = data.sensor_fit
    if fit == "AUTO":
        axis, sensor = ("horizontal" if x_aspect >= y_aspect else "vertical"), data.sensor_width
    elif fit == "HORIZONTAL":
        axis, sensor = "horizontal", data.sensor_width
    else:
        axis, sensor = "vertical", data.sensor_height
    kind = data.type
    if kind == "PANO":
        warnings.append("camera: panoramic cameras are not modelled; rendered as perspective")
        kind = "PERSP"
    camera = tracer.Camera(position=position, forward=forward, up=up, fov_axis=axis)
    if kind == "ORTHO":
        camera.projection = "orthographic"
        camera.ortho_scale = float(data.ortho_scale)
    else:
        camera.projection = "perspective"
        camera.fov_deg = math.degrees(2.0 * math.atan(sensor / (2.0 * data.lens)))
    # Blender's shift is in units of the sensor-fit side; the tracer's in units of the longer side.
    half = camera.half_extent(width, height)
    fit_extent = half[0] if axis == "horizontal" else half[1]
    ratio = fit_extent / max(half)
    shift_x = data.shift_x if eye is None else eye.shift_x
    camera.shift = np.array([shift_x * ratio, data.shift_y * ratio])
    apply_depth_of_field(camera_object, camera, warnings)
    return camera
