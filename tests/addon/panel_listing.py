"""The panels a user sees for a render engine in the Properties editor's tabs, for the panel tests in bpy
(tests/addon/test_addon_panels.py) and in a real Blender (chroot_check.py, make test-blender)."""

import bpy

# The top-level panels of the tabs a user renders from, for WHITTED_GL, on the Whitted scene (its camera,
# its first light: a point light, a sphere with a Principled material), by Blender version.
EXPECTED_5_0 = {
    "render": ["RENDER_PT_color_management", "RENDER_PT_gpencil", "RENDER_PT_simplify", "WHITTED_GL_PT_film",
               "WHITTED_GL_PT_settings"],
    "output": ["RENDER_PT_format", "RENDER_PT_frame_range", "RENDER_PT_output", "RENDER_PT_post_processing",
               "RENDER_PT_stamp", "RENDER_PT_stereoscopy"],
    "view_layer": ["VIEWLAYER_PT_context_layer", "VIEWLAYER_PT_layer", "WHITTED_GL_VIEWLAYER_PT_passes"],
    "world": ["WHITTED_GL_WORLD_PT_preview", "WHITTED_GL_WORLD_PT_surface", "WORLD_PT_animation", "WORLD_PT_context_world", "WORLD_PT_custom_props"],
    "material": ["MATERIAL_PT_animation", "MATERIAL_PT_custom_props", "WHITTED_GL_MATERIAL_PT_context",
                 "WHITTED_GL_MATERIAL_PT_preview", "WHITTED_GL_MATERIAL_PT_surface"],
    "camera": ["DATA_PT_camera", "DATA_PT_camera_animation", "DATA_PT_camera_background_image",
               "DATA_PT_camera_display", "DATA_PT_camera_safe_areas", "DATA_PT_context_camera",
               "DATA_PT_custom_props_camera", "DATA_PT_lens", "WHITTED_GL_CAMERA_PT_dof"],
    "light": ["DATA_PT_context_light", "DATA_PT_custom_props_light", "DATA_PT_light_animation", "DATA_PT_preview",
              "WHITTED_GL_LIGHT_PT_light"],
}


EXPECTED_4_3 = {**EXPECTED_5_0, "view_layer": ["VIEWLAYER_PT_layer", "WHITTED_GL_VIEWLAYER_PT_passes"]}   # (Debian's 4.3.2)
# 4.3 added the Animation panels.
EXPECTED_4_2 = {tab: [panel for panel in panels if not panel.endswith("_animation")]
                for tab, panels in EXPECTED_4_3.items()}


def expected_panels() -> dict:
    """The expected panels for this Blender."""
    if bpy.app.version >= (5, 0, 0):
        return EXPECTED_5_0
    return EXPECTED_4_3 if bpy.app.version >= (4, 3, 0) else EXPECTED_4_2


def panels_for(engine: str) -> list:
    """The registered panels open to ``engine``."""
    return [panel for panel in bpy.types.Panel.__subclasses__()
            if engine in getattr(panel, "COMPAT_ENGINES", ()) and panel.is_registered]


class Context:
    """What a Properties tab's panels see (anything else: None)."""

    def __init__(self, **values):
        self.__dict__.update(values)

    def __getattr__(self, name):
        return None


def shown_in(tab: str, scene, engine: str = "WHITTED_GL") -> list:
    """The panels of ``tab`` whose poll passes for ``engine`` on ``scene`` (its camera, a light, a sphere)."""
    kind = {"camera": "CAMERA", "light": "LIGHT"}.get(tab, "MESH")
    obj = next(o for o in scene.objects if o.type == kind)
    context = Context(scene=scene, engine=engine, object=obj, active_object=obj, world=scene.world,
                      material=obj.active_material if kind == "MESH" else None, view_layer=scene.view_layers[0],
                      camera=obj.data if kind == "CAMERA" else None, light=obj.data if kind == "LIGHT" else None,
                      preferences=bpy.context.preferences)
    wanted = "data" if tab in ("camera", "light") else tab
    shown = []
    for panel in panels_for(engine):
        if getattr(panel, "bl_context", "") != wanted or getattr(panel, "bl_parent_id", ""):
            continue   # (sub-panels show inside their parent)
        poll = getattr(panel, "poll", None)
        if poll is None or poll(context):
            shown.append(panel.__name__)
    return sorted(shown)
