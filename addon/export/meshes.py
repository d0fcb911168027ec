"""Spheres from meshes: a closed mesh whose connected pieces are each a sphere (a UV or ico sphere,
smoothed or not, arrayed or realised) is that many spheres; anything else is not a sphere."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SPHERE_TOLERANCE = 1e-3      # relative spread of vertex distances of vertices on one sphere (its radius is theirs)
SMOOTHED_SPHERE_TOLERANCE = 0.015   # ... of a smoothed sphere (see mesh_spheres)
MIN_SPHERE_VERTICES = 12


def read(collection, attribute: str, dtype, width: int = 1) -> np.ndarray:
    """One property of every item of a Blender collection, as one foreach_get."""
    values = np.empty(len(collection) * width, dtype=dtype)
    collection.foreach_get(attribute, values)
    return values.reshape(-1, width) if width > 1 else values


def _mesh_values(mesh, layer: str, collection: str, prop: str, dtype, width: int = 1) -> np.ndarray:
    """A value of every vertex, edge or corner of ``mesh``: from its attribute ``layer`` (since Blender
    4.0 a mesh keeps its topology in ".corner_vert", ".corner_edge" and ".edge_verts", which foreach_get
    copies some 30 times faster), else from the property ``prop`` of ``mesh.<collection>``, item by item."""
    attribute = mesh.attributes.get(layer)
    if attribute is None:
        return read(getattr(mesh, collection), prop, dtype, width)
    return read(attribute.data, "vector" if width == 3 else "value", dtype, width)


@dataclass
class MeshSpheres:
    """The spheres a mesh is made of, one per connected piece, in the mesh's space."""
    centers: np.ndarray          # (k, 3)
    radii: np.ndarray            # (k,)
    slots: np.ndarray            # (k,) the material slot of each piece's faces (the lowest where they differ)
    mixed: bool                  # whether a piece's faces use several material slots


def mesh_spheres(mesh) -> MeshSpheres | str:
    """The spheres ``mesh`` is made of, or why it is not ("" for an empty mesh, which shows nothing).

    Accepted: a closed mesh (every edge used by exactly two faces: a sphere with faces deleted, a half
    sphere, is not) whose connected pieces (one for a plain sphere; several from an Array modifier or
    Realize Instances) are each a sphere: at least 12 vertices, spanning at least 1.5 r on every axis
    (not a ring, not a cube's corners), their distances from the centre of the piece's bounds spreading
    by at most 1.5% of the largest. Vertices within 0.1% lie on one sphere, whose radius is taken. Beyond,
    the piece is a smoothed sphere: Subdivision Surface (Catmull-Clark, levels 1-3) pulls a UV sphere's
    poles in more than its equator, spreading Blender's default 32 x 16 UV sphere by 1.04% (64 x 32:
    0.29%; ico spheres of 1-4 subdivisions: at most 1.23%), while a smoothed cube spreads 3.06% (and a
    24 x 12 UV sphere 1.72%, a 16 x 8 one 3.38%: left out). Its radius is that of the sphere of equal
    surface area, which by Cauchy's formula has the same silhouette area averaged over all views
    (against Cycles: tests/addon/test_addon_spheres.py). The price: an ellipsoid with axes within 1.5%
    of each other is taken for a sphere."""
    n = len(mesh.vertices)
    if n < MIN_SPHERE_VERTICES:
        return f"mesh, {n} vertices, not a sphere" if n else ""
    if len(mesh.polygons) == 0:
        return "mesh, no faces, not a sphere"
    corner_edges = _mesh_values(mesh, ".corner_edge", "loops", "edge_index", np.int32)
    if np.any(np.bincount(corner_edges, minlength=len(mesh.edges)) != 2):
        return "mesh, open (edges of one face: an uncapped tube, a sphere with faces deleted), not a closed sphere"
    piece = connected_pieces(n, _mesh_values(mesh, ".edge_verts", "edges", "vertices", np.int32, 2))
    corner_vertices = _mesh_values(mesh, ".corner_vert", "loops", "vertex_index", np.int32)
    face_piece = piece[corner_vertices[read(mesh.polygons, "loop_start", np.int32)]]
    count = int(piece.max()) + 1
    areas = np.bincount(face_piece, weights=read(mesh.polygons, "area", np.float32), minlength=count)
    co = read(mesh.attributes["position"].data, "vector", np.float32, 3).astype(np.float64)
    centers, radii, is_sphere = piece_spheres(co, piece, areas)
    if not is_sphere.all():
        not_round = int(count - is_sphere.sum())
        return "mesh, not a sphere" if count == 1 else f"mesh of {count} pieces, {not_round} not a sphere"
    slot_layer = mesh.attributes.get("material_index")   # none where every face has slot 0
    slots = np.zeros(len(face_piece), np.int32) if slot_layer is None else read(slot_layer.data, "value", np.int32)
    lowest, highest = np.full(count, np.iinfo(np.int32).max), np.zeros(count, dtype=np.int32)
    np.minimum.at(lowest, face_piece, slots)
    np.maximum.at(highest, face_piece, slots)
    return MeshSpheres(centers, radii, lowest, bool(np.any(lowest != highest)))


def connected_pieces(vertex_count: int, edges: np.ndarray) -> np.ndarray:
    """Each vertex's connected piece, numbered 0..k-1, over the (m, 2) edge array: each round hooks every
    root onto the lowest root an edge joins it to, then lets every vertex jump to its root's root until
    it points at a root; a handful of rounds for a mesh, each a few numpy passes over its edges."""
    root = np.arange(vertex_count)
    while True:
        a, b = root[edges[:, 0]], root[edges[:, 1]]
        apart = a != b
        if not apart.any():
            return np.unique(root, return_inverse=True)[1]
        np.minimum.at(root, np.maximum(a, b)[apart], np.minimum(a, b)[apart])
        while True:
            above = root[root]
            if np.array_equal(above, root):
                break
            root = above


def piece_spheres(co: np.ndarray, piece: np.ndarray, areas: np.ndarray):
    """Per piece of the vertices ``co``: the centre of its bounds, its radius and whether it is round
    (the tests of :func:`mesh_spheres`), from its vertices and ``areas``, its surface area."""
    order = np.argsort(piece, kind="stable")
    co, piece = co[order], piece[order]
    starts = np.flatnonzero(np.r_[True, piece[1:] != piece[:-1]])
    low, high = np.minimum.reduceat(co, starts), np.maximum.reduceat(co, starts)
    centers = (low + high) / 2.0
    distances = np.linalg.norm(co - centers[piece], axis=1)
    far, near = np.maximum.reduceat(distances, starts), np.minimum.reduceat(distances, starts)
    spread = far - near
    is_sphere = ((np.diff(np.r_[starts, len(co)]) >= MIN_SPHERE_VERTICES) & (far > 0)
                 & (spread <= SMOOTHED_SPHERE_TOLERANCE * far) & np.all(high - low >= 1.5 * far[:, None], axis=1))
    exact = spread <= SPHERE_TOLERANCE * far
    # An exact sphere's vertices are float32 roundings of one centre and radius: those with the fewest
    # digits within the rounding's spread, so that a scale of 1e9 does not carry 1e-7 of rounding into
    # hundreds of units (a mesh ground's top would stand above the camera).
    centers = np.where(exact[:, None], shortest_decimal(centers - spread[:, None] / 2, centers + spread[:, None] / 2),
                       centers)
    radii = np.where(exact, shortest_decimal(near, far), np.sqrt(areas / (4.0 * math.pi)))
    return centers, radii, is_sphere


def shortest_decimal(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Elementwise, the number with the fewest significant decimal digits in [low, high] (their midpoint
    where none of up to 9 digits lies there)."""
    middle = (low + high) / 2.0
    found = (low <= 0.0) & (high >= 0.0)
    result = np.where(found, 0.0, middle)
    magnitude = np.floor(np.log10(np.maximum(np.maximum(np.abs(low), np.abs(high)), 1e-300)))
    for digits in range(1, 10):
        scale = 10.0 ** (digits - 1 - magnitude)
        candidate = np.round(middle * scale) / scale
        fits = ~found & (candidate >= low) & (candidate <= high)
        result = np.where(fits, candidate, result)
        found |= fits
    return result

