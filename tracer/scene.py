"""The tracer's scene model: plain data, validated, loadable from and savable to JSON.

Units: lengths in scene units (any), angles in degrees (fields end in ``_deg``), colours linear RGB.
Light ``strength`` is a physical quantity whose unit depends on the light type:
point and spot: radiant intensity [W/sr]; sun: irradiance [W/m^2]; area: radiance [W/(m^2 sr)].
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Literal, Union

import numpy as np

from . import memory


class SceneError(ValueError):
    """A scene (or render settings) that the tracer cannot render; the message names the element."""


# Positions reach at most this far from the origin, so that the BVH's slab distances (min - o) / d stay
# finite with |1/d| clamped to 1e20 (shaders/bvh.glsl, visit_record); float32 resolves nothing
# useful out there anyway (its spacing at 1e15 is 6e7).
MAX_COORDINATE = 1e15
FLOAT32_MAX = float(np.finfo(np.float32).max)
MAX_INT = 2 ** 31 - 1   # the GPU's int uniforms (samples per pixel, sizes)
# Ray visibility of a sphere, as bits (Blender's object Ray Visibility; reflection is its Glossy): a sphere
# without a ray kind's bit is passed through by rays of that kind.
VISIBILITY_BITS = {"camera": 1, "shadow": 2, "reflection": 4, "transmission": 8}
VISIBLE_TO_ALL = sum(VISIBILITY_BITS.values())
# Render passes besides the image (RenderSettings.passes), as Cycles names them, and their channels: the
# mean over a pixel's camera samples of what its camera ray meets first (the index passes: its first
# sample's). Depth is along the view axis (1e10 where the ray leaves the scene), normal and position are
# in world space, mist goes from 0 at World.mist_start to 1 past mist_start + mist_depth, albedo is the
# surface's colour for the compositor's Denoise node.
PASSES = {"depth": 1, "normal": 3, "position": 3, "mist": 1, "albedo": 3, "object_index": 1, "material_index": 1}
FIRST_SAMPLE_PASSES = ("object_index", "material_index")   # an average of indices means nothing
MAX_PASS_INDEX = 2 ** 24 - 1   # object and material pass indices: exact in float32
FresnelKind = Literal["dielectric", "conductor", "none"]
FRESNEL_KINDS: tuple[str, ...] = FresnelKind.__args__


def _vec(value, n: int, where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: expected {n} numbers, got {value!r}") from None
    if array.shape != (n,):
        raise SceneError(f"{where}: expected {n} numbers, got {value!r}")
    if not np.all(np.isfinite(array)):
        raise SceneError(f"{where}: NaN or Inf in {array.tolist()}")
    if np.any(np.abs(array) > FLOAT32_MAX):
        raise SceneError(f"{where}: {array.tolist()} is beyond the GPU's float32 range (±{FLOAT32_MAX:.3g})")
    return array


def _num(value, where: str, low: float | None = None, high: float | None = None,
         low_open: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise SceneError(f"{where}: NaN or Inf ({number})")
    if abs(number) > FLOAT32_MAX:
        raise SceneError(f"{where}: {number:g} is beyond the GPU's float32 range (±{FLOAT32_MAX:.3g})")
    if low is not None and (number < low or (low_open and number == low)):
        raise SceneError(f"{where}: must be {'>' if low_open else '>='} {low}, got {number}")
    if high is not None and number > high:
        raise SceneError(f"{where}: must be <= {high}, got {number}")
    return number


def _unit(value, where: str) -> np.ndarray:
    vector = _vec(value, 3, where)
    length = np.linalg.norm(vector)
    if length < 1e-12:
        raise SceneError(f"{where}: zero-length direction")
    return vector / length


def _colour(value, where: str) -> np.ndarray:
    colour = _vec(value, 3, where)
    if np.any(colour < 0):
        raise SceneError(f"{where}: negative colour {colour.tolist()}")
    return colour


def _same(a, b) -> bool:
    """Whether two field values are equal, numpy arrays by shape and values."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))
    return bool(a == b)


class _ComparedByValue:
    """``==`` field by field, arrays by value (a dataclass's own ``==`` cannot compare numpy arrays): how
    an exporter tells what changed between two exports of a scene."""

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    __hash__ = None


@dataclass(eq=False)
class Camera(_ComparedByValue):
    """Pinhole or thin-lens camera. ``fov_deg`` spans ``fov_axis`` ('auto' = the image's longer side,
    as Blender's sensor fit). ``shift`` is in units of the longer image side, as Blender's lens shift.
    Orthographic cameras use ``ortho_scale`` (view extent along the fit axis) instead of the field of view."""
    position: np.ndarray
    forward: np.ndarray
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    projection: Literal["perspective", "orthographic"] = "perspective"
    fov_deg: float = 40.0
    fov_axis: Literal["auto", "horizontal", "vertical"] = "auto"
    ortho_scale: float = 7.0
    shift: np.ndarray = field(default_factory=lambda: np.zeros(2))
    aperture_radius: float = 0.0
    focus_distance: float = 10.0
    clip_start: float = 0.0            # camera rays see depths (along forward) from clip_start
    clip_end: float | None = None      # to clip_end (None: no far plane)

    def validate(self) -> None:
        w = "camera"
        self.position = _vec(self.position, 3, f"{w}.position")
        if np.abs(self.position).max() > MAX_COORDINATE:
            raise SceneError(f"{w}.position: {self.position.tolist()} is beyond ±{MAX_COORDINATE:g}")
        self.forward = _unit(self.forward, f"{w}.forward")
        self.up = _unit(self.up, f"{w}.up")
        if np.linalg.norm(np.cross(self.forward, self.up)) < 1e-9:
            raise SceneError(f"{w}: up {self.up.tolist()} is parallel to forward {self.forward.tolist()}")
        if self.projection not in ("perspective", "orthographic"):
            raise SceneError(f"{w}.projection: unknown {self.projection!r}")
        if self.fov_axis not in ("auto", "horizontal", "vertical"):
            raise SceneError(f"{w}.fov_axis: unknown {self.fov_axis!r}")
        self.fov_deg = _num(self.fov_deg, f"{w}.fov_deg", 0.0, 179.0, low_open=True)
        self.ortho_scale = _num(self.ortho_scale, f"{w}.ortho_scale", 0.0, MAX_COORDINATE, low_open=True)
        self.shift = _vec(self.shift, 2, f"{w}.shift")
        self.aperture_radius = _num(self.aperture_radius, f"{w}.aperture_radius", 0.0)
        self.focus_distance = _num(self.focus_distance, f"{w}.focus_distance", 0.0, low_open=True)
        self.clip_start = _num(self.clip_start, f"{w}.clip_start", 0.0, MAX_COORDINATE)
        if self.clip_end is not None:
            self.clip_end = _num(self.clip_end, f"{w}.clip_end", 0.0, MAX_COORDINATE, low_open=True)
        if self.clip_end is not None and self.clip_end <= self.clip_start:
            raise SceneError(f"{w}: clip_end {self.clip_end:g} must be beyond clip_start {self.clip_start:g}")
        if self.aperture_radius > 0 and self.projection != "perspective":
            raise SceneError(f"{w}: depth of field needs a perspective camera")

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Right, up, forward: an orthonormal frame (right-handed, up re-orthogonalised)."""
        right = np.cross(self.forward, self.up)
        right /= np.linalg.norm(right)
        return right, np.cross(right, self.forward), self.forward

    def half_extent(self, width: int, height: int) -> tuple[float, float]:
        """Half the view's width and height on the image plane at distance 1 (perspective) or in
        scene units (orthographic)."""
        full = (2.0 * math.tan(math.radians(self.fov_deg) / 2.0) if self.projection == "perspective"
                else self.ortho_scale)
        horizontal = self.fov_axis == "horizontal" or (self.fov_axis == "auto" and width >= height)
        if horizontal:
            return full / 2.0, full / 2.0 * height / width
        return full / 2.0 * width / height, full / 2.0

    def pinhole_rays(self, film_x: np.ndarray, film_y: np.ndarray, width: int,
                     height: int) -> tuple[np.ndarray, np.ndarray]:
        """Origins and unit directions (N, 3) of the rays through film points (pixels from the
        top-left) of a width x height image, without the lens (depth of field)."""
        right, up, forward = self.basis()
        hx, hy = self.half_extent(width, height)
        shift = self.shift * 2.0 * max(hx, hy)
        plane_x = (2.0 * np.asarray(film_x) / width - 1.0) * hx + shift[0]
        plane_y = (1.0 - 2.0 * np.asarray(film_y) / height) * hy + shift[1]
        offset = plane_x[:, None] * right + plane_y[:, None] * up
        if self.projection == "orthographic":
            return self.position + offset, np.broadcast_to(forward, offset.shape).copy()
        d = offset + forward
        return np.broadcast_to(self.position, d.shape).copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


@dataclass(eq=False)
class Material(_ComparedByValue):
    """The seed's coefficients. ``color`` is C (diffuse and transmission tint), ``specular_color`` Cs
    (tints highlights and mirror reflection; F0 for conductors). ``shininess`` is the Phong exponent,
    ``roughness`` the GGX roughness (alpha = roughness^2). ``fresnel`` picks Fr: 'dielectric' (exact,
    from ``ior``), 'conductor' (Schlick with F0 = Cs) or 'none' (Fr = 1, the seed's plain mirror)."""
    name: str = "material"
    color: np.ndarray = field(default_factory=lambda: np.full(3, 0.8))
    ka: float = 0.0
    kd: float = 1.0
    ks: float = 0.0
    specular_color: np.ndarray = field(default_factory=lambda: np.ones(3))
    shininess: float = 50.0
    roughness: float = 0.5
    kr: float = 0.0
    kt: float = 0.0
    ior: float = 1.5
    fresnel: FresnelKind = "dielectric"
    emission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    pass_index: int = 0   # in the material_index pass

    def validate(self, index: int) -> None:
        w = f"materials[{index}] ({self.name!r})"
        self.color = _colour(self.color, f"{w}.color")
        self.specular_color = _colour(self.specular_color, f"{w}.specular_color")
        self.emission = _colour(self.emission, f"{w}.emission")
        for name in ("ka", "kd", "ks", "kr", "kt"):
            setattr(self, name, _num(getattr(self, name), f"{w}.{name}", 0.0))
        self.shininess = _num(self.shininess, f"{w}.shininess", 0.0, low_open=True)
        self.roughness = _num(self.roughness, f"{w}.roughness", 0.0, 1.0)
        self.ior = _num(self.ior, f"{w}.ior", 0.0, low_open=True)
        if self.fresnel not in FRESNEL_KINDS:
            raise SceneError(f"{w}.fresnel: unknown {self.fresnel!r}")
        if not isinstance(self.pass_index, (int, np.integer)) or isinstance(self.pass_index, bool) \
                or not 0 <= self.pass_index <= MAX_PASS_INDEX:
            raise SceneError(f"{w}.pass_index: an integer from 0 to {MAX_PASS_INDEX}, got {self.pass_index!r}")


@dataclass(eq=False)
class Spheres(_ComparedByValue):
    """All spheres as arrays: ``centers`` (N, 3), ``radii`` (N,), ``materials`` (N,) material indices;
    ``visibility`` (N,) sums of VISIBILITY_BITS (None: visible to every ray) and ``holdout`` (N,) bools
    (None: none), where camera rays that meet the sphere leave the pixel transparent and black. Read them
    through visibility_bits() and holdouts(), which give the defaults for None."""
    centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    materials: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    visibility: np.ndarray | None = None
    holdout: np.ndarray | None = None
    object_index: np.ndarray | None = None   # (N,) pass indices for the object_index pass (None: all 0)

    def __len__(self) -> int:
        return len(self.radii)

    def visibility_bits(self) -> np.ndarray:
        return np.full(len(self), VISIBLE_TO_ALL, dtype=np.int64) if self.visibility is None else self.visibility

    def holdouts(self) -> np.ndarray:
        return np.zeros(len(self), dtype=bool) if self.holdout is None else self.holdout

    def object_indices(self) -> np.ndarray:
        return np.zeros(len(self), dtype=np.int64) if self.object_index is None else self.object_index

    def validate(self, material_count: int) -> None:
        self.centers = np.asarray(self.centers, dtype=np.float64).reshape(-1, 3)
        self.radii = np.asarray(self.radii, dtype=np.float64).reshape(-1)
        self.materials = np.asarray(self.materials).reshape(-1)
        n = len(self.centers)
        if len(self.radii) != n or len(self.materials) != n:
            raise SceneError(f"spheres: {n} centres, {len(self.radii)} radii, {len(self.materials)} materials")
        if self.materials.dtype.kind not in "iu":
            raise SceneError("spheres: material indices must be integers")
        self.materials = self.materials.astype(np.int64)
        if self.visibility is not None:
            self.visibility = np.asarray(self.visibility)
            if self.visibility.shape != (n,) or self.visibility.dtype.kind not in "iu":
                raise SceneError(f"spheres: {n} spheres need {n} integer visibility masks (or none)")
            if ((self.visibility < 0) | (self.visibility > VISIBLE_TO_ALL)).any():
                raise SceneError(f"spheres: visibility masks are sums of {VISIBILITY_BITS}")
            self.visibility = self.visibility.astype(np.int64)
        if self.holdout is not None:
            self.holdout = np.asarray(self.holdout)
            if self.holdout.shape != (n,):
                raise SceneError(f"spheres: {n} spheres need {n} holdout flags (or none)")
            self.holdout = self.holdout.astype(bool)
        if self.object_index is not None:
            self.object_index = np.asarray(self.object_index)
            if self.object_index.shape != (n,) or self.object_index.dtype.kind not in "iu" \
                    or ((self.object_index < 0) | (self.object_index > MAX_PASS_INDEX)).any():
                raise SceneError(f"spheres: {n} spheres need {n} object indices from 0 to {MAX_PASS_INDEX} (or none)")
            self.object_index = self.object_index.astype(np.int64)

        def first(mask: np.ndarray) -> int:
            return int(np.flatnonzero(mask)[0])

        bad = ~np.all(np.isfinite(self.centers), axis=1) | ~np.isfinite(self.radii)
        if bad.any():
            i = first(bad)
            raise SceneError(f"spheres[{i}]: NaN or Inf (centre {self.centers[i].tolist()}, radius {self.radii[i]})")
        if (self.radii <= 0).any():
            i = first(self.radii <= 0)
            raise SceneError(f"spheres[{i}]: radius must be > 0, got {self.radii[i]}")
        far = np.abs(self.centers).max(axis=1, initial=0.0) + self.radii > MAX_COORDINATE
        if far.any():
            i = first(far)
            raise SceneError(f"spheres[{i}]: centre {self.centers[i].tolist()} and radius {self.radii[i]} "
                             f"reach beyond ±{MAX_COORDINATE:g}")
        out = (self.materials < 0) | (self.materials >= material_count)
        if out.any():
            i = first(out)
            raise SceneError(f"spheres[{i}]: material index {self.materials[i]} out of range "
                             f"(scene has {material_count} materials)")


@dataclass(eq=False)
class PointLight(_ComparedByValue):
    """Isotropic point light; ``radius`` > 0 makes it a disc facing the shaded point (soft shadows)."""
    position: np.ndarray
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    strength: float = 1.0  # radiant intensity, W/sr
    radius: float = 0.0
    cast_shadow: bool = True   # False: no shadow rays toward it (Blender's Cast Shadow)
    type: Literal["point"] = "point"

    def validate(self, w: str) -> None:
        self.position = _vec(self.position, 3, f"{w}.position")
        self.radius = _num(self.radius, f"{w}.radius", 0.0)


@dataclass(eq=False)
class SpotLight(_ComparedByValue):
    """Point light masked to a cone of full angle ``spot_angle_deg``; ``blend`` softens the edge as in
    Blender (the smooth part spans blend * (1 - cos(half angle)) in cosine)."""
    position: np.ndarray
    direction: np.ndarray
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    strength: float = 1.0  # radiant intensity on the axis, W/sr
    radius: float = 0.0
    spot_angle_deg: float = 45.0
    blend: float = 0.15
    cast_shadow: bool = True   # False: no shadow rays toward it (Blender's Cast Shadow)
    type: Literal["spot"] = "spot"

    def validate(self, w: str) -> None:
        self.position = _vec(self.position, 3, f"{w}.position")
        self.direction = _unit(self.direction, f"{w}.direction")
        self.radius = _num(self.radius, f"{w}.radius", 0.0)
        self.spot_angle_deg = _num(self.spot_angle_deg, f"{w}.spot_angle_deg", 0.0, 180.0, low_open=True)
        self.blend = _num(self.blend, f"{w}.blend", 0.0, 1.0)


@dataclass(eq=False)
class SunLight(_ComparedByValue):
    """Directional light shining along ``direction``; ``angle_deg`` is the sun's angular diameter."""
    direction: np.ndarray
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    strength: float = 1.0  # irradiance on a surface facing the sun, W/m^2
    angle_deg: float = 0.0
    cast_shadow: bool = True   # False: no shadow rays toward it (Blender's Cast Shadow)
    type: Literal["sun"] = "sun"

    def validate(self, w: str) -> None:
        self.direction = _unit(self.direction, f"{w}.direction")
        self.angle_deg = _num(self.angle_deg, f"{w}.angle_deg", 0.0, 179.0)


@dataclass(eq=False)
class AreaLight(_ComparedByValue):
    """One-sided planar emitter centred at ``position`` emitting along ``direction``: a rectangle or a
    disk (an ellipse when the sizes differ) of full extents ``size`` along ``axis_u`` and direction x axis_u."""
    position: np.ndarray
    direction: np.ndarray
    axis_u: np.ndarray
    size: np.ndarray = field(default_factory=lambda: np.ones(2))
    shape: Literal["rectangle", "disk"] = "rectangle"
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    strength: float = 1.0  # radiance, W/(m^2 sr)
    cast_shadow: bool = True   # False: no shadow rays toward it (Blender's Cast Shadow)
    type: Literal["area"] = "area"

    def validate(self, w: str) -> None:
        self.position = _vec(self.position, 3, f"{w}.position")
        self.direction = _unit(self.direction, f"{w}.direction")
        axis_u = _unit(self.axis_u, f"{w}.axis_u")
        axis_u = axis_u - self.direction * float(axis_u @ self.direction)
        if np.linalg.norm(axis_u) < 1e-9:
            raise SceneError(f"{w}: axis_u is parallel to direction")
        self.axis_u = axis_u / np.linalg.norm(axis_u)
        self.size = _vec(self.size, 2, f"{w}.size")
        if np.any(self.size <= 0):
            raise SceneError(f"{w}.size: must be > 0, got {self.size.tolist()}")
        if self.shape not in ("rectangle", "disk"):
            raise SceneError(f"{w}.shape: unknown {self.shape!r}")

    def axis_v(self) -> np.ndarray:
        return np.cross(self.direction, self.axis_u)


Light = Union[PointLight, SpotLight, SunLight, AreaLight]
LIGHT_TYPES: dict[str, type] = {"point": PointLight, "spot": SpotLight, "sun": SunLight, "area": AreaLight}


@dataclass(eq=False)
class World(_ComparedByValue):
    """``background`` is the radiance seen by rays that leave the scene; ``ambient`` is Ia. The mist
    pass rises from 0 at ``mist_start`` (distance from the camera) over ``mist_depth`` to 1, as
    ((distance - start) / depth) ** ``mist_falloff`` (Blender's Quadratic 2, Linear 1, Inverse Quadratic 0.5)."""
    background: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ambient: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mist_start: float = 5.0
    mist_depth: float = 25.0
    mist_falloff: float = 2.0

    def validate(self) -> None:
        self.background = _colour(self.background, "world.background")
        self.ambient = _colour(self.ambient, "world.ambient")
        self.mist_start = _num(self.mist_start, "world.mist_start", 0.0)
        self.mist_depth = _num(self.mist_depth, "world.mist_depth", 0.0, low_open=True)
        self.mist_falloff = _num(self.mist_falloff, "world.mist_falloff", 0.0, low_open=True)


@dataclass
class RenderSettings:
    """How to render. ``max_depth`` counts ray segments (1: camera rays only, no reflections);
    a reflected or refracted ray is traced only while its weight is >= ``min_contribution`` (0: always).
    ``region`` = (x, y, width, height) from the top-left renders a crop of the frame. ``accel`` picks
    brute force or a BVH over the spheres ('auto': the BVH from a measured sphere count on).
    Adaptive supersampling (Whitted's answer to aliasing): when ``adaptive_spp`` > 0, pixels whose colour
    or coverage after the first ``spp`` samples differs from a 4-neighbour's by more than
    ``adaptive_threshold`` (|a - b| / (a + b), worst channel) get ``adaptive_spp`` more samples."""
    width: int = 640
    height: int = 480
    spp: int = 1
    max_depth: int = 5
    min_contribution: float = 0.001
    shadow_samples: int = 4
    specular: Literal["phong", "ggx"] = "ggx"
    pixel_filter: Literal["box", "blackman-harris"] = "blackman-harris"
    filter_width: float = 1.5
    tile_size: int = 128
    region: tuple[int, int, int, int] | None = None
    accel: Literal["auto", "bvh", "none"] = "auto"
    adaptive_spp: int = 0
    adaptive_threshold: float = 0.05
    passes: tuple[str, ...] = ()   # render passes besides the image: names from PASSES

    def validate(self) -> None:
        for name, low in (("width", 1), ("height", 1), ("spp", 1), ("max_depth", 1), ("shadow_samples", 1),
                          ("tile_size", 8)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or not low <= value <= MAX_INT:
                raise SceneError(f"render.{name}: must be an integer from {low} to {MAX_INT:,}, got {value!r}")
        if self.max_depth > 32:
            raise SceneError(f"render.max_depth: at most 32, got {self.max_depth}")
        self.min_contribution = _num(self.min_contribution, "render.min_contribution", 0.0, 1.0)
        if self.specular not in ("phong", "ggx"):
            raise SceneError(f"render.specular: 'phong' or 'ggx', got {self.specular!r}")
        if self.pixel_filter not in ("box", "blackman-harris"):
            raise SceneError(f"render.pixel_filter: 'box' or 'blackman-harris', got {self.pixel_filter!r}")
        self.filter_width = _num(self.filter_width, "render.filter_width", 0.0, 16.0, low_open=True)
        if not isinstance(self.adaptive_spp, (int, np.integer)) or isinstance(self.adaptive_spp, bool) \
                or not 0 <= self.adaptive_spp <= MAX_INT:
            raise SceneError(f"render.adaptive_spp: must be an integer from 0 to {MAX_INT:,}, got {self.adaptive_spp!r}")
        self.adaptive_threshold = _num(self.adaptive_threshold, "render.adaptive_threshold", 0.0)
        if self.accel not in ("auto", "bvh", "none"):
            raise SceneError(f"render.accel: 'auto', 'bvh' or 'none', got {self.accel!r}")
        if not isinstance(self.passes, (list, tuple)) or not set(self.passes) <= set(PASSES):
            raise SceneError(f"render.passes: a list of {', '.join(PASSES)}, got {self.passes!r}")
        self.passes = tuple(name for name in PASSES if name in self.passes)
        if self.region is not None:
            try:
                x, y, w, h = (int(v) for v in self.region)
            except (TypeError, ValueError):
                raise SceneError(f"render.region: expected 4 integers (x, y, width, height), got {self.region!r}") from None
            if w < 1 or h < 1 or x < 0 or y < 0 or x + w > self.width or y + h > self.height:
                raise SceneError(f"render.region: {self.region} is not inside {self.width}x{self.height}")
            self.region = (x, y, w, h)

    def window(self) -> tuple[int, int, int, int]:
        return self.region or (0, 0, self.width, self.height)


@dataclass
class Scene:
    camera: Camera | None
    spheres: Spheres = field(default_factory=Spheres)
    materials: list[Material] = field(default_factory=list)
    lights: list[Light] = field(default_factory=list)
    world: World = field(default_factory=World)

    def validate(self) -> "Scene":
        """Check everything; raise :class:`SceneError` naming the first bad element. Returns self."""
        if self.camera is None:
            raise SceneError("scene has no camera")
        self.camera.validate()
        for i, material in enumerate(self.materials):
            material.validate(i)
        self.spheres.validate(len(self.materials))
        for i, light in enumerate(self.lights):
            where = f"lights[{i}] ({light.type})"
            light.color = _colour(light.color, f"{where}.color")
            light.strength = _num(light.strength, f"{where}.strength")   # < 0: a negative light, as in Cycles
            if not isinstance(light.cast_shadow, (bool, np.bool_)):
                raise SceneError(f"{where}.cast_shadow: expected true or false, got {light.cast_shadow!r}")
            light.validate(where)
        self.world.validate()
        return self


# ---- JSON -------------------------------------------------------------------------------------

def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def _record(obj) -> dict:
    return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}


def _build(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise SceneError(f"{where}: expected an object, got {type(data).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = set(data) - known
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}")
    try:
        return cls(**data)
    except TypeError as error:  # a required field is missing
        raise SceneError(f"{where}: {error}") from None


def _list(data: dict, section: str) -> list:
    value = data.get(section, [])
    if not isinstance(value, list):
        raise SceneError(f"{section}: expected a list, got {type(value).__name__}")
    return value


def scene_from_dict(data: dict) -> tuple[Scene, RenderSettings]:
    """Build and validate a scene (and its optional ``render`` section) from JSON-like data."""
    if not isinstance(data, dict):
        raise SceneError("scene file: top level must be an object")
    unknown = set(data) - {"camera", "materials", "spheres", "lights", "world", "render"}
    if unknown:
        raise SceneError(f"scene file: unknown section(s) {sorted(unknown)}")
    camera_data = data.get("camera")
    camera = None
    if camera_data is not None:
        if not isinstance(camera_data, dict):
            raise SceneError(f"camera: expected an object, got {type(camera_data).__name__}")
        camera_data = dict(camera_data)
        if "look_at" in camera_data:
            if "forward" in camera_data:
                raise SceneError("camera: give either look_at or forward, not both")
            target = _vec(camera_data.pop("look_at"), 3, "camera.look_at")
            camera_data["forward"] = target - _vec(camera_data.get("position"), 3, "camera.position")
        camera = _build(Camera, camera_data, "camera")
    materials = [_build(Material, m, f"materials[{i}]") for i, m in enumerate(_list(data, "materials"))]
    for i, material in enumerate(materials):
        if not isinstance(material.name, str):
            raise SceneError(f"materials[{i}].name: expected a string, got {material.name!r}")
    spheres = _spheres_from(_list(data, "spheres"), {m.name: i for i, m in enumerate(materials)})
    lights = []
    for i, light in enumerate(_list(data, "lights")):
        kind = light.get("type") if isinstance(light, dict) else None
        if not isinstance(kind, str) or kind not in LIGHT_TYPES:
            raise SceneError(f"lights[{i}]: unknown type {kind!r} (one of {sorted(LIGHT_TYPES)})")
        lights.append(_build(LIGHT_TYPES[kind], light, f"lights[{i}] ({kind})"))
    world = _build(World, data.get("world", {}), "world")
    settings = _build(RenderSettings, data.get("render", {}), "render")
    scene = Scene(camera, spheres, materials, lights, world).validate()
    settings.validate()
    return scene, settings


def _spheres_from(records: list, names: dict[str, int]) -> Spheres:
    """The JSON's sphere records (materials by index or by name in ``names``) as Spheres."""
    centers, radii, indices, visibility, holdout, object_index = [], [], [], [], [], []
    for i, sphere in enumerate(records):
        if not isinstance(sphere, dict) or set(sphere) - {"center", "radius", "material", "hidden_from", "holdout",
                                                          "object_index"}:
            raise SceneError(f"spheres[{i}]: expected {{center, radius, material[, hidden_from, holdout, "
                             f"object_index]}}, got {sphere!r}")
        material = sphere.get("material", 0)
        if isinstance(material, str):
            if material not in names:
                raise SceneError(f"spheres[{i}]: unknown material {material!r}")
            material = names[material]
        if not isinstance(material, int) or isinstance(material, bool):
            raise SceneError(f"spheres[{i}].material: expected an index or a name, got {material!r}")
        centers.append(_vec(sphere.get("center"), 3, f"spheres[{i}].center"))
        radii.append(_num(sphere.get("radius"), f"spheres[{i}].radius"))
        indices.append(material)
        visibility.append(_visibility(sphere.get("hidden_from", []), f"spheres[{i}].hidden_from"))
        holdout.append(sphere.get("holdout", False))
        if not isinstance(holdout[-1], bool):
            raise SceneError(f"spheres[{i}].holdout: expected true or false, got {holdout[-1]!r}")
        object_index.append(sphere.get("object_index", 0))
        if not isinstance(object_index[-1], int) or isinstance(object_index[-1], bool) \
                or not 0 <= object_index[-1] <= MAX_PASS_INDEX:
            raise SceneError(f"spheres[{i}].object_index: an integer from 0 to {MAX_PASS_INDEX}, "
                             f"got {object_index[-1]!r}")
    return Spheres(np.array(centers).reshape(-1, 3), np.array(radii, dtype=np.float64),
                   np.array(indices, dtype=np.int64), *sphere_tags_or_none(visibility, holdout, object_index))


def sphere_tags_or_none(visibility, holdout, object_index) -> tuple:
    """Spheres.visibility, .holdout and .object_index from per-sphere values: None where every sphere has
    the default."""
    visibility, holdout = np.asarray(visibility, dtype=np.int64), np.asarray(holdout, dtype=bool)
    object_index = np.asarray(object_index, dtype=np.int64)
    return ((None if np.all(visibility == VISIBLE_TO_ALL) else visibility), (holdout if holdout.any() else None),
            (object_index if object_index.any() else None))


def _visibility(hidden_from, where: str) -> int:
    if not isinstance(hidden_from, list) or not all(kind in VISIBILITY_BITS for kind in hidden_from):
        raise SceneError(f"{where}: expected a list of {', '.join(VISIBILITY_BITS)}, got {hidden_from!r}")
    return VISIBLE_TO_ALL - sum(VISIBILITY_BITS[kind] for kind in set(hidden_from))


def _sphere_record(spheres: Spheres, i: int) -> dict:
    record = {"center": spheres.centers[i].tolist(), "radius": float(spheres.radii[i]),
              "material": int(spheres.materials[i])}
    hidden = [kind for kind, bit in VISIBILITY_BITS.items() if not spheres.visibility_bits()[i] & bit]
    if hidden:
        record["hidden_from"] = hidden
    if spheres.holdouts()[i]:
        record["holdout"] = True
    if spheres.object_indices()[i]:
        record["object_index"] = int(spheres.object_indices()[i])
    return record


def scene_to_dict(scene: Scene, settings: RenderSettings | None = None) -> dict:
    data = {
        "camera": _record(scene.camera),
        "materials": [_record(m) for m in scene.materials],
        "spheres": [_sphere_record(scene.spheres, i) for i in range(len(scene.spheres))],
        "lights": [_record(light) for light in scene.lights],
        "world": _record(scene.world),
    }
    if settings is not None:
        data["render"] = _plain(_record(settings))
        if settings.region is not None:
            data["render"]["region"] = list(settings.region)
    return data


# Python objects per byte of JSON text, at most (a list of short numbers: a float object and a pointer for
# every 4-5 characters): what reading a file can cost, checked before it is read.
JSON_MEMORY_PER_BYTE = 8


def read_text_file(path: str | Path, memory_per_byte: int) -> str:
    """A scene file's text: refused in one line naming the file where it cannot be read, is not UTF-8, or
    would take more memory to read than the machine has."""
    try:
        size = Path(path).stat().st_size
        refused = memory.shortfall(size * memory_per_byte, f"{path} ({memory.gib(size)})")
        if refused:
            raise SceneError(f"{refused}: too large to read")
        data = Path(path).read_bytes()
    except OSError as error:
        raise SceneError(f"{path}: cannot read ({error.strerror})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b"\n") + 1
        raise SceneError(f"{path}:{line}: not UTF-8 text (byte 0x{data[error.start]:02x})") from None


def load_scene(path: str | Path) -> tuple[Scene, RenderSettings]:
    """Load a scene JSON file; raises :class:`SceneError` for unreadable or invalid files."""
    text = read_text_file(path, JSON_MEMORY_PER_BYTE)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise SceneError(f"{path}: invalid JSON at line {error.lineno}: {error.msg}") from None
    except RecursionError:   # Python's parser recurses once per level: no scene nests like this
        raise SceneError(f"{path}: JSON nested too deeply: not a scene file") from None
    try:
        return scene_from_dict(data)
    except SceneError as error:
        raise SceneError(f"{path}: {error}") from None


def save_scene(path: str | Path, scene: Scene, settings: RenderSettings | None = None) -> None:
    Path(path).write_text(json.dumps(scene_to_dict(scene, settings), indent=1) + "\n")


def with_settings(settings: RenderSettings, **overrides) -> RenderSettings:
    """A validated copy of ``settings`` with the given fields replaced (None values are ignored)."""
    changed = replace(settings, **{k: v for k, v in overrides.items() if v is not None})
    changed.validate()
    return changed
