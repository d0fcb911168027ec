"""How to render: the settings besides the scene, and the render passes they can ask for."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from .scene_checks import SceneError, checked_number

MAX_INT = 2 ** 31 - 1   # the GPU's int uniforms (samples per pixel, sizes)
# Render passes besides the image (RenderSettings.passes), as Cycles names them, and their channels: the
# mean over a pixel's camera samples of what its camera ray meets first (the index passes: its first
# sample's). Depth is along the view axis (1e10 where the ray leaves the scene), normal and position are
# in world space, mist goes from 0 at World.mist_start to 1 past mist_start + mist_depth, albedo is the
# surface's colour for the compositor's Denoise node.
PASSES = {"depth": 1, "normal": 3, "position": 3, "mist": 1, "albedo": 3, "object_index": 1, "material_index": 1}
FIRST_SAMPLE_PASSES = ("object_index", "material_index")   # an average of indices means nothing


@dataclass
class RenderSettings:
    """How to render. ``max_depth`` counts ray segments (1: camera rays only, no reflections);
    a reflected or refracted ray is traced only while its weight is >= ``min_contribution`` (0: always).
    ``region`` = (x, y, width, height) from the top-left renders a crop of the frame. ``accel`` picks
    brute force or a BVH over the spheres ('auto': the BVH from a measured sphere count on).
    Adaptive supersampling (Whitted's answer to aliasing): when ``adaptive_spp`` > 0, pixels whose colour
    or coverage after the first ``spp`` samples differs from a 4-neighbour's by more than
    ``adaptive_threshold`` (|a - b| / (a + b), worst channel) get ``adaptive_spp`` more samples."""
    width: int = 640
    height: int = 480
    spp: int = 1
    max_depth: int = 5
    min_contribution: float = 0.001
    shadow_samples: int = 4
    specular: Literal["phong", "ggx"] = "ggx"
    pixel_filter: Literal["box", "blackman-harris"] = "blackman-harris"
    filter_width: float = 1.5
    tile_size: int = 128
    region: tuple[int, int, int, int] | None = None
    accel: Literal["auto", "bvh", "none"] = "auto"
    adaptive_spp: int = 0
    adaptive_threshold: float = 0.05
    passes: tuple[str, ...] = ()   # render passes besides the image: names from PASSES

    def validate(self) -> None:
        for name, low in (("width", 1), ("height", 1), ("spp", 1), ("max_depth", 1), ("shadow_samples", 1),
                          ("tile_size", 8)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or not low <= value <= MAX_INT:
                raise SceneError(f"render.{name}: must be an integer from {low} to {MAX_INT:,}, got {value!r}")
        if self.max_depth > 32:
            raise SceneError(f"render.max_depth: at most 32, got {self.max_depth}")
        self.min_contribution = checked_number(self.min_contribution, "render.min_contribution", 0.0, 1.0)
        if self.specular not in ("phong", "ggx"):
            raise SceneError(f"render.specular: 'phong' or 'ggx', got {self.specular!r}")
        if self.pixel_filter not in ("box", "blackman-harris"):
            raise SceneError(f"render.pixel_filter: 'box' or 'blackman-harris', got {self.pixel_filter!r}")
        self.filter_width = checked_number(self.filter_width, "render.filter_width", 0.0, 16.0, low_open=True)
        if not isinstance(self.adaptive_spp, (int, np.integer)) or isinstance(self.adaptive_spp, bool) \
                or not 0 <= self.adaptive_spp <= MAX_INT:
            raise SceneError(f"render.adaptive_spp: must be an integer from 0 to {MAX_INT:,}, got {self.adaptive_spp!r}")
        self.adaptive_threshold = checked_number(self.adaptive_threshold, "render.adaptive_threshold", 0.0)
        if self.accel not in ("auto", "bvh", "none"):
            raise SceneError(f"render.accel: 'auto', 'bvh' or 'none', got {self.accel!r}")
        if not isinstance(self.passes, (list, tuple)) or not set(self.passes) <= set(PASSES):
            raise SceneError(f"render.passes: a list of {', '.join(PASSES)}, got {self.passes!r}")
        self.passes = tuple(name for name in PASSES if name in self.passes)
        if self.region is not None:
            try:
                x, y, w, h = (int(v) for v in self.region)
            except (TypeError, ValueError):
                raise SceneError(f"render.region: expected 4 integers (x, y, width, height), got {self.region!r}") from None
            if w < 1 or h < 1 or x < 0 or y < 0 or x + w > self.width or y + h > self.height:
                raise SceneError(f"render.region: {self.region} is not inside {self.width}x{self.height}")
            self.region = (x, y, w, h)

    def window(self) -> tuple[int, int, int, int]:
        return self.region or (0, 0, self.width, self.height)


def with_settings(settings: RenderSettings, **overrides) -> RenderSettings:
    """A validated copy of ``settings`` with the given fields replaced (None values are ignored)."""
    changed = replace(settings, **{k: v for k, v in overrides.items() if v is not None})
    changed.validate()
    return changed
