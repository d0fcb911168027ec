"""The Properties editor for Whitted GL: Blender's generic panels that apply and the engine's own, no
panel of Cycles (Cycles' panels share one COMPAT_ENGINES set: opening one to the engine opened 379)."""

from types import SimpleNamespace

import bpy
import pytest

import panel_listing
from addon import ui

@pytest.mark.parametrize("tab", sorted(panel_listing.EXPECTED_5_0))
def test_each_tab_shows_the_expected_panels(tab):
    import blender_util as bu
    assert panel_listing.shown_in(tab, bu.open_blend("whitted")) == sorted(panel_listing.expected_panels()[tab])


def test_no_cycles_panel_shows_and_cycles_keeps_its_own():
    names = [panel.__name__ for panel in panel_listing.panels_for("WHITTED_GL")]
    assert not [name for name in names if "CYCLES" in name]
    assert not [name for name in names if "freestyle" in name.lower()]
    cycles = {panel.__name__ for panel in panel_listing.panels_for("CYCLES")}
    assert "CYCLES_RENDER_PT_sampling" in cycles and "WHITTED_GL" not in bpy.types.CYCLES_RENDER_PT_sampling.COMPAT_ENGINES


def test_unregister_closes_the_generic_panels_again():
    import addon
    opened = [panel for panel in ui.generic_panels() if "WHITTED_GL" in panel.COMPAT_ENGINES]
    addon.unregister()
    try:
        assert not panel_listing.panels_for("WHITTED_GL")
        assert not hasattr(bpy.types, "WHITTED_GL_LIGHT_PT_light")
    finally:
        addon.register()
    assert all("WHITTED_GL" in panel.COMPAT_ENGINES for panel in opened)


def test_the_engine_panels_draw_without_errors():
    """Each engine panel's draw() on a real scene (a UILayout stand-in records the calls)."""
    import blender_util as bu
    scene = bu.open_blend("whitted")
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
    context = panel_listing.Context(scene=scene, engine="WHITTED_GL", light=light.data, camera=camera.data, object=obj,
                      material=obj.active_material, world=scene.world, view_layer=scene.view_layers[0])
    drawn = []
    for panel_class in ui.ENGINE_PANELS:
        assert panel_class.poll(context), panel_class.__name__
        attributes = {name: getattr(panel_class, name) for name in ("needs", "output_type") if hasattr(panel_class, name)}
        panel = SimpleNamespace(layout=Layout(), **attributes)   # a panel instance's attributes, without Blender
        if hasattr(panel_class, "draw_header"):
            panel_class.draw_header(panel, context)
        panel_class.draw(panel, context)
        drawn.append(panel_class.__name__)
    assert len(drawn) == len(ui.ENGINE_PANELS)
