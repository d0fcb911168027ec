"""The evaluated depsgraph -> the tracer's scene model (spheres, lights, camera, world, settings).

Geometry comes from ``depsgraph.object_instances``, so collection instances, geometry-nodes and
particle instances are seen as the renderer sees them. Only what the tracer models is exported; the
rest is named in ``Export.left_out`` (and in one warning). Units: Blender units are used as they are,
``unit_settings.scale_length`` is ignored (as Cycles ignores it for lighting), so it cannot change the
image. See docs/blender.md for the light-unit conversions.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import materials as material_mapping, passes as render_passes, preview, unmodelled
from .report import left_out_message, left_out_summary, one_line_per_kind
from .tracer_link import tracer

SPHERE_TOLERANCE = 1e-3      # relative spread of vertex distances of vertices on one sphere (its radius is theirs)
SMOOTHED_SPHERE_TOLERANCE = 0.015   # ... of a smoothed sphere (see mesh_spheres)
SCALE_TOLERANCE = 1e-4       # relative: how uniform (and orthogonal) an instance's scale must be
MIN_SPHERE_VERTICES = 12
POINT_RADIUS = 0.01          # Cycles' radius for a point cloud without a radius attribute

IGNORED_TYPES = {"CAMERA", "EMPTY", "LIGHT_PROBE", "SPEAKER", "ARMATURE", "LATTICE"}
# Blender's object Ray Visibility -> the tracer's ray kinds (its mirror reflections are Cycles' glossy
# rays). Diffuse and volume rays do not occur in the tracer's model.
RAY_VISIBILITY = {"visible_camera": "camera", "visible_shadow": "shadow", "visible_glossy": "reflection",
                  "visible_transmission": "transmission"}


@dataclass
class Export:
    scene: "tracer.Scene"
    settings: "tracer.RenderSettings"
    warnings: list = field(default_factory=list)      # one line per kind (one_line_per_kind)
    left_out: list = field(default_factory=list)      # "Name (reason)", each object once
    left_out_summary: str = ""                        # the same grouped by reason, a few names each


# ---- spheres --------------------------------------------------------------------------------------

def _read(collection, attribute: str, dtype, width: int = 1) -> np.ndarray:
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
        return _read(getattr(mesh, collection), prop, dtype, width)
    return _read(attribute.data, "vector" if width == 3 else "value", dtype, width)


@dataclass
class MeshSpheres:
    """The spheres a mesh is made of, one per connected piece, in the mesh's space."""
    centres: np.ndarray          # (k, 3)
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
        return "mesh, open (faces deleted), not a closed sphere"
    piece = connected_pieces(n, _mesh_values(mesh, ".edge_verts", "edges", "vertices", np.int32, 2))
    corner_vertices = _mesh_values(mesh, ".corner_vert", "loops", "vertex_index", np.int32)
    face_piece = piece[corner_vertices[_read(mesh.polygons, "loop_start", np.int32)]]
    count = int(piece.max()) + 1
    areas = np.bincount(face_piece, weights=_read(mesh.polygons, "area", np.float32), minlength=count)
    co = _read(mesh.attributes["position"].data, "vector", np.float32, 3).astype(np.float64)
    centres, radii, is_sphere = piece_spheres(co, piece, areas)
    if not is_sphere.all():
        not_round = int(count - is_sphere.sum())
        return "mesh, not a sphere" if count == 1 else f"mesh of {count} pieces, {not_round} not a sphere"
    slot_layer = mesh.attributes.get("material_index")   # none where every face has slot 0
    slots = np.zeros(len(face_piece), np.int32) if slot_layer is None else _read(slot_layer.data, "value", np.int32)
    lowest, highest = np.full(count, np.iinfo(np.int32).max), np.zeros(count, dtype=np.int32)
    np.minimum.at(lowest, face_piece, slots)
    np.maximum.at(highest, face_piece, slots)
    return MeshSpheres(centres, radii, lowest, bool(np.any(lowest != highest)))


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
    centres = (low + high) / 2.0
    distances = np.linalg.norm(co - centres[piece], axis=1)
    far, near = np.maximum.reduceat(distances, starts), np.minimum.reduceat(distances, starts)
    spread = far - near
    is_sphere = ((np.diff(np.r_[starts, len(co)]) >= MIN_SPHERE_VERTICES) & (far > 0)
                 & (spread <= SMOOTHED_SPHERE_TOLERANCE * far) & np.all(high - low >= 1.5 * far[:, None], axis=1))
    exact = spread <= SPHERE_TOLERANCE * far
    # An exact sphere's vertices are float32 roundings of one centre and radius: those with the fewest
    # digits within the rounding's spread, so that a scale of 1e9 does not carry 1e-7 of rounding into
    # hundreds of units (a mesh ground's top would stand above the camera).
    centres = np.where(exact[:, None], shortest_decimal(centres - spread[:, None] / 2, centres + spread[:, None] / 2),
                       centres)
    radii = np.where(exact, shortest_decimal(near, far), np.sqrt(areas / (4.0 * math.pi)))
    return centres, radii, is_sphere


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


def point_cloud_points(cloud) -> tuple[np.ndarray, np.ndarray]:
    """A point cloud's (n, 3) positions and (n,) radii (POINT_RADIUS without a radius attribute, as in
    Cycles), each read in one foreach_get (n > 0: an empty point cloud has no position attribute)."""
    positions = _read(cloud.attributes["position"].data, "vector", np.float32, 3)
    radius = cloud.attributes.get("radius")
    if radius is None or radius.domain != "POINT" or radius.data_type != "FLOAT":
        return positions.astype(np.float64), np.full(len(positions), POINT_RADIUS)
    return positions.astype(np.float64), _read(radius.data, "value", np.float32).astype(np.float64)


def metaball_family(name: str) -> tuple[str, int]:
    """A metaball object's family and number, as Blender splits its name ("Ball.003" -> ("Ball", 3)).
    Blender draws a family as one surface through its lowest-numbered object, the basis, with the
    basis's threshold and material; each object adds its own elements under its own transform."""
    base, dot, number = name.rpartition(".")
    return (base, int(number)) if dot and number.isdigit() else (name, 0)


@dataclass
class MetaballObject:
    """What one metaball object adds to its family, read while its depsgraph instance is valid."""
    name: str
    matrix: np.ndarray
    balls: list              # (centre (3,), radius, stiffness) of each positive ball
    others: list             # the kinds of its other elements ("cube", "negative ball"): not modelled
    threshold: float
    material: object         # its first Blender material
    tags: ObjectTags

    @classmethod
    def read(cls, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> "MetaballObject":
        elements = obj.data.elements
        balls = [(np.array(e.co, dtype=np.float64), float(e.radius), float(e.stiffness)) for e in elements
                 if e.type == "BALL" and not e.use_negative]
        others = [f"negative {e.type.lower()}" if e.use_negative else e.type.lower() for e in elements
                  if e.type != "BALL" or e.use_negative]
        return cls(name, matrix, balls, others, float(obj.data.threshold), _object_material(obj), tags)


@dataclass(frozen=True)
class ObjectTags:
    """What a sphere takes from its object besides geometry and material: ray visibility (the tracer's
    VISIBILITY_BITS), holdout, and the object's pass index (the Object Index pass)."""
    visibility: int = tracer.VISIBLE_TO_ALL
    holdout: bool = False
    pass_index: int = 0

    @classmethod
    def of(cls, obj, *instancers) -> "ObjectTags":
        """The tags of an object seen through its instancers: hidden from a kind of ray where any of them
        is, as Cycles' instances inherit their instancer's visibility; the object's own pass index."""
        objects = (obj, *instancers)
        hidden = {tracer.VISIBILITY_BITS[kind] for o in objects for attribute, kind in RAY_VISIBILITY.items()
                  if not getattr(o, attribute, True)}
        return cls(tracer.VISIBLE_TO_ALL - sum(hidden), any(getattr(o, "is_holdout", False) for o in objects),
                   int(getattr(obj, "pass_index", 0)))


def uniform_scales(matrices: np.ndarray) -> np.ndarray:
    """The uniform scale of each (N, 4, 4) matrix's linear part (0 for a zero matrix); NaN where it is not
    rotation x uniform scale. One numpy pass for all of a scene's instances, since numpy's overhead per call
    is large next to the work for one instance."""
    linear = matrices[:, :3, :3]
    gram = np.einsum("nji,njk->nik", linear, linear)
    scale2 = np.trace(gram, axis1=1, axis2=2) / 3.0
    deviation = np.abs(gram - scale2[:, None, None] * np.eye(3)).max(axis=(1, 2))
    uniform = deviation <= 2 * SCALE_TOLERANCE * scale2
    return np.where(uniform, np.sqrt(scale2), np.nan)


def _matrix(m) -> np.ndarray:
    return np.array(m, dtype=np.float64)


def _object_material(obj):
    for slot in obj.material_slots:
        if slot.material is not None:
            return slot.material
    data = getattr(obj, "data", None)
    for material in getattr(data, "materials", []) or []:
        if material is not None:
            return material
    return None


def _object_materials(obj) -> list:
    """The object's materials by slot (its data's where it has no slots)."""
    materials = [slot.material for slot in obj.material_slots]
    return materials or list(getattr(getattr(obj, "data", None), "materials", None) or [])


def _slot_material(obj, slot: int):
    """The material of faces of material index ``slot``, clamped to the object's slots as
    Cycles clamps it; the object's first material where that slot is empty."""
    materials = _object_materials(obj)
    chosen = materials[min(max(slot, 0), len(materials) - 1)] if materials else None
    return chosen if chosen is not None else _object_material(obj)


# ---- lights ---------------------------------------------------------------------------------------

def light_colour(light) -> np.ndarray:
    colour = np.array(light.color[:3], dtype=np.float64)
    if getattr(light, "use_temperature", False):
        colour = colour * np.array(light.temperature_color[:3], dtype=np.float64)
    return colour


def light_power(light) -> float:
    """The light's power (W) or sun strength (W/m^2), with its exposure."""
    return float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))


def light_node_emission(light, name: str, warnings: list) -> np.ndarray:
    """What the light's node tree multiplies its colour by, as Cycles renders it: an Emission node on the
    Light Output with its inputs unlinked gives colour x strength (Blender 5.1 gives every light such a
    tree, white at strength 1, which is the plain light). Any other tree is warned about and 1 is used."""
    if not material_mapping.uses_nodes(light):
        return np.ones(3)
    output = material_mapping.output_node(light.node_tree, "light")
    node = material_mapping.surface_node(output)
    emission = node is not None and node.bl_idname == "ShaderNodeEmission"
    if emission and not any(node.inputs[s].is_linked for s in ("Color", "Strength")):
        return (np.array(node.inputs["Color"].default_value[:3], dtype=np.float64)
                * float(node.inputs["Strength"].default_value))
    warnings.append(f"light {name!r}: light node trees other than one Emission node are not modelled; "
                    f"colour and power used")
    return np.ones(3)


def light_left_out(light, matrix: np.ndarray, name: str) -> str | None:
    """Why the Blender light ``light`` under ``matrix`` is left out, as a warning in Blender's terms, or
    None. Cycles renders no light from a spot or area light with a zero scale or size, nor from a sun
    with a zero Z scale. (A negative power is a negative light, in Cycles and here.)"""
    axes = np.linalg.norm(matrix[:3, :3], axis=0)
    shaping_axes = {"SPOT": (0, 1, 2), "AREA": (0, 1, 2), "SUN": (2,)}.get(light.type, ())
    if any(axes[i] == 0 for i in shaping_axes):
        return (f"light {name!r}: scale ({', '.join(f'{a:g}' for a in axes)}) is 0 along an axis, so it "
                f"emits no light (as in Cycles); left out")
    if light.type == "AREA":
        size_y = light.size if light.shape in ("SQUARE", "DISK") else light.size_y
        if light.size == 0 or size_y == 0:
            return (f"light {name!r}: an area light of size {light.size:g} m × {size_y:g} m emits no light "
                    f"(as in Cycles); left out")
    return None


def convert_light(light, matrix: np.ndarray, name: str, warnings: list):
    """One Blender light under a world matrix -> one tracer light (or None, with a warning), casting
    shadows as its Cast Shadow says."""
    converted = _light_of_its_type(light, matrix, name, warnings)
    if converted is not None:
        converted.cast_shadow = bool(getattr(light, "use_shadow", True))
    return converted


def _light_of_its_type(light, matrix: np.ndarray, name: str, warnings: list):
    reason = light_left_out(light, matrix, name)
    if reason is not None:
        warnings.append(reason)
        return None
    position = matrix[:3, 3].copy()
    z_axis = matrix[:3, 2]      # lights shine along their local -Z (0 for a point light flattened along Z)
    direction = -z_axis / (np.linalg.norm(z_axis) or 1.0)
    colour = light_colour(light) * light_node_emission(light, name, warnings)
    power = light_power(light)
    for attribute, label in (("diffuse_factor", "diffuse"), ("specular_factor", "specular")):
        value = getattr(light, attribute, 1.0)
        if abs(value - 1.0) > 1e-6:
            warnings.append(f"light {name!r}: {label} factor {value:g} is not modelled (1 used)")
    if light.type == "POINT":
        return tracer.PointLight(position=position, color=colour, strength=power / (4 * math.pi),
                                 radius=float(light.shadow_soft_size))
    if light.type == "SPOT":
        # Spot Size reaches 180 degrees, which float32 radians put a hair above it.
        return tracer.SpotLight(position=position, direction=direction, color=colour,
                                strength=power / (4 * math.pi), radius=float(light.shadow_soft_size),
                                spot_angle_deg=min(math.degrees(float(light.spot_size)), 180.0),
                                blend=float(light.spot_blend))
    if light.type == "SUN":
        return tracer.SunLight(direction=direction, color=colour, strength=power,
                               angle_deg=min(math.degrees(float(light.angle)), 179.0))
    if light.type == "AREA":
        return area_light(light, matrix, name, colour, power, warnings)
    warnings.append(f"light {name!r}: type {light.type} is not supported")
    return None


def area_light(light, matrix: np.ndarray, name: str, colour: np.ndarray, power: float,
               warnings: list) -> "tracer.AreaLight":
    axis_u, axis_v = matrix[:3, 0], matrix[:3, 1]
    scale_u, scale_v = float(np.linalg.norm(axis_u)), float(np.linalg.norm(axis_v))
    size_u = float(light.size) * scale_u
    square = light.shape in ("SQUARE", "DISK")
    size_v = (float(light.size) if square else float(light.size_y)) * scale_v
    shape = "disk" if light.shape in ("DISK", "ELLIPSE") else "rectangle"
    area = size_u * size_v * (math.pi / 4 if shape == "disk" else 1.0)
    spread = float(getattr(light, "spread", math.pi))
    if spread < math.pi - 1e-4:
        warnings.append(f"light {name!r}: area light spread {math.degrees(spread):g} deg is not "
                        f"modelled (180 used)")
    if not getattr(light, "normalize", True):
        power *= area          # un-normalised: the power is per unit area
    # A one-sided Lambertian emitter of power P over area A has radiance P / (pi A) [W/(m^2 sr)]
    # (measured against Cycles: tests/addon/test_addon_cycles.py).
    return tracer.AreaLight(position=matrix[:3, 3].copy(), direction=-matrix[:3, 2], axis_u=axis_u / scale_u,
                            size=[size_u, size_v], shape=shape, color=colour, strength=power / (math.pi * area))


# ---- camera ---------------------------------------------------------------------------------------

def frame_size(render) -> tuple[int, int]:
    scale = render.resolution_percentage
    return max(1, render.resolution_x * scale // 100), max(1, render.resolution_y * scale // 100)


def border_region(render, width: int, height: int):
    """The border rectangle as Blender computes it, (x, y, w, h) from the top-left, or None."""
    if not render.use_border:
        return None
    def pixel(fraction, size):   # as Blender computes its border: float32 product, truncated
        return int(np.float32(fraction) * np.float32(size))

    xmin, xmax = pixel(render.border_min_x, width), pixel(render.border_max_x, width)
    ymin, ymax = pixel(render.border_min_y, height), pixel(render.border_max_y, height)
    if xmax - xmin < 1 or ymax - ymin < 1 or (xmin, ymin, xmax, ymax) == (0, 0, width, height):
        return None
    return (xmin, height - ymax, xmax - xmin, ymax - ymin)


def focus_distance(camera_object, data, position, forward) -> float:
    dof = data.dof
    target = dof.focus_object
    if target is not None:
        location = np.array(target.matrix_world.translation, dtype=np.float64)
        return max(float((location - position) @ forward), 1e-4)
    return max(float(dof.focus_distance), 1e-4)


def depth_of_field(camera_object, position: np.ndarray, forward: np.ndarray, warnings: list) -> tuple[float, float]:
    """The thin lens of a camera with depth of field on: (aperture radius, focus distance)."""
    data = camera_object.data
    fstop = max(float(data.dof.aperture_fstop), 1e-5)
    if data.dof.aperture_blades >= 3:
        warnings.append("camera: polygonal bokeh (aperture blades) is not modelled; round aperture used")
    return data.lens * 1e-3 / (2.0 * fstop), focus_distance(camera_object, data, position, forward)


class StereoEye(NamedTuple):
    """The camera of one view of a stereo or multiview render, as Blender places it for the view
    (RenderEngine.camera_model_matrix and camera_shift_x): a world matrix and a horizontal lens shift."""
    matrix: np.ndarray
    shift_x: float


def camera_axes(camera_object, eye: StereoEye | None = None) -> np.ndarray:
    """The camera's world matrix (the eye's, for one view of a stereo render) with unit axes; a
    SceneError naming the camera where its scale is 0 along an axis or its axes lie in one plane (Cycles
    renders a black frame through such a camera)."""
    matrix = _matrix(camera_object.matrix_world) if eye is None else np.array(eye.matrix, dtype=np.float64)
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
    if data.dof.use_dof:
        if camera.projection != "perspective":
            warnings.append("camera: depth of field needs a perspective camera; ignored")
        else:
            camera.aperture_radius, camera.focus_distance = depth_of_field(camera_object, position, forward,
                                                                           warnings)
    return camera


def clip_where_it_cuts(camera_data, camera, width: int, height: int, spheres) -> None:
    """Give the tracer's ``camera`` the clip range of Blender's ``camera_data`` where that range cuts a
    sphere the camera sees (F12 and the viewport's camera view alike): a clipping camera costs every camera
    ray a little, so one that cuts nothing does not clip."""
    if clip_cuts(camera_data, camera, width, height, spheres):
        camera.clip_start, camera.clip_end = float(camera_data.clip_start), float(camera_data.clip_end)


def clip_cuts(camera_data, camera, width: int, height: int, spheres) -> bool:
    """Whether the camera's clip range (``camera_data``, Blender's) cuts a sphere that the tracer's
    ``camera`` sees.
    A perspective camera sees no point of a sphere farther than its tangent length sqrt(d² - r²), and its
    near clip rectangle lies within clip start × sqrt(1 + hx² + hy²) of the eye."""
    if len(spheres) == 0:
        return False
    offset = spheres.centers - camera.position
    distance, radii = np.linalg.norm(offset, axis=1), spheres.radii
    depth = offset @ camera.basis()[2]
    start, end = camera_data.clip_start, camera_data.clip_end
    if camera.projection == "perspective":
        hx, hy = camera.half_extent(width, height)
        outside = distance > radii
        near = outside & (depth + radii > 0.0) & (distance - radii < start * np.sqrt(1.0 + hx * hx + hy * hy))
        far = outside & (np.sqrt(np.maximum(distance ** 2 - radii ** 2, 0.0)) > end)
    else:
        near, far = (depth - radii < start) & (depth + radii > 0.0), depth + radii > end
    return bool((near | far).any())


# ---- settings -------------------------------------------------------------------------------------

def render_settings(scene, width: int, height: int, passes: tuple[str, ...] = ()) -> "tracer.RenderSettings":
    """The engine's settings for a ``width`` x ``height`` frame and the tracer's render ``passes``."""
    props = scene.whitted_gl
    render = scene.render
    return tracer.RenderSettings(
        width=width, height=height, spp=int(props.samples), max_depth=int(props.max_depth),
        min_contribution=float(props.min_contribution), shadow_samples=int(props.shadow_samples),
        specular=props.specular_model.lower(), pixel_filter=props.pixel_filter.lower().replace("_", "-"),
        filter_width=max(float(render.filter_size), 0.01), tile_size=int(props.tile_size),
        adaptive_spp=int(props.adaptive_samples), adaptive_threshold=float(props.adaptive_threshold),
        region=border_region(render, width, height), passes=passes)


# ---- the whole scene ------------------------------------------------------------------------------

@dataclass
class SceneContent:
    """What the tracer models of a depsgraph, less the camera: the part a viewport keeps between edits."""
    spheres: "tracer.Spheres"
    materials: list
    lights: list
    world: "tracer.World"
    warnings: list          # one line per kind, the left-out objects' first
    left_out: list          # "Name (reason)", each object once
    left_out_summary: str = ""   # the left-out objects grouped by reason, a few names each


class SceneExporter:
    """Depsgraph -> :class:`SceneContent`, kept between calls as the viewport's export cache:
    :meth:`collect` reads every object instance, :meth:`move` only the objects that moved. It keeps no
    Blender data (a depsgraph lives for one call): just names and what was read from them."""

    def __init__(self, preview_camera: np.ndarray | None = None):
        self.preview_camera = preview_camera   # a preview's camera position: stand-ins for other shapes
        self.warnings: list[str] = []
        self.left_out: dict[str, str] = {}
        self.materials: list = []
        self.material_index: dict[str, int] = {}
        self.slot_index: dict[tuple[int, int], int] = {}   # (object pointer, slot) -> material index
        self.mesh_cache: dict[int, object] = {}
        # Spheres as placed: each one's instance matrix, local centre and radius, material and object name;
        # placed (and checked for a uniform scale) together at the end.
        self.matrices, self.local_centres, self.local_radii, self.sphere_materials, self.sphere_names = [], [], [], [], []
        self.sphere_tags: list[ObjectTags] = []
        # Point clouds' spheres, placed when read (a point cloud is never moved in place: not_movable), as
        # (world centres (n, 3), radii (n,), material indices (n,), tags) per cloud: too many to place one
        # by one.
        self.placed_points: list[tuple[np.ndarray, np.ndarray, np.ndarray, ObjectTags]] = []
        self.metaball_objects: list[MetaballObject] = []   # added per family once all are read
        self.lights: list = []
        # For move(): the sphere rows and the light of each object seen as itself (not as an instance),
        # and the objects that are instanced or instance others (moving them moves other objects' spheres).
        self.own_spheres: dict[str, list[int]] = {}
        self.own_light: dict[str, int] = {}
        self.not_movable: set[str] = set()

    def material(self, blender_material) -> int:
        key = blender_material.name_full if blender_material is not None else ""
        if key not in self.material_index:
            self.material_index[key] = len(self.materials)
            self.materials.append(material_mapping.convert_material(blender_material, self.warnings))
        return self.material_index[key]

    def leave_out(self, name: str, reason: str) -> None:
        self.left_out.setdefault(name, reason)

    def slot_materials(self, obj, slots: np.ndarray) -> np.ndarray:
        """The material indices of the object's material ``slots`` (an array), each converted once; an
        object's slots are looked up once too (the instances of one object share them)."""
        def index(slot: int) -> int:
            key = (obj.as_pointer(), slot)
            if key not in self.slot_index:
                self.slot_index[key] = self.material(_slot_material(obj, slot))
            return self.slot_index[key]

        if len(slots) == 1:   # one piece: most meshes
            return np.array([index(int(slots[0]))], dtype=np.int64)
        distinct, inverse = np.unique(slots, return_inverse=True)
        return np.array([index(int(slot)) for slot in distinct], dtype=np.int64)[inverse.reshape(-1)]

    def add_mesh(self, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> None:
        mesh = obj.data
        key = mesh.as_pointer()
        if key not in self.mesh_cache:
            self.mesh_cache[key] = mesh_spheres(mesh)
        spheres = self.mesh_cache[key]
        if isinstance(spheres, str):
            if spheres and not self.add_stand_in(obj, name, matrix, tags):
                self.leave_out(name, spheres)   # an empty mesh (an instancer's own geometry) shows nothing
            return
        if spheres.mixed and len({m.name_full for m in _object_materials(obj) if m is not None}) > 1:
            self.warnings.append(f"object {name!r}: several materials on one sphere; the first is used")
        for centre, radius, material in zip(spheres.centres, spheres.radii, self.slot_materials(obj, spheres.slots)):
            self.add_sphere(matrix, centre, float(radius), int(material), name, tags)

    def add_stand_in(self, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> bool:
        """In a preview only: a floor plane as the floor sphere, any other shape as its bounding sphere
        (preview.py). False where there is no preview or no stand-in."""
        if self.preview_camera is None:
            return False
        material = _object_material(obj)
        floor = None
        if obj.type == "MESH":
            co = _read(obj.data.attributes["position"].data, "vector", np.float32, 3).astype(np.float64)
            floor = preview.floor_sphere(co @ matrix[:3, :3].T + matrix[:3, 3], self.preview_camera)
        if floor is not None:
            tags = ObjectTags(preview.floor_tags(material), tags.holdout, tags.pass_index)
        sphere = floor or preview.bounding_sphere(obj, matrix)
        if sphere is None:
            return False
        self.add_sphere(np.eye(4), sphere[0], sphere[1], self.material(material), name, tags)
        return True

    def add_sphere(self, matrix: np.ndarray, centre, radius: float, material: int, name: str,
                   tags: ObjectTags) -> None:
        self.sphere_tags.append(tags)
        self.matrices.append(matrix)
        self.local_centres.append(centre)
        self.local_radii.append(radius)
        self.sphere_materials.append(material)
        self.sphere_names.append(name)

    def add_point_cloud(self, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> None:
        """Every point of a point cloud as a sphere of its radius and the object's first material, as
        Cycles renders it (which ignores a material_index attribute there); points of radius 0 show
        nothing and are dropped."""
        if len(obj.data.points) == 0:
            return
        positions, radii = point_cloud_points(obj.data)
        scale = uniform_scales(matrix[None])[0]
        if not scale > 0:   # 0, or NaN: not a uniform scale
            self.leave_out(name, "point cloud at scale 0" if scale == 0 else "point cloud under a non-uniform scale")
            return
        shown = radii > 0
        material = self.material(_object_material(obj))
        self.placed_points.append((positions[shown] @ matrix[:3, :3].T + matrix[:3, 3], radii[shown] * scale,
                                   np.full(int(shown.sum()), material, dtype=np.int64), tags))

    def placed_spheres(self) -> tuple["tracer.Spheres", list]:
        """World-space spheres and the materials they use; spheres under a non-uniform scale or at scale 0
        (which Cycles renders as nothing) are left out."""
        matrices = np.array(self.matrices, dtype=np.float64).reshape(-1, 4, 4)
        scales = uniform_scales(matrices)
        keep = scales > 0
        names = np.array(self.sphere_names, dtype=object)
        for name in names[np.isnan(scales)]:
            self.leave_out(name, "sphere under a non-uniform scale")
        for name in names[scales == 0]:
            self.leave_out(name, "sphere at scale 0")
        centres = np.array(self.local_centres, dtype=np.float64).reshape(-1, 3)
        world = np.einsum("nij,nj->ni", matrices[:, :3, :3], centres) + matrices[:, :3, 3]
        radii = np.array(self.local_radii, dtype=np.float64) * scales
        materials = np.array(self.sphere_materials, dtype=np.int64)
        tags = [np.array([getattr(t, name) for t in self.sphere_tags], dtype=dtype)
                for name, dtype in (("visibility", np.int64), ("holdout", bool), ("pass_index", np.int64))]
        placed = [(world[keep], radii[keep], materials[keep], *(column[keep] for column in tags))]
        placed += [(c, r, m, np.full(len(r), t.visibility), np.full(len(r), t.holdout), np.full(len(r), t.pass_index))
                   for c, r, m, t in self.placed_points]
        columns = [np.concatenate(column) for column in zip(*placed)]
        used, materials = np.unique(columns[2], return_inverse=True)
        spheres = tracer.Spheres(columns[0], columns[1], materials.reshape(-1),
                                 *tracer.sphere_tags_or_none(*columns[3:]))
        return spheres, [self.materials[i] for i in used]

    def add_metaballs(self) -> None:
        """The metaball objects read, family by family (:func:`metaball_family`)."""
        families: dict[str, list[MetaballObject]] = {}
        for member in self.metaball_objects:
            families.setdefault(metaball_family(member.name)[0], []).append(member)
        for members in families.values():
            basis = min(members, key=lambda member: metaball_family(member.name)[1])
            material = self.material(basis.material)
            for member in members:
                self.add_metaball(member, basis.threshold, material)
            notes = []
            others = Counter(kind for member in members for kind in member.others)
            if others:
                notes.append(", ".join(f"{count} {kind} element{'s' * (count > 1)}" for kind, count in
                                       sorted(others.items())) + " not modelled (only balls are)")
            if sum(len(member.balls) for member in members) > 1:
                notes.append("balls are rendered as separate spheres (no blending)")
            if notes:   # one line for the family, whatever it holds
                self.warnings.append(f"metaball {basis.name!r}: {'; '.join(notes)}")

    def add_metaball(self, member: MetaballObject, threshold: float, material: int) -> None:
        if np.isnan(uniform_scales(member.matrix[None]))[0]:
            self.leave_out(member.name, "metaball under a non-uniform scale")
            return
        if not member.balls:
            self.leave_out(member.name, "metaball without ball elements")
            return
        for centre, radius, stiffness in member.balls:
            if stiffness > threshold:
                # An isolated ball's field s (1 - d^2/R^2)^3 equals the threshold at this distance.
                surface = radius * math.sqrt(1.0 - (threshold / stiffness) ** (1.0 / 3.0))
                self.add_sphere(member.matrix, centre, surface, material, member.name, member.tags)

    def collect(self, depsgraph) -> None:
        """Read every object instance ``depsgraph`` shows (after :meth:`__init__`: once per exporter)."""
        for instance in depsgraph.object_instances:
            self.add_instance(instance)
        self.add_metaballs()

    def add_instance(self, instance) -> None:
        obj = instance.object
        kind = obj.type
        if kind in IGNORED_TYPES or (hasattr(instance, "show_self") and not instance.show_self):
            return
        original = obj.original if obj.original is not None else obj
        name = original.name
        if instance.is_instance:
            self.not_movable.update((name, instance.parent.original.name))
        elif kind not in ("MESH", "LIGHT"):
            self.not_movable.add(name)
        matrix = _matrix(instance.matrix_world)
        tags = ObjectTags.of(obj, instance.parent) if instance.is_instance else ObjectTags.of(obj)
        if kind == "LIGHT":
            light = convert_light(obj.data, matrix, name, self.warnings)
            if light is None:
                self.not_movable.add(name)   # moved, it may light again: collect it again
            else:
                if not instance.is_instance:
                    self.own_light[name] = len(self.lights)
                self.lights.append(light)
        elif kind == "META":
            self.metaball_objects.append(MetaballObject.read(obj, name, matrix, tags))
        elif kind == "MESH" and original.type == "META":
            self.not_movable.add(name)   # a metaball family's surface: its objects' balls are the spheres
        elif kind == "MESH":
            first = len(self.matrices)
            self.add_mesh(obj, name, matrix, tags)
            if len(self.matrices) > first and not instance.is_instance:
                self.own_spheres.setdefault(name, []).extend(range(first, len(self.matrices)))
        elif kind == "POINTCLOUD":
            self.add_point_cloud(obj, name, matrix, tags)
        elif not self.add_stand_in(obj, name, matrix, tags):
            self.leave_out(name, kind.lower().replace("_", " "))

    def move(self, depsgraph, names) -> bool:
        """Take the new transforms of the objects ``names`` (each seen as itself: a sphere or a light);
        False, with nothing changed, when one of them is not such an object, or is a light that its new
        transform leaves out (collect again)."""
        objects = {name: depsgraph.objects.get(name) for name in names}
        if any(obj is None or name in self.not_movable or obj.is_instancer for name, obj in objects.items()):
            return False
        matrices = {name: _matrix(obj.matrix_world) for name, obj in objects.items()}
        lights = {name: convert_light(objects[name].data, matrices[name], name, [])
                  for name in matrices if name in self.own_light}
        if None in lights.values():
            return False
        for name, matrix in matrices.items():
            for row in self.own_spheres.get(name, ()):
                self.matrices[row] = matrix
        for name, light in lights.items():
            self.lights[self.own_light[name]] = light
        return True

    def content(self, scene) -> SceneContent:
        world = tracer.World(background=material_mapping.world_background(scene.world, self.warnings),
                             **material_mapping.world_mist(scene.world))
        spheres, materials = self.placed_spheres()
        left_out = [f"{name} ({reason})" for name, reason in sorted(self.left_out.items())]
        warnings = one_line_per_kind(self.warnings)
        if left_out:
            warnings.insert(0, left_out_message(self.left_out))
        return SceneContent(spheres, materials, list(self.lights), world, warnings, left_out,
                            left_out_summary(self.left_out))


def export_scene(depsgraph, camera_object=None, eye: StereoEye | None = None, preview: bool = False) -> Export:
    """Export what ``depsgraph`` (evaluated, e.g. the render's) shows through ``camera_object``
    (default: the scene's camera, evaluated), or through one ``eye`` of it in a stereo render; a
    ``preview`` (Blender's preview scene) with stand-ins for what is not a sphere (preview.py)."""
    scene = depsgraph.scene
    if camera_object is None and scene.camera is not None:
        camera_object = scene.camera.evaluated_get(depsgraph)
    if camera_object is None:
        raise tracer.SceneError("the scene has no camera (set Scene > Camera)")
    exporter = SceneExporter(_matrix(camera_object.matrix_world)[:3, 3] if preview else None)
    exporter.collect(depsgraph)
    content = exporter.content(scene)
    width, height = frame_size(scene.render)
    camera = convert_camera(camera_object, scene.render, width, height, content.warnings, eye)
    clip_where_it_cuts(camera_object.data, camera, width, height, content.spheres)
    tracer_scene = tracer.Scene(camera=camera, spheres=content.spheres, materials=content.materials,
                                lights=content.lights, world=content.world).validate()
    unmodelled_warnings = (unmodelled.light_linking(depsgraph.objects)
                           + unmodelled.render_features(scene.render, depsgraph.view_layer))
    settings = render_settings(scene, width, height, render_passes.tracer_passes(scene, depsgraph.view_layer))
    return Export(scene=tracer_scene, settings=settings,
                  warnings=one_line_per_kind(content.warnings) + unmodelled_warnings, left_out=content.left_out,
                  left_out_summary=content.left_out_summary)
