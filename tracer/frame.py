"""The order in which both renderers visit lights (a light's place selects its sample scramble)."""

from __future__ import annotations

from .scene import Scene

LIGHT_ORDER = ("point", "spot", "sun", "area")


def ordered_lights(scene: Scene) -> list:
    """Lights in the order both renderers visit them: by type (LIGHT_ORDER), then as in the scene."""
    return [light for kind in LIGHT_ORDER for light in scene.lights if light.type == kind]
