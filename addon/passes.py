"""Render passes: the view layer's pass switches -> the tracer's passes (tracer's PASSES), registered in
Blender's render result and written under Cycles' names, so that the compositor's nodes (Denoise, ID
Mask, Defocus, Mist) find them where they look for Cycles'."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .tracer_link import tracer


class BlenderPass(NamedTuple):
    name: str          # in the render result, as Cycles names it
    source: str        # the tracer's pass it shows
    channels: str      # channel ids
    kind: str          # "VALUE", "VECTOR" or "COLOR"


# View layer switch -> the pass it asks for.
LAYER_PASSES = {
    "use_pass_z": BlenderPass("Depth", "depth", "Z", "VALUE"),
    "use_pass_mist": BlenderPass("Mist", "mist", "Z", "VALUE"),
    "use_pass_normal": BlenderPass("Normal", "normal", "XYZ", "VECTOR"),
    "use_pass_position": BlenderPass("Position", "position", "XYZ", "VECTOR"),
    "use_pass_object_index": BlenderPass("IndexOB", "object_index", "X", "VALUE"),
    "use_pass_material_index": BlenderPass("IndexMA", "material_index", "X", "VALUE"),
}
# The engine's Denoising Data switch (Render Properties > Whitted GL): guides for the Denoise node.
DENOISING_PASSES = (BlenderPass("Denoising Normal", "normal", "XYZ", "VECTOR"),
                    BlenderPass("Denoising Albedo", "albedo", "RGB", "COLOR"))


def wanted(scene, view_layer) -> list[BlenderPass]:
    """The passes besides Combined that ``view_layer`` of ``scene`` asks for."""
    asked = [blender_pass for switch, blender_pass in LAYER_PASSES.items() if getattr(view_layer, switch, False)]
    if scene.whitted_gl.denoising_data:
        asked += DENOISING_PASSES
    return asked


def tracer_passes(scene, view_layer) -> tuple[str, ...]:
    """The tracer's passes the Blender passes show, in the tracer's order."""
    sources = {blender_pass.source for blender_pass in wanted(scene, view_layer)}
    return tuple(name for name in tracer.PASSES if name in sources)


def blender_layout(passes: dict, scene, view_layer) -> dict[str, np.ndarray]:
    """The tracer's passes (region-sized, row 0 at the top) as Blender's render result takes them: by
    Blender pass name, bottom row first, float32."""
    return {blender_pass.name: np.ascontiguousarray(passes[blender_pass.source][::-1], dtype=np.float32)
            for blender_pass in wanted(scene, view_layer)}
