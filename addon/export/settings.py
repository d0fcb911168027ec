"""The frame and the engine's render settings, as Blender's render properties and the panel give them."""

from __future__ import annotations

import numpy as np

from ..tracer_link import tracer


def frame_size(render) -> tuple[int, int]:
    scale = render.resolution_percentage
    return max(1, render.resolution_x * scale // 100), max(1, render.resolution_y * scale // 100)


def border_region(render, width: int, height: int):
    """The border rectangle as Blender computes it, (x, y, w, h) from the top-left, or None."""
    if not render.use_border:
        return None
    def pixel(fraction, size):   # as Blender computes its border: float32 product, truncated
        return int(np.float32(fraction) * np.float32(size))

    xmin, xmax = pixel(render.border_min_x, width), pixel(render.border_max_x, width)
    ymin, ymax = pixel(render.border_min_y, height), pixel(render.border_max_y, height)
    if xmax - xmin < 1 or ymax - ymin < 1 or (xmin, ymin, xmax, ymax) == (0, 0, width, height):
        return None
    return (xmin, height - ymax, xmax - xmin, ymax - ymin)



def render_settings(scene, width: int, height: int, passes: tuple[str, ...] = ()) -> "tracer.RenderSettings":
    """The engine's settings for a ``width`` x ``height`` frame and the tracer's render ``passes``."""
    props = scene.whitted_gl
    render = scene.render
    return tracer.RenderSettings(
        width=width, height=height, spp=int(props.samples), max_depth=int(props.max_depth),
        min_contribution=float(props.min_contribution), shadow_samples=int(props.shadow_samples),
        specular=props.specular_model.lower(), pixel_filter=props.pixel_filter.lower().replace("_", "-"),
        filter_width=max(float(render.filter_size), 0.01), tile_size=int(props.tile_size),
        adaptive_spp=int(props.adaptive_samples), adaptive_threshold=float(props.adaptive_threshold),
        region=border_region(render, width, height), passes=passes)

