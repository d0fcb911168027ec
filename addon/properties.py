"""The engine's settings, stored on the scene (``scene.whitted_gl``); every property is animatable."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty


class WhittedGLSceneSettings(bpy.types.PropertyGroup):
    max_depth: IntProperty(
        name="Max Depth", description="Ray segments per path: 1 traces camera rays only, each further "
        "level one reflection or refraction", default=5, min=1, max=32)
    min_contribution: FloatProperty(
        name="Min Contribution", description="Reflected and refracted rays whose weight falls below this "
        "are not traced (0: always trace up to Max Depth)", default=0.001, min=0.0, max=1.0,
        precision=4, step=0.01)
    samples: IntProperty(
        name="Samples", description="Camera samples per pixel (anti-aliasing, depth of field)",
        default=2, min=1, max=65536)
    viewport_samples: IntProperty(
        name="Viewport Samples", description="Samples per pixel the 3D view's Rendered mode refines to "
        "(0: keep refining)", default=16, min=0, max=65536)
    adaptive_samples: IntProperty(
        name="Adaptive Samples", description="Extra camera samples for pixels that differ from a "
        "neighbour after the first Samples (Whitted's adaptive supersampling; 0: off)",
        default=16, min=0, max=65536)
    adaptive_threshold: FloatProperty(
        name="Adaptive Threshold", description="Contrast |a - b| / (a + b) with a neighbouring pixel that "
        "earns a pixel the adaptive samples", default=0.05, min=0.0, max=1.0, precision=3, step=0.5)
    shadow_samples: IntProperty(
        name="Shadow Samples",
        description="Shadow rays per sized light (soft shadows), and for a world that lights, per camera sample",
        default=1, min=1, max=1024)
    specular_model: EnumProperty(
        name="Specular", description="Highlight model",
        items=[("GGX", "GGX", "Microfacet highlights (as Cycles' Principled BSDF)"),
               ("PHONG", "Phong", "The classic Phong highlight, exponent from roughness")],
        default="GGX")
    pixel_filter: EnumProperty(
        name="Pixel Filter", description="Reconstruction filter (its width is Film > Pixel Filter width)",
        items=[("BLACKMAN_HARRIS", "Blackman-Harris", "As Cycles"), ("BOX", "Box", "Box filter")],
        default="BLACKMAN_HARRIS")
    denoising_data: BoolProperty(
        name="Denoising Data", description="Render the Denoising Normal and Denoising Albedo passes, for the "
        "compositor's Denoise node", default=False)
    tile_size: IntProperty(
        name="Tile Size", description="Pixels per side of a render tile: the image updates tile by tile "
        "(Esc is honoured within one GPU call at any size)", default=128, min=8, max=8192)


def register():
    bpy.utils.register_class(WhittedGLSceneSettings)
    bpy.types.Scene.whitted_gl = PointerProperty(type=WhittedGLSceneSettings, name="Whitted GL")


def unregister():
    del bpy.types.Scene.whitted_gl
    bpy.utils.unregister_class(WhittedGLSceneSettings)
