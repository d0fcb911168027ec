"""What changed in a scene between two updates of a render session, as its exporter knows it.

The session re-packs and re-sends only what a change touches, and starts the samples over when anything
changed; ``Change.ALL`` (the default) is a scene the session has not seen."""

from __future__ import annotations

import enum


class Change(enum.Flag):
    NONE = 0
    SPHERES = enum.auto()      # spheres added, removed or reshaped, or their materials or tags reassigned
    TRANSFORMS = enum.auto()   # the same spheres moved or scaled: a BVH may be refitted rather than rebuilt
    MATERIALS = enum.auto()
    LIGHTS = enum.auto()
    WORLD = enum.auto()
    CAMERA = enum.auto()
    SETTINGS = enum.auto()
    ALL = SPHERES | TRANSFORMS | MATERIALS | LIGHTS | WORLD | CAMERA | SETTINGS
