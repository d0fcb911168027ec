"""whitted-gl's tracer: a scene model, a GLSL Whitted ray tracer run through moderngl, and a float64
reference of the same model. Knows nothing of Blender."""

from . import interrupt
from .changes import Change
from .clipping import clip_where_it_cuts
from .memory import small_pages
from .outputs import check_writable, replaced_when_complete, with_view
from .renderer import Renderer
from .results import LoopLimitError, RenderError, RenderResult
from .session import RenderSession
from .scene import (PASSES, VISIBILITY_BITS, VISIBLE_TO_ALL, AreaLight, Camera, Material, PointLight, RenderSettings,
                    Scene, SceneError, Spheres, SpotLight, SunLight, World, load_scene, save_scene, scene_from_dict,
                    scene_to_dict, sphere_tags_or_none, with_settings)

__all__ = [
    "AreaLight", "Camera", "Change", "interrupt", "check_writable", "LoopLimitError", "Material", "PointLight", "RenderError", "RenderResult", "RenderSettings",
    "RenderSession", "Renderer", "Scene", "SceneError", "Spheres", "SpotLight", "SunLight", "World", "load_scene",
    "PASSES", "VISIBILITY_BITS", "VISIBLE_TO_ALL",
    "replaced_when_complete", "save_scene", "scene_from_dict", "scene_to_dict", "sphere_tags_or_none", "with_settings", "with_view",
    "clip_where_it_cuts", "small_pages",
]
