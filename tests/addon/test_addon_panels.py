"""The Properties editor for Whitted GL: Blender's generic panels that apply and the engine's own, no
panel of Cycles (Cycles' panels share one COMPAT_ENGINES set: opening one to the engine opened 379)."""

from types import SimpleNamespace

import bpy
import pytest

from addon import ui

# The top-level panels of the tabs a user renders from, for WHITTED_GL in bpy 5.0.1, on the lights scene
# (its camera, its first light: a point light, a sphere with a Principled material).
EXPECTED = {
    "render": ["RENDER_PT_color_management", "RENDER_PT_gpencil", "RENDER_PT_simplify", "WHITTED_GL_PT_film",
               "WHITTED_GL_PT_settings"],
    "output": ["RENDER_PT_format", "RENDER_PT_frame_range", "RENDER_PT_output", "RENDER_PT_post_processing",
               "RENDER_PT_stamp"],
    "view_layer": ["VIEWLAYER_PT_context_layer", "VIEWLAYER_PT_layer"],
    "world": ["WHITTED_GL_WORLD_PT_surface", "WORLD_PT_animation", "WORLD_PT_context_world", "WORLD_PT_custom_props"],
    "material": ["MATERIAL_PT_animation", "MATERIAL_PT_custom_props", "WHITTED_GL_MATERIAL_PT_context",
                 "WHITTED_GL_MATERIAL_PT_preview", "WHITTED_GL_MATERIAL_PT_surface"],
    "camera": ["DATA_PT_camera", "DATA_PT_camera_animation", "DATA_PT_camera_background_image",
               "DATA_PT_camera_display", "DATA_PT_camera_safe_areas", "DATA_PT_context_camera",
               "DATA_PT_custom_props_camera", "DATA_PT_lens", "WHITTED_GL_CAMERA_PT_dof"],
    "light": ["DATA_PT_context_light", "DATA_PT_custom_props_light", "DATA_PT_light_animation", "DATA_PT_preview",
              "WHITTED_GL_LIGHT_PT_light"],
}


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


def shown_in(tab: str, scene) -> list:
    """The panels of ``tab`` whose poll passes for WHITTED_GL on ``scene`` (its camera, a light, a sphere)."""
    kind = {"camera": "CAMERA", "light": "LIGHT"}.get(tab, "MESH")
    obj = next(o for o in scene.objects if o.type == kind)
    context = Context(scene=scene, engine="WHITTED_GL", object=obj, active_object=obj, world=scene.world,
                      material=obj.active_material if kind == "MESH" else None, view_layer=scene.view_layers[0],
                      camera=obj.data if kind == "CAMERA" else None, light=obj.data if kind == "LIGHT" else None,
                      preferences=bpy.context.preferences)
    wanted = "data" if tab in ("camera", "light") else tab
    shown = []
    for panel in panels_for("WHITTED_GL"):
        if getattr(panel, "bl_context", "") != wanted or getattr(panel, "bl_parent_id", ""):
            continue   # (sub-panels show inside their parent)
        poll = getattr(panel, "poll", None)
        if poll is None or poll(context):
            shown.append(panel.__name__)
    return sorted(shown)


@pytest.mark.parametrize("tab", sorted(EXPECTED))
def test_each_tab_shows_the_expected_panels(tab):
    import blender_util as bu
    assert shown_in(tab, bu.open_blend("lights")) == sorted(EXPECTED[tab])


def test_no_cycles_panel_shows_and_cycles_keeps_its_own():
    names = [panel.__name__ for panel in panels_for("WHITTED_GL")]
    assert not [name for name in names if "CYCLES" in name]
    assert not [name for name in names if "freestyle" in name.lower()]
    cycles = {panel.__name__ for panel in panels_for("CYCLES")}
    assert "CYCLES_RENDER_PT_sampling" in cycles and "WHITTED_GL" not in bpy.types.CYCLES_RENDER_PT_sampling.COMPAT_ENGINES


def test_unregister_closes_the_generic_panels_again():
    import addon
    opened = [panel for panel in ui.generic_panels() if "WHITTED_GL" in panel.COMPAT_ENGINES]
    addon.unregister()
    try:
        assert not panels_for("WHITTED_GL")
        assert not hasattr(bpy.types, "WHITTED_GL_LIGHT_PT_light")
    finally:
        addon.register()
    assert all("WHITTED_GL" in panel.COMPAT_ENGINES for panel in opened)


def test_the_engine_panels_draw_without_errors():
    """Each engine panel's draw() on a real scene (a UILayout stand-in records the calls)."""
    import blender_util as bu
    scene = bu.open_blend("lights")
    objects = {kind: next(o for o in scene.objects if o.type == kind) for kind in ("LIGHT", "CAMERA", "MESH")}

    class Layout:
        use_property_split = use_property_decorate = active = False
        def __getattr__(self, name):
            def call(*args, **kwargs):
                if name == "prop":
                    owner, attribute = args[0], args[1]
                    assert owner.bl_rna.properties.get(attribute) is not None, attribute
                return Layout()
            return call

    light, camera, obj = objects["LIGHT"], objects["CAMERA"], objects["MESH"]
    context = Context(scene=scene, engine="WHITTED_GL", light=light.data, camera=camera.data, object=obj,
                      material=obj.active_material, world=scene.world)
    drawn = []
    for panel_class in ui.ENGINE_PANELS:
        assert panel_class.poll(context), panel_class.__name__
        panel = SimpleNamespace(layout=Layout())
        if hasattr(panel_class, "draw_header"):
            panel_class.draw_header(panel, context)
        panel_class.draw(panel, context)
        drawn.append(panel_class.__name__)
    assert len(drawn) == len(ui.ENGINE_PANELS)
