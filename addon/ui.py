"""Panels: the engine's own Render Properties panel, and Blender's standard panels that apply
(output, dimensions, camera, light, material, world, colour management) opened to the engine through
their ``COMPAT_ENGINES``, as Cycles and BlendLuxCore do."""

import bpy

ENGINE = "WHITTED_GL"

# Generic panels (those Blender opens to every render engine, 'BLENDER_RENDER') that do not apply.
EXCLUDED = {
    "DATA_PT_light",               # Cycles' light panel below shows what is modelled (and more)
    "DATA_PT_lightprobe", "DATA_PT_lightprobe_display", "DATA_PT_lightprobe_visibility",
    "DATA_PT_context_lightprobe", "DATA_PT_lightprobe_parallax", "EEVEE_MATERIAL_PT_viewport_settings",
}
# Cycles panels that show exactly the node-based data this engine reads.
CYCLES_PANELS = {
    "CYCLES_LIGHT_PT_light", "CYCLES_LIGHT_PT_beam_shape", "CYCLES_PT_context_material",
    "CYCLES_MATERIAL_PT_surface", "CYCLES_WORLD_PT_surface", "CYCLES_CAMERA_PT_dof",
    "CYCLES_CAMERA_PT_dof_aperture", "CYCLES_RENDER_PT_film", "CYCLES_RENDER_PT_film_pixel_filter",
    "CYCLES_RENDER_PT_film_transparency", "NODE_CYCLES_LIGHT_PT_light", "NODE_CYCLES_LIGHT_PT_beam_shape",
}


def compatible_panels():
    panels = []
    for panel in bpy.types.Panel.__subclasses__():
        engines = getattr(panel, "COMPAT_ENGINES", None)
        if not isinstance(engines, set):
            continue
        name = panel.__name__
        if ("BLENDER_RENDER" in engines and name not in EXCLUDED) or name in CYCLES_PANELS:
            panels.append(panel)
    return panels


class WHITTED_GL_PT_settings(bpy.types.Panel):
    bl_idname = "WHITTED_GL_PT_settings"
    bl_label = "Whitted GL"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {ENGINE}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = True   # keyframe buttons: the settings are animatable
        props = context.scene.whitted_gl
        column = layout.column()
        column.prop(props, "samples")
        column.prop(props, "viewport_samples")
        column.prop(props, "adaptive_samples")
        row = column.row()
        row.active = props.adaptive_samples > 0
        row.prop(props, "adaptive_threshold")
        column.prop(props, "max_depth")
        column.prop(props, "min_contribution")
        column.prop(props, "shadow_samples")
        column.prop(props, "specular_model")
        column.prop(props, "pixel_filter")
        column.prop(context.scene.render, "filter_size", text="Filter Width")
        column.prop(props, "tile_size")


_added: list = []


def register():
    bpy.utils.register_class(WHITTED_GL_PT_settings)
    for panel in compatible_panels():
        if ENGINE not in panel.COMPAT_ENGINES:
            panel.COMPAT_ENGINES.add(ENGINE)
            _added.append(panel)


def unregister():
    for panel in _added:
        panel.COMPAT_ENGINES.discard(ENGINE)
    _added.clear()
    bpy.utils.unregister_class(WHITTED_GL_PT_settings)
