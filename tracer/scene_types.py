"""The scene's types: plain data that validates itself and compares by value.

Units: lengths in scene units (any), angles in degrees (fields end in ``_deg``), colours linear RGB.
Light ``strength`` is a physical quantity whose unit depends on the light type:
point and spot: radiant intensity [W/sr]; sun: irradiance [W/m^2]; area: radiance [W/(m^2 sr)].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Literal, Union

import numpy as np

from .scene_checks import (MAX_COORDINATE, MAX_PASS_INDEX, SceneError, checked_color, checked_direction,
                           checked_number, checked_vector)

# Ray visibility of a sphere, as bits (Blender's object Ray Visibility; reflection is its Glossy): a sphere
# without a ray kind's bit is passed through by rays of that kind.
VISIBILITY_BITS = {"camera": 1, "shadow": 2, "reflection": 4, "transmission": 8}
VISIBLE_TO_ALL = sum(VISIBILITY_BITS.values())
FresnelKind = Literal["dielectric", "conductor", "none"]
FRESNEL_KINDS: tuple[str, ...] = FresnelKind.__args__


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
        self.position = checked_vector(self.position, 3, f"{w}.position")
        if np.abs(self.position).max() > MAX_COORDINATE:
            raise SceneError(f"{w}.position: {self.position.tolist()} is beyond ±{MAX_COORDINATE:g}")
        self.forward = checked_direction(self.forward, f"{w}.forward")
        self.up = checked_direction(self.up, f"{w}.up")
        if np.linalg.norm(np.cross(self.forward, self.up)) < 1e-9:
            raise SceneError(f"{w}: up {self.up.tolist()} is parallel to forward {self.forward.tolist()}")
        if self.projection not in ("perspective", "orthographic"):
            raise SceneError(f"{w}.projection: unknown {self.projection!r}")
        if self.fov_axis not in ("auto", "horizontal", "vertical"):
            raise SceneError(f"{w}.fov_axis: unknown {self.fov_axis!r}")
        self.fov_deg = checked_number(self.fov_deg, f"{w}.fov_deg", 0.0, 179.0, low_open=True)
        self.ortho_scale = checked_number(self.ortho_scale, f"{w}.ortho_scale", 0.0, MAX_COORDINATE, low_open=True)
        self.shift = checked_vector(self.shift, 2, f"{w}.shift")
        self.aperture_radius = checked_number(self.aperture_radius, f"{w}.aperture_radius", 0.0)
        self.focus_distance = checked_number(self.focus_distance, f"{w}.focus_distance", 0.0, low_open=True)
        self.clip_start = checked_number(self.clip_start, f"{w}.clip_start", 0.0, MAX_COORDINATE)
        if self.clip_end is not None:
            self.clip_end = checked_number(self.clip_end, f"{w}.clip_end", 0.0, MAX_COORDINATE, low_open=True)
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
        self.color = checked_color(self.color, f"{w}.color")
        self.specular_color = checked_color(self.specular_color, f"{w}.specular_color")
        self.emission = checked_color(self.emission, f"{w}.emission")
        for name in ("ka", "kd", "ks", "kr", "kt"):
            setattr(self, name, checked_number(getattr(self, name), f"{w}.{name}", 0.0))
        self.shininess = checked_number(self.shininess, f"{w}.shininess", 0.0, low_open=True)
        self.roughness = checked_number(self.roughness, f"{w}.roughness", 0.0, 1.0)
        self.ior = checked_number(self.ior, f"{w}.ior", 0.0, low_open=True)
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
    through visibility_bits() and holdouts(), which give the defaults for None. ``color`` (N, 3) gives each
    sphere its own base colour, the C of its material replaced (None: every sphere has its material's)."""
    centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    materials: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    visibility: np.ndarray | None = None
    holdout: np.ndarray | None = None
    object_index: np.ndarray | None = None   # (N,) pass indices for the object_index pass (None: all 0)
    color: np.ndarray | None = None          # (N, 3) linear RGB base colours (None: the materials')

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
        if self.color is not None:
            self.color = _checked_colors(self.color, n)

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


def _checked_colors(colors, n: int) -> np.ndarray:
    """Per-sphere base colours as (n, 3) float64, each finite and not negative."""
    try:
        colors = np.asarray(colors, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(f"spheres: colours must be numbers, got {colors!r:.60}") from None
    if colors.shape != (n, 3):
        raise SceneError(f"spheres: {n} spheres need {n} RGB colours (or none), got shape {colors.shape}")
    bad = ~np.all(np.isfinite(colors) & (colors >= 0), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SceneError(f"spheres[{i}].color: {colors[i].tolist()} is not a colour (finite, not negative)")
    return colors


def sphere_tags_or_none(visibility, holdout, object_index) -> tuple:
    """Spheres.visibility, .holdout and .object_index from per-sphere values: None where every sphere has
    the default."""
    visibility, holdout = np.asarray(visibility, dtype=np.int64), np.asarray(holdout, dtype=bool)
    object_index = np.asarray(object_index, dtype=np.int64)
    return ((None if np.all(visibility == VISIBLE_TO_ALL) else visibility), (holdout if holdout.any() else None),
            (object_index if object_index.any() else None))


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
        self.position = checked_vector(self.position, 3, f"{w}.position")
        self.radius = checked_number(self.radius, f"{w}.radius", 0.0)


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
        self.position = checked_vector(self.position, 3, f"{w}.position")
        self.direction = checked_direction(self.direction, f"{w}.direction")
        self.radius = checked_number(self.radius, f"{w}.radius", 0.0)
        self.spot_angle_deg = checked_number(self.spot_angle_deg, f"{w}.spot_angle_deg", 0.0, 180.0, low_open=True)
        self.blend = checked_number(self.blend, f"{w}.blend", 0.0, 1.0)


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
        self.direction = checked_direction(self.direction, f"{w}.direction")
        self.angle_deg = checked_number(self.angle_deg, f"{w}.angle_deg", 0.0, 179.0)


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
        self.position = checked_vector(self.position, 3, f"{w}.position")
        self.direction = checked_direction(self.direction, f"{w}.direction")
        axis_u = checked_direction(self.axis_u, f"{w}.axis_u")
        axis_u = axis_u - self.direction * float(axis_u @ self.direction)
        if np.linalg.norm(axis_u) < 1e-9:
            raise SceneError(f"{w}: axis_u is parallel to direction")
        self.axis_u = axis_u / np.linalg.norm(axis_u)
        self.size = checked_vector(self.size, 2, f"{w}.size")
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
    """``background`` is the radiance seen by rays that leave the scene; ``ambient`` is Ia; ``light`` is the
    radiance (W/(m² sr)) with which the world lights surfaces from every direction (zero: it lights none),
    occluded by the spheres, on the diffuse and the glossy lobe (Cycles' direct light of a uniform world). The mist
    pass rises from 0 at ``mist_start`` (distance from the camera) over ``mist_depth`` to 1, as
    ((distance - start) / depth) ** ``mist_falloff`` (Blender's Quadratic 2, Linear 1, Inverse Quadratic 0.5)."""
    background: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ambient: np.ndarray = field(default_factory=lambda: np.zeros(3))
    light: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mist_start: float = 5.0
    mist_depth: float = 25.0
    mist_falloff: float = 2.0

    def validate(self) -> None:
        self.background = checked_color(self.background, "world.background")
        self.ambient = checked_color(self.ambient, "world.ambient")
        self.light = checked_color(self.light, "world.light")
        self.mist_start = checked_number(self.mist_start, "world.mist_start", 0.0)
        self.mist_depth = checked_number(self.mist_depth, "world.mist_depth", 0.0, low_open=True)
        self.mist_falloff = checked_number(self.mist_falloff, "world.mist_falloff", 0.0, low_open=True)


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
            light.color = checked_color(light.color, f"{where}.color")
            light.strength = checked_number(light.strength, f"{where}.strength")   # < 0: negative, as in Cycles
            if not isinstance(light.cast_shadow, (bool, np.bool_)):
                raise SceneError(f"{where}.cast_shadow: expected true or false, got {light.cast_shadow!r}")
            light.validate(where)
        self.world.validate()
        return self

