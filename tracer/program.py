"""Specialisation: what a scene uses, turned into GLSL #defines, and the scene packed into textures.

"Model no more than a scene needs": only materials that spheres use decide which features are
compiled (a scene without glass has no refraction code, one without sized lights no soft-shadow
loops), and the compiled program is cached by this specialisation.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass
from pathlib import Path

import numpy as np

from . import bvh, layouts
from .layouts import LARGE_SPHERE, LIGHT_ORDER, LIGHTS, MATERIAL, ordered_lights
from .sampling import FILTER_TABLE_SIZE
from .scene import (FRESNEL_KINDS, VISIBILITY_BITS, VISIBLE_TO_ALL, AreaLight, PointLight, RenderSettings, Scene,
                    SpotLight, SunLight)

SHADER_DIR = Path(__file__).resolve().parent.parent / "shaders"
# Joined in this order after the #defines; the entry point (compute.glsl or fragment.glsl) comes last.
# LAYOUTS_PART stands for the scene textures' loaders that tracer/layouts.py writes.
LAYOUTS_PART = "tracer/layouts.py"
SHADER_PARTS = ("common.glsl", LAYOUTS_PART, "sampling.glsl", "geometry.glsl", "spheres.glsl", "{accel}.glsl",
                "surfaces.glsl", "materials.glsl", "shading.glsl", "lights.glsl", "world.glsl", "trace.glsl")
MAX_TEXTURE_WIDTH = 4096
# Texture units (texelFetch) and, on the compute path, image units (imageLoad/imageStore).
TEXTURE_UNITS = {"u_spheres": 0, "u_sphere_material": 1, "u_materials": 2, "u_lights": 3, "u_bvh": 4,
                 "u_refine_mask": 5, "u_previous": 6, "u_large_spheres": 7, "u_refine_list": 8,
                 "u_object_index": 9, "u_sphere_colors": 10}
REFINE_LIST_WIDTH = 1024   # texels a row of the compute path's list of pixels to refine
IMAGE_UNITS = {"COLOR_IMAGE_UNIT": 0, "RAYS_IMAGE_UNIT": 1, "SPHERE_IMAGE_UNIT": 2, "BVH_IMAGE_UNIT": 3,
               "MATERIAL_IMAGE_UNIT": 4, "LIGHT_IMAGE_UNIT": 5, "SPHERE_MATERIAL_IMAGE_UNIT": 6,
               "PREVIOUS_IMAGE_UNIT": 7}
LOOP_LIMIT_FLAG = 0x80000000  # set in a pixel's ray count when llvmpipe cut its loops short
SPECULAR_MODELS = ("none", "phong", "ggx")
# From this many spheres on, 'auto' traverses a BVH instead of testing every sphere: the crossover
# `make bench` measures on llvmpipe (tests/bench/results/scaling.json, random scenes); below it the
# fixed costs of both are within the host's noise.
BVH_CROSSOVER = 24
# Brute force tests spheres in blocks of this many, written out in straight-line code inside a loop over
# the blocks (shaders/brute_force.glsl); longer straight runs measured slower (16 and 32 spheres).
BRUTE_FORCE_BLOCK = 8
# A sphere whose radius is at least LARGE_SPHERE_RATIO times the diagonal of the rest of the scene (the
# camera, the positioned lights, the other spheres) is large: kept out of the sphere table and
# intersected in a local frame (shaders/surfaces.glsl). In float32 the table's test knows a point on a
# sphere of radius r to ~6e-8 r: 6e-6 of the scene's size at this ratio, the whole scene at 1e7 times.
LARGE_SPHERE_RATIO = 100.0
MAX_LARGE = 8   # ground and sky spheres, not crowds: each costs every ray a test
LARGE_TEXELS = len(LARGE_SPHERE.texels)
# The render passes' programs (shaders/trace.glsl, AUX_PASS): the passes each fills, in which of its four
# channels. A program of FIRST_SAMPLE_PASSES takes one camera sample, the others the image's.
AUX_PROGRAMS = {1: {"normal": (0, 3), "depth": (3, 4)}, 2: {"position": (0, 3), "mist": (3, 4)},
                3: {"albedo": (0, 3)}, 4: {"object_index": (0, 1), "material_index": (1, 2)}}
# A sphere's flags (VISIBILITY_BITS, HOLDOUT_FLAG) sit above this many bits of its material index.
MATERIAL_BITS = 24
HOLDOUT_FLAG = 16


@dataclass(frozen=True)
class Specialisation:
    path: str                 # "compute" or "fragment"
    spheres: int
    large: int                # large spheres, outside the table
    point: int
    spot: int
    sun: int
    area: int
    soft_point: bool
    soft_spot: bool
    soft_sun: bool
    reflection: bool
    refraction: bool
    emission: bool
    ambient: bool
    world_light: bool         # the world lights surfaces (World.light)
    specular: str             # "phong", "ggx" or "none"
    orthographic: bool
    depth_of_field: bool
    visibility: bool          # some sphere is hidden from some kind of ray
    holdout: bool             # some sphere is a holdout
    clipping: bool            # the camera clips
    sphere_colors: bool       # spheres carry their own base colours (Spheres.color)
    shadowless_words: int     # 32-bit words of the lights' cast-no-shadow bits (0: every light casts)
    max_depth: int
    accel: str                # "bvh" or "none"
    sphere_texture_width: int
    material_texture_width: int
    light_texture_width: int
    aux: int = 0              # 0: the image; else the render passes of AUX_PROGRAMS[aux]

    def defines(self) -> str:
        """The scene's features, then the constants Python and GLSL share, as #define lines."""
        values = {**self._features(), **_shared_constants()}
        return "".join(f"#define {name} {value}\n" for name, value in values.items())

    def _features(self) -> dict:
        return {
            "N_SPHERES": self.spheres, "N_LARGE": self.large, "N_POINT": self.point, "N_SPOT": self.spot, "N_SUN": self.sun,
            "N_AREA": self.area, "SOFT_POINT": int(self.soft_point), "SOFT_SPOT": int(self.soft_spot),
            "SOFT_SUN": int(self.soft_sun), "HAS_REFLECTION": int(self.reflection),
            "HAS_REFRACTION": int(self.refraction), "HAS_EMISSION": int(self.emission),
            "HAS_AMBIENT": int(self.ambient), "SPECULAR_MODEL": SPECULAR_MODELS.index(self.specular),
            "ORTHOGRAPHIC": int(self.orthographic), "DEPTH_OF_FIELD": int(self.depth_of_field),
            "HAS_SPHERE_FLAGS": int(self.visibility or self.holdout), "HAS_VISIBILITY": int(self.visibility),
            "HAS_HOLDOUT": int(self.holdout), "HAS_CLIPPING": int(self.clipping),
            "HAS_SHADOWLESS": int(self.shadowless_words > 0), "SHADOWLESS_WORDS": max(1, self.shadowless_words),
            "AUX_PASS": self.aux, "HAS_WORLD_LIGHT": int(self.world_light),
            "HAS_SPHERE_COLORS": int(self.sphere_colors),
            "MAX_DEPTH": self.max_depth, "ACCEL_BVH": int(self.accel == "bvh"),
            "IMAGE_LOADS": int(self.path == "compute"),
            # Adaptive sampling's refine pass dispatches a list of the marked pixels (compute.glsl);
            # the fragment path reads a mask.
            "REFINE_BY_LIST": int(self.path == "compute"),
            # Depth first, a refracted ray waits at each level but the last (shaders/trace.glsl); refraction
            # needs a depth of 2 at least.
            **ray_stack_moves(self.max_depth - 1 if self.refraction else 0),
            "SPHERE_TEX_WIDTH": self.sphere_texture_width, "MATERIAL_TEX_WIDTH": self.material_texture_width,
            "LIGHT_TEX_WIDTH": self.light_texture_width,
            **layouts.light_defines({kind: getattr(self, kind) for kind in LIGHT_ORDER}),
            **brute_force_steps(self.spheres),
        }

    def key(self) -> tuple:
        return astuple(self)


def _shared_constants() -> dict:
    """Each defined once in Python: the BVH's encoding, Fresnel kinds, units, flags."""
    return {
        "MATERIAL_BITS": MATERIAL_BITS,
        "HOLDOUT_FLAG": f"{HOLDOUT_FLAG}u", **{f"VISIBLE_{kind.upper()}": f"{bit}u" for kind, bit in VISIBILITY_BITS.items()},
        "FILTER_TABLE_SIZE": FILTER_TABLE_SIZE,
        **{f"FRESNEL_{kind.upper()}": code for code, kind in enumerate(FRESNEL_KINDS)},
        **{f"SPECULAR_{model.upper()}": code for code, model in enumerate(SPECULAR_MODELS)},
        "BVH_TEX_WIDTH": MAX_TEXTURE_WIDTH, "BVH_STACK_SIZE": bvh.STACK_SIZE, "BVH_COUNT_BITS": bvh.COUNT_BITS,
        "BVH_EMPTY_ITEM": f"{bvh.EMPTY_ITEM}u", "BVH_RECORD_TEXELS": bvh.RECORD_TEXELS,
        **IMAGE_UNITS, "LOOP_LIMIT_FLAG": f"{LOOP_LIMIT_FLAG:#x}u", "REFINE_LIST_WIDTH": REFINE_LIST_WIDTH,
    }


def brute_force_steps(spheres: int) -> dict:
    """The brute-force tests as macros: BRUTE_FORCE_BLOCKS loop iterations of EACH_BLOCK_SPHERE (sphere
    base + 0 ... base + BRUTE_FORCE_BLOCK - 1), then EACH_REMAINING_SPHERE, sphere by sphere."""
    blocks = spheres // BRUTE_FORCE_BLOCK
    remaining = range(blocks * BRUTE_FORCE_BLOCK, spheres)
    return {"BRUTE_FORCE_BLOCK": BRUTE_FORCE_BLOCK, "BRUTE_FORCE_BLOCKS": blocks,
            "EACH_BLOCK_SPHERE(STEP)": " ".join(f"STEP({k})" for k in range(BRUTE_FORCE_BLOCK)),
            "EACH_REMAINING_SPHERE(STEP)": " ".join(f"STEP({i})" for i in remaining)}


def ray_stack_moves(size: int) -> dict:
    """The ray tree's stack of refracted rays (shaders/trace.glsl): ``size`` entries, the latest first,
    and its push and pop written out as moves between constant indices."""
    return {"STACK_SIZE": size,
            "STACK_PUSH(RAY)": "".join(f"stack[{k}] = stack[{k - 1}]; " for k in range(size - 1, 0, -1))
            + "stack[0] = RAY;",
            "STACK_POP": " ".join(f"stack[{k}] = stack[{k + 1}];" for k in range(size - 1))}


def texture_width(texels: int) -> int:
    return max(1, min(texels, MAX_TEXTURE_WIDTH))


def used_materials(scene: Scene) -> list:
    return [scene.materials[i] for i in np.unique(scene.spheres.materials)]


def choose_accel(sphere_count: int, requested: str) -> str:
    if requested != "auto":
        return requested
    return "bvh" if sphere_count >= BVH_CROSSOVER else "none"


@dataclass(frozen=True)
class SphereSplit:
    """Which spheres the table holds (the BVH or brute force tests them) and which are large; for each
    large sphere, the point on it nearest the centre of the rest of the scene and the outward normal
    there (float64: the GPU's local frame, see shaders/geometry.glsl)."""
    table: np.ndarray
    large: np.ndarray
    anchors: np.ndarray
    normals: np.ndarray

    def table_spheres(self, spheres) -> tuple[np.ndarray, np.ndarray]:
        """The table's centres and radii: the scene's own arrays where it holds every sphere (most scenes),
        not copies (32 MB at a million spheres)."""
        if len(self.large) == 0:
            return spheres.centers, spheres.radii
        return spheres.centers[self.table], spheres.radii[self.table]


def split_spheres(scene: Scene) -> SphereSplit:
    """The largest spheres, largest first, while each one's radius is LARGE_SPHERE_RATIO times the
    diagonal of the rest of the scene together with the sphere's point nearest the rest's centre (so a
    ball seen from afar, with only the camera beside it, stays in the table)."""
    spheres = scene.spheres
    count = min(MAX_LARGE, len(spheres))
    candidates = np.argpartition(-spheres.radii, count - 1)[:count] if count else np.zeros(0, dtype=np.int64)
    candidates = candidates[np.argsort(-spheres.radii[candidates], kind="stable")]
    points = np.array([scene.camera.position] + [light.position for light in scene.lights
                                                 if hasattr(light, "position")])
    bound = spheres.centers - spheres.radii[:, None]   # the others' boxes: one buffer, no copy of the others
    bound[candidates] = np.inf
    low = np.minimum(points.min(axis=0), bound.min(axis=0, initial=np.inf))
    np.add(spheres.centers, spheres.radii[:, None], out=bound)
    bound[candidates] = -np.inf
    high = np.maximum(points.max(axis=0), bound.max(axis=0, initial=-np.inf))
    rest_boxes = []   # rest_boxes[k]: the box of everything but candidates[:k + 1]
    for index in candidates[::-1]:
        rest_boxes.append((low, high))
        center, radius = spheres.centers[index], spheres.radii[index]
        low, high = np.minimum(low, center - radius), np.maximum(high, center + radius)
    rest_boxes.reverse()
    large = 0
    for index, (low, high) in zip(candidates, rest_boxes):
        anchor, _ = _nearest_point(spheres.centers[index], spheres.radii[index], (low + high) / 2)
        scale = np.linalg.norm(np.maximum(high, anchor) - np.minimum(low, anchor))
        if spheres.radii[index] < LARGE_SPHERE_RATIO * scale:
            break
        large += 1
    chosen = candidates[:large]
    core = np.add(*rest_boxes[large - 1]) / 2 if large else np.zeros(3)
    frames = [_nearest_point(spheres.centers[index], spheres.radii[index], core) for index in chosen]
    return SphereSplit(table=np.delete(np.arange(len(spheres)), chosen), large=chosen,
                       anchors=np.array([anchor for anchor, _ in frames]).reshape(-1, 3),
                       normals=np.array([normal for _, normal in frames]).reshape(-1, 3))


def _nearest_point(center: np.ndarray, radius: float, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The point of a sphere nearest ``target`` and the outward normal there (+z if target is the centre)."""
    towards = target - center
    distance = np.linalg.norm(towards)
    normal = towards / distance if distance > 0 else np.array([0.0, 0.0, 1.0])
    return center + radius * normal, normal


def specialise(scene: Scene, settings: RenderSettings, path: str, split: SphereSplit) -> Specialisation:
    materials = used_materials(scene)
    accel = choose_accel(len(split.table), settings.accel) if len(split.table) else "none"
    bounces = settings.max_depth > 1
    kinds = {kind: [light for light in scene.lights if light.type == kind] for kind in LIGHT_ORDER}
    return Specialisation(
        path=path,
        spheres=len(split.table) if accel == "none" else 0,  # the BVH's loops do not depend on it
        large=len(split.large),
        point=len(kinds["point"]), spot=len(kinds["spot"]), sun=len(kinds["sun"]), area=len(kinds["area"]),
        soft_point=any(light.radius > 0 for light in kinds["point"]),
        soft_spot=any(light.radius > 0 for light in kinds["spot"]),
        soft_sun=any(light.angle_deg > 0 for light in kinds["sun"]),
        reflection=bounces and any(m.kr > 0 for m in materials),
        refraction=bounces and any(m.kt > 0 for m in materials),
        emission=any(np.any(m.emission > 0) for m in materials),
        ambient=bool(np.any(scene.world.ambient > 0)) and any(m.ka > 0 for m in materials),
        world_light=bool(np.any(scene.world.light > 0)),
        specular=settings.specular if any(m.ks > 0 for m in materials) else "none",
        orthographic=scene.camera.projection == "orthographic",
        depth_of_field=scene.camera.aperture_radius > 0,
        visibility=bool(np.any(scene.spheres.visibility_bits() != VISIBLE_TO_ALL)),
        holdout=bool(np.any(scene.spheres.holdouts())),
        clipping=scene.camera.clip_start > 0 or scene.camera.clip_end is not None,
        sphere_colors=scene.spheres.color is not None and len(scene.spheres) > 0,
        shadowless_words=math.ceil(len(scene.lights) / 32) if any(not light.cast_shadow for light in scene.lights)
        else 0,
        max_depth=settings.max_depth,
        accel=accel,
        sphere_texture_width=MAX_TEXTURE_WIDTH if accel == "bvh" else texture_width(len(split.table)),
        material_texture_width=texture_width(len(scene.materials) * len(MATERIAL.texels)),
        light_texture_width=texture_width(sum(len(LIGHTS[light.type].texels) for light in scene.lights)),
    )


def shader_source(spec: Specialisation) -> str:
    version = "#version 430\n" if spec.path == "compute" else "#version 330\n"
    # Optional: votes let the shadow-ray traversal wait for every lane (bvh.glsl, occluded).
    extensions = "#extension GL_ARB_shader_group_vote : enable\n"
    accel = "bvh" if spec.accel == "bvh" else "brute_force"
    parts = [name.format(accel=accel) for name in SHADER_PARTS] + [f"{spec.path}.glsl"]
    return version + extensions + spec.defines() + "".join(
        layouts.glsl() if name == LAYOUTS_PART else (SHADER_DIR / name).read_text() for name in parts)



def as_texture_rows(texels: np.ndarray, width: int) -> np.ndarray:
    """(n, channels) -> (rows, width, channels), zero-padded, for a 2D texture read with texelFetch."""
    n, channels = texels.shape
    rows = max(1, math.ceil(n / width))
    padded = np.zeros((rows * width, channels), dtype=texels.dtype)
    padded[:n] = texels
    return padded.reshape(rows, width, channels)


def sphere_flags(scene: Scene, spec: Specialisation) -> np.ndarray:
    """Per sphere, the bits above MATERIAL_BITS (none where the specialisation uses no flags)."""
    spheres = scene.spheres
    if not (spec.visibility or spec.holdout):
        return np.zeros(len(spheres), dtype=np.int64)
    return spheres.visibility_bits() + HOLDOUT_FLAG * spheres.holdouts()


def pack_spheres(scene: Scene, spec: Specialisation, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The table's texels (centre, radius) and material indices with their flags, for the spheres
    ``order`` lists."""
    spheres = scene.spheres
    table = np.empty((len(spheres), 4), dtype=np.float32)   # in scene order, then gathered a row at a time
    table[:, :3], table[:, 3] = spheres.centers, spheres.radii
    material_words = (spheres.materials | (sphere_flags(scene, spec) << MATERIAL_BITS)).astype(np.int32)
    return np.take(table, order, axis=0), np.take(material_words, order)[:, None]


def pack_sphere_colors(scene: Scene, split: SphereSplit, order: np.ndarray) -> np.ndarray:
    """Per-sphere base colours (surfaces.glsl, sphere_color_of): the large spheres' first, then the table's
    in its texel order ``order``."""
    return scene.spheres.color[np.concatenate([split.large, order])].astype(np.float32)


def pack_large_spheres(scene: Scene, spec: Specialisation, split: SphereSplit) -> np.ndarray:
    """The large spheres' texels (layouts.LARGE_SPHERE)."""
    spheres = scene.spheres
    return LARGE_SPHERE.pack({"anchor": split.anchors, "radius": spheres.radii[split.large],
                              "normal": split.normals, "material": spheres.materials[split.large],
                              "flags": sphere_flags(scene, spec)[split.large],
                              "object_index": spheres.object_indices()[split.large]})


def pack_materials(scene: Scene) -> np.ndarray:
    """The materials' texels (layouts.MATERIAL)."""
    return MATERIAL.pack_each([
        {"color": m.color, "ka": m.ka, "specular_color": m.specular_color, "ks": m.ks, "emission": m.emission,
         "kd": m.kd, "kr": m.kr, "kt": m.kt, "ior": m.ior, "shininess": m.shininess, "roughness": m.roughness,
         "fresnel_kind": FRESNEL_KINDS.index(m.fresnel), "pass_index": m.pass_index} for m in scene.materials])


def _light_values(light) -> dict:
    """A light's fields as layouts.LIGHTS lays them out for its type."""
    power = light.color * light.strength
    if isinstance(light, PointLight):
        return {"position": light.position, "radius": light.radius, "intensity": power}
    if isinstance(light, SpotLight):
        cos_half = math.cos(math.radians(light.spot_angle_deg) / 2)
        return {"position": light.position, "radius": light.radius, "direction": light.direction,
                "cos_half_angle": cos_half, "intensity": power, "smooth_width": light.blend * (1.0 - cos_half)}
    if isinstance(light, SunLight):
        return {"to_sun": -light.direction, "tan_half_angle": math.tan(math.radians(light.angle_deg) / 2),
                "irradiance": power}
    assert isinstance(light, AreaLight)
    sx, sy = light.size
    return {"position": light.position, "disk": light.shape == "disk", "direction": light.direction,
            "size_u": sx, "axis_u": light.axis_u, "size_v": sy, "radiance": power,
            "area": sx * sy * (math.pi / 4 if light.shape == "disk" else 1.0)}


def pack_lights(scene: Scene) -> np.ndarray:
    """The lights' texels in their shader order (layouts.ordered_lights), each as layouts.LIGHTS lays
    out its type; one zero texel for no lights."""
    texels = [LIGHTS[light.type].pack_each([_light_values(light)]) for light in ordered_lights(scene)]
    return np.concatenate(texels) if texels else np.zeros((1, 4), dtype=np.float32)
