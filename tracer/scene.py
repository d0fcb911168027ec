"""The tracer's scene model, the names the rest of the tracer imports: plain data (scene_types, settings),
validated (scene_checks), built from and turned into JSON-like data (scene_dicts), loaded from and saved to
files (scene_files: JSON, or .npz arrays for big scenes; its docstring describes both formats)."""

from .scene_checks import FLOAT32_MAX, MAX_COORDINATE, SceneError
from .scene_dicts import scene_from_dict, scene_to_dict
from .scene_files import load_scene, read_text_file, save_scene
from .scene_types import (FRESNEL_KINDS, VISIBILITY_BITS, VISIBLE_TO_ALL, AreaLight, Camera, Material, PointLight,
                          Scene, Spheres, SpotLight, SunLight, World, sphere_tags_or_none)
from .settings import FIRST_SAMPLE_PASSES, PASSES, RenderSettings, with_settings

__all__ = [
    "FLOAT32_MAX", "MAX_COORDINATE", "SceneError", "load_scene", "read_text_file", "save_scene", "scene_from_dict",
    "scene_to_dict", "FRESNEL_KINDS", "VISIBILITY_BITS", "VISIBLE_TO_ALL", "AreaLight", "Camera", "Material",
    "PointLight", "Scene", "Spheres", "SpotLight", "SunLight", "World", "sphere_tags_or_none",
    "FIRST_SAMPLE_PASSES", "PASSES", "RenderSettings", "with_settings",
]
