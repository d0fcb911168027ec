"""The viewport's export cache: :class:`SceneExporter` keeps the last export between depsgraph updates,
reads again only what the updates touched, and says what changed as a ``tracer.Change``."""

from __future__ import annotations

from dataclasses import replace

from ..tracer_link import tracer
from .reader import SceneReader
from .result import Export

# Updated IDs that change nothing the tracer models, or only what every sync reads again anyway (the
# world) or the view reads at each redraw (the scene's settings, the camera): they need no reading.
UNREAD_TYPES = {"Scene", "World", "Camera", "Screen", "WindowManager", "Workspace", "Image", "Text"}


def what_to_read(updates) -> tuple[bool, set[str]]:
    """From ``depsgraph.updates``: (whether every object must be read again, the names of objects
    whose transform alone changed). A Scene update with no flags (a selection) needs neither."""
    moved, everything = set(), False
    types = {update.id.__class__.__name__ for update in updates}
    for update in updates:
        kind = update.id.__class__.__name__
        if kind == "Object":
            if update.id.type == "CAMERA":   # the view reads it at each redraw
                continue
            if update.is_updated_geometry or update.is_updated_shading:
                everything = True
            elif update.is_updated_transform:
                moved.add(update.id.original.name if update.id.original is not None else update.id.name)
        elif kind == "Scene":
            everything = everything or update.is_updated_geometry
        elif kind == "ShaderNodeTree":   # a node group's edit, unless a material's or world's own tree
            everything = everything or not types & {"Material", "World"}
        elif kind not in UNREAD_TYPES:
            everything = True
    return everything, moved


def changes_between(old: "tracer.Scene", new: "tracer.Scene") -> "tracer.Change":
    """What differs, by value, between two exports of a scene (their cameras aside)."""
    change = tracer.Change.NONE
    if new.spheres != old.spheres:
        moved = replace(old.spheres, centers=new.spheres.centers, radii=new.spheres.radii) == new.spheres
        change |= tracer.Change.TRANSFORMS if moved else tracer.Change.SPHERES
    if new.materials != old.materials:
        change |= tracer.Change.MATERIALS
    if new.lights != old.lights:
        change |= tracer.Change.LIGHTS
    if new.world != old.world:
        change |= tracer.Change.WORLD
    return change


class SceneExporter:
    """Depsgraph -> :class:`Export` (without a camera or settings), kept between calls: :meth:`sync` reads
    every object instance the first time and where the updates say an object changed other than by its
    transform, takes new transforms in place where they say only that, and reads nothing for a selection."""

    def __init__(self):
        self.exported: Export | None = None   # the last sync's
        self.exports = 0                      # full reads, for tests and the benchmark
        self._reader: SceneReader | None = None
        self._object_names: frozenset = frozenset()

    def sync(self, depsgraph) -> "tracer.Change":
        """Bring the export up to date with ``depsgraph``; what changed since the last sync
        (``Change.ALL`` the first time)."""
        names = frozenset(obj.name for obj in depsgraph.objects)
        everything, moved = what_to_read(depsgraph.updates) if self._reader is not None else (True, set())
        if everything or names != self._object_names or (moved and not self._reader.move(depsgraph, moved)):
            self._reader = SceneReader()
            self._reader.collect(depsgraph)
            self.exports += 1
        exported = self._reader.export(depsgraph.scene)
        change = tracer.Change.ALL if self.exported is None else changes_between(self.exported.scene, exported.scene)
        self.exported, self._object_names = exported, names
        return change
