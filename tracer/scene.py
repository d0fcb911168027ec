"""The tracer's scene model, the names the rest of the tracer imports: plain data (scene_types, settings),
validated (scene_checks), loadable from and savable to JSON (scene_files)."""

from .scene_checks import FLOAT32_MAX, MAX_COORDINATE, SceneError
from .scene_files import load_scene, read_text_file, save_scene, scene_from_dict, scene_to_dict
from .scene_types import (FRESNEL_KINDS, VISIBILITY_BITS, VISIBLE_TO_ALL, AreaLight, Camera, Material, PointLight,
                          Scene, Spheres, SpotLight, SunLight, World, sphere_tags_or_none)
from .settings import FIRST_SAMPLE_PASSES, PASSES, RenderSettings, with_settings

__all__ = [
    "FLOAT32_MAX", "MAX_COORDINATE", "SceneError", "load_scene", "read_text_file", "save_scene", "scene_from_dict",
    "scene_to_dict", "FRESNEL_KINDS", "VISIBILITY_BITS", "VISIBLE_TO_ALL", "AreaLight", "Camera", "Material",
    "PointLight", "Scene", "Spheres", "SpotLight", "SunLight", "World", "sphere_tags_or_none",
    "FIRST_SAMPLE_PASSES", "PASSES", "RenderSettings", "with_settings",
]
