"""Material, world and light previews (``bl_use_preview``): Blender's preview scene as the tracer shows it.

Blender renders a preview from a scene of its own (preview.blend): the edited material on a preview
object, two area lights, its world (or the user's), and a checkered floor plane. The tracer keeps the
lights and the world as they are, and stands in for what it cannot model, since a preview must never be
empty:

* the floor, a plane, becomes a sphere so large that it is flat where the camera sees it, tangent to the
  plane at its centre on the camera's side (its checker texture reads as the mean of its two colours, as
  everywhere). Without it, glass and mirrors have only the world to refract and reflect, and the preview
  of a glass material is a uniform box: what users saw before. In icons Blender hides the floor from
  camera rays (its material's Alpha is linked: 1 − Is Camera Ray); so does the tracer;
* a preview shape that is not a sphere (cube, monkey, hair, shader ball, cloth, fluid) is shown as the
  sphere of its bounding box, with its material.
"""

from __future__ import annotations

import numpy as np

from .tracer_link import tracer

FLOOR_RADIUS_PER_SIZE = 1000.0   # the floor sphere's radius over the plane's half diagonal: its sag at the
                                 # plane's edge is 1/2000 of the plane's size
PLANE_TOLERANCE = 1e-5           # relative: how far a floor's vertices may lie off their plane


def floor_sphere(world_vertices: np.ndarray, camera_position: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The sphere that stands in for a planar floor (world-space vertices (n, 3)) seen from
    ``camera_position``: (centre, radius), or None where the vertices are not one plane facing the camera."""
    if len(world_vertices) < 3:
        return None
    center = world_vertices.mean(axis=0)
    offsets = world_vertices - center
    half_diagonal = float(np.linalg.norm(offsets, axis=1).max())
    if half_diagonal == 0.0:
        return None
    normal = np.linalg.svd(offsets)[2][2]       # the direction the vertices spread least along
    if np.abs(offsets @ normal).max() > PLANE_TOLERANCE * half_diagonal:
        return None
    side = float((camera_position - center) @ normal)
    if side == 0.0:
        return None
    radius = FLOOR_RADIUS_PER_SIZE * half_diagonal
    return center - np.sign(side) * normal * radius, radius


def floor_tags(material) -> int:
    """The floor's ray visibility: hidden from camera rays where its material's Alpha is linked (Blender's
    icon floor), visible to every ray otherwise."""
    node_tree = getattr(material, "node_tree", None)
    hidden = node_tree is not None and any(link.to_socket.name == "Alpha" for link in node_tree.links)
    return tracer.VISIBLE_TO_ALL - (tracer.VISIBILITY_BITS["camera"] if hidden else 0)


def bounding_sphere(obj, matrix: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The sphere of an object's world-space bounding box (touching the box's faces along its longest
    axis), or None for an empty box."""
    corners = np.array([tuple(corner) for corner in obj.bound_box], dtype=np.float64)
    world = corners @ matrix[:3, :3].T + matrix[:3, 3]
    low, high = world.min(axis=0), world.max(axis=0)
    radius = float((high - low).max()) / 2.0
    return ((low + high) / 2.0, radius) if radius > 0.0 else None
