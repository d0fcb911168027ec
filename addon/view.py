"""A 3D view's camera as the tracer's: Blender's view and window matrices -> ``tracer.Camera`` and the
frame the viewport renders (region size / pixel size, the render border as a region of it).

Pure numpy, no ``bpy``, so it is checked headless against ``bpy_extras.view3d_utils``. With V the view
matrix and P the window matrix (OpenGL conventions), a perspective view sees x/-z = (x_ndc + P[0][2]) /
P[0][0] and an orthographic one x = (x_ndc - P[0][3]) / P[0][0]; in camera view P already holds the
camera zoom and offset, the lens shift and the sensor fit, so one conversion serves every view.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .tracer_link import tracer


class ViewParameters(NamedTuple):
    """What the tracer needs of one 3D view region, read once per ``view_draw``."""
    view_matrix: np.ndarray      # (4, 4) world -> view
    window_matrix: np.ndarray    # (4, 4) view -> clip
    is_perspective: bool
    in_camera: bool              # looking through the scene camera (then rays start at the camera)
    region_size: tuple[int, int]
    pixel_size: int              # Blender's viewport resolution divider (get_preview_pixel_size)
    border: tuple[float, float, float, float] | None   # (min x, min y, max x, max y) region fractions

    def frame_size(self) -> tuple[int, int]:
        """The rendered frame: the region at 1 / pixel size, rounded up (drawn from the region's
        bottom-left corner, so a partial last pixel overhangs the region's top and right edges)."""
        width, height = self.region_size
        return -(-width // self.pixel_size), -(-height // self.pixel_size)


def view_camera(view: ViewParameters) -> "tracer.Camera":
    """The tracer camera whose rays through the frame's pixels are the view's rays through the same
    points of the region."""
    inverse = np.linalg.inv(view.view_matrix)
    eye, up, forward = inverse[:3, 3], inverse[:3, 1], -inverse[:3, 2]
    p = view.window_matrix
    frame_width, frame_height = view.frame_size()
    # The frame spans scale x the region (its overhang) from the region's bottom-left corner.
    scale = np.array([frame_width, frame_height], dtype=np.float64) * view.pixel_size / view.region_size
    focal = np.array([p[0, 0], p[1, 1]])
    half = scale / focal
    if view.is_perspective:
        center = (scale - 1.0 + np.array([p[0, 2], p[1, 2]])) / focal
        camera = tracer.Camera(position=eye, forward=forward, up=up, projection="perspective",
                               fov_deg=math.degrees(2.0 * math.atan(half[0])), fov_axis="horizontal")
    else:
        center = (scale - 1.0 - np.array([p[0, 3], p[1, 3]])) / focal
        position = eye
        if not view.in_camera:   # a free orthographic view also sees what lies behind its eye
            near = (-1.0 - p[2, 3]) / p[2, 2]   # view-space z of the near clip plane (NDC z = -1)
            position = eye - forward * near
        camera = tracer.Camera(position=position, forward=forward, up=up, projection="orthographic",
                               ortho_scale=2.0 * half[0], fov_axis="horizontal")
    camera.shift = center / (2.0 * half.max())
    return camera


def border_region(view: ViewParameters) -> tuple[int, int, int, int] | None:
    """The border as the tracer's region (x, y, width, height from the frame's top-left), or None."""
    if view.border is None:
        return None
    frame_width, frame_height = view.frame_size()
    (region_width, region_height), size = view.region_size, view.pixel_size
    min_x, min_y, max_x, max_y = view.border
    x0 = min(max(int(math.floor(min_x * region_width / size)), 0), frame_width - 1)
    x1 = min(max(int(math.ceil(max_x * region_width / size)), x0 + 1), frame_width)
    y0 = min(max(int(math.floor(min_y * region_height / size)), 0), frame_height - 1)
    y1 = min(max(int(math.ceil(max_y * region_height / size)), y0 + 1), frame_height)
    if (x0, y0, x1, y1) == (0, 0, frame_width, frame_height):
        return None
    return x0, frame_height - y1, x1 - x0, y1 - y0


def camera_frame_border(view: ViewParameters, frame_corners: np.ndarray,
                        border: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Camera view: the render border (fractions of the camera frame) as fractions of the region.
    ``frame_corners`` (4, 3): the camera frame's corners in world space."""
    clip = np.c_[frame_corners, np.ones(4)] @ (view.window_matrix @ view.view_matrix).T
    ndc = clip[:, :2] / clip[:, 3:4]
    low, high = (ndc.min(axis=0) + 1.0) / 2.0, (ndc.max(axis=0) + 1.0) / 2.0
    min_x, min_y, max_x, max_y = border
    return (low[0] + min_x * (high[0] - low[0]), low[1] + min_y * (high[1] - low[1]),
            low[0] + max_x * (high[0] - low[0]), low[1] + max_y * (high[1] - low[1]))
