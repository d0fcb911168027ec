"""Panels: only what the engine honours. Blender's generic panels (those it opens to every render engine
through 'BLENDER_RENDER') that apply are opened to this engine, as Cycles' add-on does, less an exclude
list; the engine draws its own small panels for what only Cycles' or EEVEE's panels show (light, camera
depth of field, material and world surface, preview, film). Cycles' classes are never touched: all its
panels share one COMPAT_ENGINES set, so adding the engine to one of them would show all of them.
"""

import bpy

from . import passes as render_passes

ENGINE = "WHITTED_GL"

# Generic panels that do not apply: light probes (not modelled), the generic light panel (the engine's
# own shows what it models), and Freestyle's (EXCLUDED_WORDS: no lines are drawn over this engine's
# renders). Stereoscopy's are open: each view is rendered through its own eye.
EXCLUDED_WORDS = ("freestyle",)
EXCLUDED = {
    "DATA_PT_light", "NODE_DATA_PT_light", "DATA_PT_lightprobe", "DATA_PT_lightprobe_display",
    "DATA_PT_lightprobe_visibility", "DATA_PT_context_lightprobe", "DATA_PT_lightprobe_parallax",
    "DATA_PT_distance",            # a light's custom clipping distance (EEVEE's)
}


def generic_panels() -> list:
    """Blender's panels for every render engine, less EXCLUDED."""
    return [panel for panel in bpy.types.Panel.__subclasses__()
            if "BLENDER_RENDER" in getattr(panel, "COMPAT_ENGINES", ()) and panel.__name__ not in EXCLUDED
            and not any(word in panel.__name__.lower() for word in EXCLUDED_WORDS)]


class EnginePanel:
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    COMPAT_ENGINES = {ENGINE}
    needs = ""   # the context attribute (light, camera, material, world) the panel shows, if any

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES and (not cls.needs or getattr(context, cls.needs) is not None)


class WHITTED_GL_PT_settings(EnginePanel, bpy.types.Panel):
    bl_label = "Whitted GL"
    bl_context = "render"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = True   # keyframe buttons: the settings are animatable
        props = context.scene.whitted_gl
        column = layout.column()
        column.prop(props, "samples")
        column.prop(props, "viewport_samples", text="Viewport")
        column.prop(props, "adaptive_samples", text="Adaptive")
        row = column.row()
        row.active = props.adaptive_samples > 0
        row.prop(props, "adaptive_threshold", text="Threshold")
        column.separator()
        column.prop(props, "max_depth")
        column.prop(props, "min_contribution")
        column.prop(props, "shadow_samples")
        column.prop(props, "specular_model")
        column.prop(props, "tile_size")


class WHITTED_GL_PT_film(EnginePanel, bpy.types.Panel):
    bl_label = "Film"
    bl_context = "render"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        column = layout.column()
        column.prop(context.scene.whitted_gl, "pixel_filter", text="Filter")
        column.prop(context.scene.render, "filter_size", text="Width")
        column.prop(context.scene.render, "film_transparent", text="Transparent")


class WHITTED_GL_LIGHT_PT_light(EnginePanel, bpy.types.Panel):
    bl_label = "Light"
    bl_context = "data"
    needs = "light"

    def draw(self, context):
        light = context.light
        layout = self.layout
        layout.row().prop(light, "type", expand=True)
        layout.use_property_split = True
        column = layout.column()
        column.prop(light, "color")
        column.prop(light, "energy")
        if light.type in {"POINT", "SPOT"}:
            column.prop(light, "shadow_soft_size", text="Radius")
        elif light.type == "SUN":
            column.prop(light, "angle")
        elif light.type == "AREA":
            column.prop(light, "shape")
            sub = column.column(align=True)
            if light.shape in {"SQUARE", "DISK"}:
                sub.prop(light, "size")
            else:
                sub.prop(light, "size", text="Size X")
                sub.prop(light, "size_y", text="Y")
        if light.type == "SPOT":
            column.separator()
            column.prop(light, "spot_size", text="Spot Size")
            column.prop(light, "spot_blend", text="Blend")
        column.separator()
        column.prop(light, "use_shadow", text="Cast Shadow")


class WHITTED_GL_OBJECT_PT_ray_visibility(EnginePanel, bpy.types.Panel):
    """Inside Blender's Visibility panel (which has Holdout): the ray kinds the tracer traces."""
    bl_label = "Ray Visibility"
    bl_context = "object"
    bl_parent_id = "OBJECT_PT_visibility"
    needs = "object"

    def draw(self, context):
        obj = context.object
        layout = self.layout
        layout.use_property_split = True
        column = layout.column(heading="Visible to", align=True)
        column.prop(obj, "visible_camera", text="Camera")
        column.prop(obj, "visible_glossy", text="Reflection")
        column.prop(obj, "visible_transmission", text="Transmission")
        column.prop(obj, "visible_shadow", text="Shadow")


class WHITTED_GL_VIEWLAYER_PT_passes(EnginePanel, bpy.types.Panel):
    """The passes the engine renders (addon/passes.py), under Cycles' names."""
    bl_label = "Passes"
    bl_context = "view_layer"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layer = context.view_layer
        column = layout.column(heading="Data", align=True)
        for switch in render_passes.LAYER_PASSES:
            column.prop(layer, switch)
        layout.column(heading="Denoising").prop(context.scene.whitted_gl, "denoising_data", text="Data")


class WHITTED_GL_CAMERA_PT_dof(EnginePanel, bpy.types.Panel):
    bl_label = "Depth of Field"
    bl_context = "data"
    needs = "camera"

    def draw_header(self, context):
        self.layout.prop(context.camera.dof, "use_dof", text="")

    def draw(self, context):
        dof = context.camera.dof
        layout = self.layout
        layout.use_property_split = True
        layout.active = dof.use_dof
        column = layout.column()
        column.prop(dof, "focus_object", text="Focus on Object")
        sub = column.column()
        sub.active = dof.focus_object is None
        sub.prop(dof, "focus_distance", text="Distance")
        column.prop(dof, "aperture_fstop", text="F-Stop")


class WHITTED_GL_MATERIAL_PT_context(EnginePanel, bpy.types.Panel):
    bl_label = ""
    bl_context = "material"
    bl_options = {"HIDE_HEADER"}

    @classmethod
    def poll(cls, context):
        return (context.material or context.object) and super().poll(context)

    def draw(self, context):
        layout = self.layout
        obj = context.object
        if obj is not None:
            row = layout.row()
            row.template_list("MATERIAL_UL_matslots", "", obj, "material_slots", obj, "active_material_index",
                              rows=3)
            column = row.column(align=True)
            column.operator("object.material_slot_add", icon="ADD", text="")
            column.operator("object.material_slot_remove", icon="REMOVE", text="")
            layout.template_ID(obj, "active_material", new="material.new")
        elif context.material is not None:
            layout.template_ID(context.space_data, "pin_id")


class PreviewPanel(EnginePanel):
    """The tab's material or world in Blender's preview scene, rendered by this engine (addon/preview.py)."""
    bl_label = "Preview"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        self.layout.template_preview(getattr(context, self.needs))


class WHITTED_GL_MATERIAL_PT_preview(PreviewPanel, bpy.types.Panel):
    bl_context = needs = "material"


class WHITTED_GL_WORLD_PT_preview(PreviewPanel, bpy.types.Panel):
    bl_context = needs = "world"


class SurfacePanel(EnginePanel):
    """The Surface input of the node tree of the tab's material or world, as Blender's node view."""
    bl_label = "Surface"
    output_type = ""   # the output node it shows

    def draw(self, context):
        tree = getattr(context, self.needs).node_tree
        output = tree.get_output_node("ALL") if tree is not None else None
        if output is None or output.bl_idname != self.output_type:
            self.layout.label(text="No output node")
            return
        self.layout.template_node_view(tree, output, output.inputs["Surface"])


class WHITTED_GL_MATERIAL_PT_surface(SurfacePanel, bpy.types.Panel):
    bl_context = needs = "material"
    output_type = "ShaderNodeOutputMaterial"


class WHITTED_GL_WORLD_PT_surface(SurfacePanel, bpy.types.Panel):
    bl_context = needs = "world"
    output_type = "ShaderNodeOutputWorld"


ENGINE_PANELS = (WHITTED_GL_PT_settings, WHITTED_GL_PT_film, WHITTED_GL_LIGHT_PT_light,
                 WHITTED_GL_OBJECT_PT_ray_visibility, WHITTED_GL_VIEWLAYER_PT_passes, WHITTED_GL_CAMERA_PT_dof,
                 WHITTED_GL_MATERIAL_PT_context, WHITTED_GL_MATERIAL_PT_preview, WHITTED_GL_MATERIAL_PT_surface,
                 WHITTED_GL_WORLD_PT_preview, WHITTED_GL_WORLD_PT_surface)
_opened: list = []


def register():
    for panel in ENGINE_PANELS:
        bpy.utils.register_class(panel)
    for panel in generic_panels():
        if ENGINE not in panel.COMPAT_ENGINES:
            panel.COMPAT_ENGINES.add(ENGINE)
            _opened.append(panel)


def unregister():
    for panel in _opened:
        panel.COMPAT_ENGINES.discard(ENGINE)
    _opened.clear()
    for panel in reversed(ENGINE_PANELS):
        bpy.utils.unregister_class(panel)
