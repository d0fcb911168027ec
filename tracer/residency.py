"""What the GPU holds of one scene: its program (from the renderer's cache), its textures and its uniforms.

An update re-packs and re-sends only the textures that the changed parts of the scene feed, or whose
layout the specialisation changed; the uniforms (the camera, the world, the settings) are written at
every bind from the one table :func:`_scene_uniforms`, since the program may serve other sessions too.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import moderngl
import numpy as np

from . import program
from .changes import Change
from .layouts import ordered_lights
from .memory import small_pages
from .sampling import filter_table
from .scene import FLOAT32_MAX, RenderSettings, Scene

SPHERE_CHANGES = Change.SPHERES | Change.TRANSFORMS
# A large sphere is framed at its point nearest the rest of the scene, the camera and the lights included.
LARGE_SPHERE_CHANGES = SPHERE_CHANGES | Change.CAMERA | Change.LIGHTS


class SceneTexture(NamedTuple):
    """Scene data for one sampler: its texels laid out ``width`` to a row."""
    texels: np.ndarray
    width: int
    what: str                 # its name in uploads and error messages
    dtype: str                # moderngl's: "f4", "i4", "u4"
    sampler: str              # the uniform; its texture unit is program.TEXTURE_UNITS[sampler]
    image_unit: str | None    # where the compute path reads it with imageLoad (program.IMAGE_UNITS)


class _HeldGroup(NamedTuple):
    """Textures packed together, with the specialisation's (and settings') part their layout depends on."""
    layout: tuple
    textures: list[tuple[moderngl.Texture, SceneTexture]]


class SceneResidency:
    """One scene's program, textures and uniforms on one renderer's context; :meth:`release` it."""

    def __init__(self, renderer):
        self.renderer = renderer
        self.spec: program.Specialisation | None = None
        self.program = None
        self.compile_ms = 0.0   # spent compiling at the last update (0: the program was held or cached)
        self.scene: Scene | None = None
        self.settings: RenderSettings | None = None
        self._groups: dict[str, _HeldGroup] = {}
        self._texel_order: np.ndarray | None = None   # scene sphere of each sphere-table texel, as held
        self._bvh_build_ms = 0.0   # at the last update (0: the BVH was held or cached)
        self._bvh_nodes = 0

    @small_pages()   # packs arrays of millions of spheres: see tracer/memory.py
    def update(self, scene: Scene, settings: RenderSettings, changed: Change) -> set[str]:
        """Hold ``scene`` with ``settings``, of which ``changed`` changed since the last update; returns
        what was sent ("program" and texture names)."""
        split = program.split_spheres(scene)
        spec = program.specialise(scene, settings, self.renderer.path, split)
        object_indices = "object_index" in settings.passes
        table_layout = (spec.accel, spec.sphere_texture_width, spec.large, spec.visibility, spec.holdout,
                        spec.sphere_colors)
        groups = {   # what each group is packed from: the changes that make it stale, and its layout
            "large spheres": (LARGE_SPHERE_CHANGES, (spec.large, spec.visibility, spec.holdout),
                              lambda: _large_sphere_textures(scene, spec, split)),
            "materials": (Change.MATERIALS, (spec.material_texture_width,), lambda: [_material_texture(scene, spec)]),
            "lights": (Change.LIGHTS, (spec.light_texture_width,), lambda: [_light_texture(scene, spec)]),
        }
        sent = set()
        self._bvh_build_ms = 0.0
        with self.renderer.current():
            if spec != self.spec:
                self.program, self.compile_ms = self.renderer.program_for(spec)
                self.spec = spec
                sent.add("program")
            else:
                self.compile_ms = 0.0
            sent |= self._update_sphere_table(scene, spec, split, changed, table_layout, object_indices)
            for name, (feeds, layout, pack) in groups.items():
                if self._stale(name, layout) or changed & feeds:
                    sent |= self._upload(name, layout, pack())
        self.scene, self.settings = scene, settings
        return sent

    def _stale(self, name: str, layout: tuple) -> bool:
        held = self._groups.get(name)
        return held is None or held.layout != layout

    def _update_sphere_table(self, scene: Scene, spec: program.Specialisation, split: program.SphereSplit,
                             changed: Change, layout: tuple, object_indices: bool) -> set[str]:
        """The table's geometry (and BVH) when spheres changed or moved; their materials (and object indices)
        when spheres changed or the texel order did (a BVH built again), not when they only moved."""
        if not (changed & SPHERE_CHANGES or self._stale("sphere geometry", layout)
                or self._stale("sphere attributes", layout + (object_indices,))):
            return set()
        geometry, attributes, order = self._sphere_table(scene, spec, split, object_indices)
        sent = self._upload("sphere geometry", layout, geometry)
        if (changed & Change.SPHERES or self._stale("sphere attributes", layout + (object_indices,))
                or not np.array_equal(order, self._texel_order)):
            sent |= self._upload("sphere attributes", layout + (object_indices,), attributes)
        self._texel_order = order
        return sent

    def pass_program(self, aux: int):
        """The program of the render passes ``program.AUX_PROGRAMS[aux]`` for the scene held (the renderer's
        cache compiles it once); call with the context current."""
        compiled, _ = self.renderer.program_for(replace(self.spec, aux=aux))
        return compiled

    def _sphere_table(self, scene: Scene, spec: program.Specialisation, split: program.SphereSplit,
                      object_indices: bool) -> tuple[list[SceneTexture], list[SceneTexture], np.ndarray]:
        """The table's spheres and its BVH; their materials (and object indices, base colours); and the scene
        sphere of each texel."""
        table = split.table
        bvh = None
        if spec.accel == "bvh":
            bvh, self._bvh_build_ms = self.renderer.bvh(*split.table_spheres(scene.spheres))
        self._bvh_nodes = 0 if bvh is None else bvh.node_count
        order = table if bvh is None else table[bvh.order]
        geometry, sphere_materials = program.pack_spheres(scene, spec, order)
        width = spec.sphere_texture_width
        geometry = [SceneTexture(geometry, width, "spheres", "f4", "u_spheres", "SPHERE_IMAGE_UNIT")]
        if bvh is not None:
            geometry.append(SceneTexture(bvh.records, program.MAX_TEXTURE_WIDTH, "BVH nodes", "u4", "u_bvh",
                                         "BVH_IMAGE_UNIT"))
        attributes = [SceneTexture(sphere_materials, width, "sphere materials", "i4", "u_sphere_material",
                                   "SPHERE_MATERIAL_IMAGE_UNIT")]
        if object_indices:   # the object_index pass's
            attributes.append(SceneTexture(scene.spheres.object_indices()[order].astype(np.int32)[:, None], width,
                                           "object indices", "i4", "u_object_index", None))
        if spec.sphere_colors:
            attributes.append(SceneTexture(program.pack_sphere_colors(scene, split, order), width, "sphere colors",
                                           "f4", "u_sphere_colors", None))
        return geometry, attributes, order

    def _upload(self, name: str, layout: tuple, textures: list[SceneTexture]) -> set[str]:
        """Replace group ``name``'s textures with ``textures``; their names."""
        self._release_group(name)
        created = []
        try:
            for data in textures:
                created.append((self.renderer.texture(data.texels, data.width, data.dtype, data.what), data))
        except BaseException:
            for texture, _ in created:
                texture.release()
            raise
        self._groups[name] = _HeldGroup(layout, created)
        return {data.what for data in textures}

    def _release_group(self, name: str) -> None:
        held = self._groups.pop(name, None)
        for texture, _ in held.textures if held is not None else ():
            texture.release()

    def release(self) -> None:
        """Release the textures (the program stays in the renderer's cache); call with the context current."""
        for name in list(self._groups):
            self._release_group(name)

    @property
    def held(self) -> set[str]:
        """The names of the textures held."""
        return {data.what for group in self._groups.values() for _, data in group.textures}

    @property
    def stats(self) -> dict:
        """The acceleration structure's and what the scene's textures take on the GPU."""
        return {"accel": self.spec.accel, "large_spheres": self.spec.large,
                "bvh_build_ms": round(self._bvh_build_ms, 3), "bvh_nodes": self._bvh_nodes,
                "gpu_scene_bytes": sum(data.texels.nbytes for group in self._groups.values()
                                       for _, data in group.textures)}

    def bind(self, compiled) -> None:
        """The scene's texture units, images and uniforms for ``compiled`` (the scene's program or one of
        its render passes'): another session may have used the context."""
        for group in self._groups.values():
            for texture, data in group.textures:
                texture.use(program.TEXTURE_UNITS[data.sampler])
                if data.image_unit is not None and self.spec.path == "compute":
                    texture.bind_to_image(program.IMAGE_UNITS[data.image_unit], read=True, write=False)
                if data.sampler == "u_spheres" and "u_sphere_table" in compiled:   # brute force's copy
                    compiled["u_sphere_table"].write(np.ascontiguousarray(data.texels, dtype=np.float32).tobytes())
        values = {
            **_scene_uniforms(self.scene, self.settings),
            "u_sentinel_iterations": 2,
            "u_refine_only": False,  # set per pass; a cached program keeps the last render's value
            **program.TEXTURE_UNITS,
        }
        for name, value in values.items():
            if name in compiled and isinstance(value, bytes):
                compiled[name].write(value)
            elif name in compiled:  # the compiler drops uniforms a specialisation does not use
                compiled[name].value = value


def _large_sphere_textures(scene: Scene, spec: program.Specialisation,
                           split: program.SphereSplit) -> list[SceneTexture]:
    if not spec.large:
        return []
    return [SceneTexture(program.pack_large_spheres(scene, spec, split), program.LARGE_TEXELS * spec.large,
                         "large spheres", "f4", "u_large_spheres", None)]


def _material_texture(scene: Scene, spec: program.Specialisation) -> SceneTexture:
    return SceneTexture(program.pack_materials(scene), spec.material_texture_width, "materials", "f4",
                        "u_materials", "MATERIAL_IMAGE_UNIT")


def _light_texture(scene: Scene, spec: program.Specialisation) -> SceneTexture:
    return SceneTexture(program.pack_lights(scene), spec.light_texture_width, "lights", "f4", "u_lights",
                        "LIGHT_IMAGE_UNIT")


def _clip_length(camera) -> float:
    """From the near plane to the far one; no far plane: FLOAT32_MAX (a t_max that no hit reaches)."""
    return FLOAT32_MAX if camera.clip_end is None else camera.clip_end - camera.clip_start


def _shadowless_words(scene: Scene) -> list[int]:
    """The lights' cast-no-shadow bits in their shader order, 32 to a word."""
    words = [0] * max(1, math.ceil(len(scene.lights) / 32))
    for ordinal, light in enumerate(ordered_lights(scene)):
        if not light.cast_shadow:
            words[ordinal // 32] |= 1 << (ordinal % 32)
    return words


def _scene_uniforms(scene: Scene, settings: RenderSettings) -> dict:
    """The uniforms that the scene and the settings give, by name."""
    camera = scene.camera
    right, up, forward = camera.basis()
    half = np.array(camera.half_extent(settings.width, settings.height))
    return {
        "u_image_size": (settings.width, settings.height),
        "u_region_origin": settings.window()[:2],
        "u_shadow_samples": settings.shadow_samples,
        "u_min_contribution": settings.min_contribution,
        "u_background": tuple(scene.world.background),
        "u_ambient": tuple(scene.world.ambient),
        "u_world_light": tuple(scene.world.light),
        "u_cam_position": tuple(camera.position),
        "u_cam_right": tuple(right),
        "u_cam_up": tuple(up),
        "u_cam_forward": tuple(forward),
        "u_cam_half_extent": tuple(half),
        "u_cam_shift": tuple(camera.shift * 2.0 * half.max()),
        "u_aperture_radius": camera.aperture_radius,
        "u_focus_distance": camera.focus_distance,
        "u_clip_start": camera.clip_start,
        "u_clip_length": _clip_length(camera),
        "u_shadowless": np.array(_shadowless_words(scene), dtype=np.uint32).tobytes(),   # an array: written
        "u_mist": (scene.world.mist_start, 1.0 / scene.world.mist_depth, scene.world.mist_falloff),
        "u_filter_table": tuple(filter_table(settings.pixel_filter, settings.filter_width)),
    }
