"""A camera's clip range against the spheres it sees: whether the range cuts one, so that a camera
clips only where clipping shows (every camera ray of a clipping camera costs a little more)."""

from __future__ import annotations

import numpy as np

from .scene import Camera, Spheres


def clip_cuts(camera: Camera, clip_start: float, clip_end: float, width: int, height: int,
              spheres: Spheres) -> bool:
    """Whether the clip range ``clip_start`` to ``clip_end`` of ``camera`` (rendering a ``width`` x
    ``height`` frame) cuts a sphere of ``spheres`` that the camera sees.
    A perspective camera sees no point of a sphere farther than its tangent length sqrt(d² - r²), and its
    near clip rectangle lies within clip start × sqrt(1 + hx² + hy²) of the eye."""
    if len(spheres) == 0:
        return False
    offset = spheres.centers - camera.position
    distance, radii = np.sqrt(np.einsum("ij,ij->i", offset, offset)), spheres.radii   # einsum: no (N, 3) square
    depth = offset @ camera.basis()[2]
    if camera.projection == "perspective":
        hx, hy = camera.half_extent(width, height)
        outside = distance > radii
        near = outside & (depth + radii > 0.0) & (distance - radii < clip_start * np.sqrt(1.0 + hx * hx + hy * hy))
        far = outside & (np.sqrt(np.maximum(distance ** 2 - radii ** 2, 0.0)) > clip_end)
    else:
        near, far = (depth - radii < clip_start) & (depth + radii > 0.0), depth + radii > clip_end
    return bool((near | far).any())


def clip_where_it_cuts(camera: Camera, clip_start: float, clip_end: float, width: int, height: int,
                       spheres: Spheres) -> tuple[float, float | None]:
    """The clip range ``camera`` renders with: ``(clip_start, clip_end)`` where it cuts a sphere the camera
    sees (:func:`clip_cuts`), else none, ``(0.0, None)``."""
    if clip_cuts(camera, clip_start, clip_end, width, height, spheres):
        return float(clip_start), float(clip_end)
    return 0.0, None
