"""tracer/clipping.py: a camera clips only where its clip range cuts a sphere it sees, against hand-worked
cases of each bound (a camera at the origin looking along +y, a square frame)."""

import math

import numpy as np
import pytest

from tracer import Camera, Spheres, clip_where_it_cuts
from tracer.clipping import clip_cuts


def camera(projection="perspective") -> Camera:
    # fov 90 degrees: half extents 1 x 1 on the image plane, so the near rectangle's corner lies at
    # clip start x sqrt(3) from the eye.
    return Camera(position=np.zeros(3), forward=np.array([0.0, 1.0, 0.0]), projection=projection, fov_deg=90.0,
                  ortho_scale=4.0)


def spheres(*spheres) -> Spheres:
    return Spheres(np.array([center for center, _ in spheres], dtype=np.float64).reshape(-1, 3),
                   np.array([radius for _, radius in spheres], dtype=np.float64), np.zeros(len(spheres), np.int64))


@pytest.mark.parametrize("sphere, start, end, cuts", [
    (((0, 10, 0), 1.0), 0.1, 20.0, False),    # well inside the range
    (((0, 10, 0), 1.0), 0.1, 9.5, True),      # its tangent length sqrt(99) = 9.95 reaches past the end
    (((0, 10, 0), 6.0), 0.1, 8.5, False),     # centre beyond the end, but no point seen farther than 8
    (((0, 10, 0), 6.0), 0.1, 7.9, True),
    (((0, 2, 0), 1.0), 0.5, 20.0, False),     # nearest point 1 m away, the near rectangle within 0.87 m
    (((0, 2, 0), 1.0), 0.6, 20.0, True),      # ... within 1.04 m
    (((0, -2, 0), 1.0), 0.6, 20.0, False),    # behind the camera: not seen
    (((0, 0, 0), 50.0), 0.6, 20.0, False),    # the camera inside (a sky): never cut
])
def test_a_perspective_camera_clips_where_its_range_cuts_a_sphere(sphere, start, end, cuts):
    assert clip_cuts(camera(), start, end, 64, 64, spheres(sphere)) is cuts
    assert clip_where_it_cuts(camera(), start, end, 64, 64, spheres(sphere)) == ((start, end) if cuts else (0.0, None))


@pytest.mark.parametrize("sphere, start, end, cuts", [
    (((0, 10, 0), 1.0), 0.1, 11.5, False),    # depths 9 to 11
    (((0, 10, 0), 1.0), 0.1, 10.5, True),
    (((0, 10, 0), 1.0), 9.5, 20.0, True),
    (((0, -5, 0), 1.0), 0.1, 20.0, False),    # wholly behind the view plane
])
def test_an_orthographic_camera_clips_by_depth(sphere, start, end, cuts):
    assert clip_cuts(camera("orthographic"), start, end, 64, 64, spheres(sphere)) is cuts


def test_no_spheres_are_never_cut():
    assert clip_where_it_cuts(camera(), 0.1, 1.0, 64, 64, spheres()) == (0.0, None)


def test_the_near_bound_follows_the_frame_corner():
    """The near rectangle's corner lies sqrt(1 + hx² + hy²) clip starts from the eye: a sphere whose
    nearest point is 1 m away is cut from clip start 1/sqrt(3) on in a square frame, 1/sqrt(6) in a frame
    twice as tall (hx 1, hy 2), and not just short of those."""
    sphere = spheres(((0, 2, 0), 1.0))
    tall = camera()
    tall.fov_axis = "horizontal"
    for view, width, height, corner in ((camera(), 64, 64, math.sqrt(3.0)), (tall, 64, 128, math.sqrt(6.0))):
        assert not clip_cuts(view, 0.999 / corner, 20.0, width, height, sphere)
        assert clip_cuts(view, 1.001 / corner, 20.0, width, height, sphere)
