"""One read of a depsgraph's object instances: the spheres (from meshes, point clouds, metaballs and,
in a preview, stand-ins), their materials, the lights, and what was left out."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from .. import materials as material_mapping, preview
from ..world_nodes import world_of
from ..tracer_link import tracer
from .colors import instance_colors, point_colors, sphere_color
from .lights import convert_light
from .instances import UnexpectedInstances, geometry_instances, pass_over
from .meshes import MeshSpheres, mesh_spheres, read
from .objects import ObjectTags, matrix_of, object_material, object_materials, slot_material, uniform_scales
from .points import MetaballObject, metaball_family, point_cloud_points
from .result import Export

IGNORED_TYPES = {"CAMERA", "EMPTY", "LIGHT_PROBE", "SPEAKER", "ARMATURE", "LATTICE"}


class SceneReader:
    """What a depsgraph's object instances give the tracer: :meth:`collect` reads every one (once per
    reader), :meth:`move` takes only new transforms, :meth:`export` gives the scene read. It keeps no Blender
    data (a depsgraph lives for one call): just names and what was read from them."""

    def __init__(self, preview_camera: np.ndarray | None = None):
        self.preview_camera = preview_camera   # a preview's camera position: stand-ins for other shapes
        self.warnings: list[str] = []
        self.left_out: dict[str, str] = {}
        self.materials: list = []
        self.material_index: dict[str, int] = {}
        self.color_sources: list = []   # per material: where its spheres' base colours come from, or None
        self.slot_index: dict[tuple[int, int, int], int] = {}   # (object, mesh pointers, slot) -> material
        self.mesh_cache: dict[int, object] = {}
        # Spheres as placed: each one's instance matrix, local centre and radius, material and object name;
        # placed (and checked for a uniform scale) together at the end.
        self.matrices, self.local_centers, self.local_radii, self.sphere_materials, self.sphere_names = [], [], [], [], []
        self.sphere_tags: list[ObjectTags] = []
        self.sphere_colors: list = []   # each sphere's own base colour (3,), or None: its material's
        # Point clouds' and bulk-read instances' spheres, placed when read (never moved in place: not_movable), as
        # (world centres (n, 3), radii (n,), material indices (n,), tags, base colours (n, 3) or None) per
        # cloud: too many to place one by one.
        self.placed_points: list[tuple[np.ndarray, np.ndarray, np.ndarray, ObjectTags, np.ndarray | None]] = []
        self.metaball_objects: list[MetaballObject] = []   # added per family once all are read
        self.lights: list = []
        # For move(): the sphere rows and the light of each object seen as itself (not as an instance),
        # and the objects that are instanced or instance others (moving them moves other objects' spheres).
        self.own_spheres: dict[str, list[int]] = {}
        self.own_light: dict[str, int] = {}
        self.not_movable: set[str] = set()
        self._placed: tuple | None = None   # placed_spheres(), until move() moves spheres

    def material(self, blender_material) -> int:
        key = blender_material.name_full if blender_material is not None else ""
        if key not in self.material_index:
            self.material_index[key] = len(self.materials)
            self.materials.append(material_mapping.convert_material(blender_material, self.warnings))
            self.color_sources.append(material_mapping.base_color_source(blender_material, self.warnings))
        return self.material_index[key]

    def leave_out(self, name: str, reason: str) -> None:
        self.left_out.setdefault(name, reason)

    def slot_materials(self, obj, slots: np.ndarray) -> np.ndarray:
        """The material indices of the object's material ``slots`` (an array), each converted once; an
        object's slots are looked up once too (the instances of one object share them). Keyed by object and
        mesh: geometry-nodes instances of different meshes come as one temporary object, reused."""
        def index(slot: int) -> int:
            key = (obj.as_pointer(), obj.data.as_pointer(), slot)
            if key not in self.slot_index:
                self.slot_index[key] = self.material(slot_material(obj, slot))
            return self.slot_index[key]

        if len(slots) == 1:   # one piece: most meshes
            return np.array([index(int(slots[0]))], dtype=np.int64)
        distinct, inverse = np.unique(slots, return_inverse=True)
        return np.array([index(int(slot)) for slot in distinct], dtype=np.int64)[inverse.reshape(-1)]

    def object_spheres(self, obj, name: str) -> tuple[MeshSpheres, np.ndarray] | str:
        """The spheres of ``obj``'s mesh (read once per mesh) and their material indices, or why it has none
        ("" for an empty mesh, such as an instancer's own geometry, which shows nothing)."""
        mesh = obj.data
        key = mesh.as_pointer()
        if key not in self.mesh_cache:
            self.mesh_cache[key] = mesh_spheres(mesh)
        spheres = self.mesh_cache[key]
        if isinstance(spheres, str):
            return spheres
        if spheres.mixed and len({m.name_full for m in object_materials(obj) if m is not None}) > 1:
            self.warnings.append(f"object {name!r}: several materials on one sphere; the first is used")
        return spheres, self.slot_materials(obj, spheres.slots)

    def add_mesh(self, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> None:
        found = self.object_spheres(obj, name)
        if isinstance(found, str):
            if found and not self.add_stand_in(obj, name, matrix, tags):
                self.leave_out(name, found)
            return
        spheres, sphere_materials = found
        colors = {m: self.own_color(obj, m, name) for m in set(sphere_materials.tolist())}
        for center, radius, material in zip(spheres.centers, spheres.radii, sphere_materials):
            self.add_sphere(matrix, center, float(radius), int(material), name, tags, colors[material])

    def own_color(self, obj, material: int, name: str) -> np.ndarray | None:
        """A sphere's own base colour where its material takes one per sphere (colors.sphere_color)."""
        source = self.color_sources[material]
        return None if source is None else sphere_color(obj, source, name, self.materials[material].name,
                                                        self.warnings)

    def add_stand_in(self, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> bool:
        """In a preview only: a floor plane as the floor sphere, any other shape as its bounding sphere
        (preview.py). False where there is no preview or no stand-in."""
        if self.preview_camera is None:
            return False
        material = object_material(obj)
        floor = None
        if obj.type == "MESH":
            co = read(obj.data.attributes["position"].data, "vector", np.float32, 3).astype(np.float64)
            floor = preview.floor_sphere(co @ matrix[:3, :3].T + matrix[:3, 3], self.preview_camera)
        if floor is not None:
            tags = ObjectTags(preview.floor_tags(material), tags.holdout, tags.pass_index)
        sphere = floor or preview.bounding_sphere(obj, matrix)
        if sphere is None:
            return False
        self.add_sphere(np.eye(4), sphere[0], sphere[1], self.material(material), name, tags)
        return True

    def add_sphere(self, matrix: np.ndarray, center, radius: float, material: int, name: str,
                   tags: ObjectTags, color: np.ndarray | None = None) -> None:
        self.sphere_tags.append(tags)
        self.sphere_colors.append(color)
        self.matrices.append(matrix)
        self.local_centers.append(center)
        self.local_radii.append(radius)
        self.sphere_materials.append(material)
        self.sphere_names.append(name)

    def add_point_cloud(self, obj, name: str, matrix: np.ndarray, tags: ObjectTags) -> None:
        """Every point of a point cloud as a sphere of its radius and the object's first material, as
        Cycles renders it (which ignores a material_index attribute there); points of radius 0 show
        nothing and are dropped."""
        if len(obj.data.points) == 0:
            return
        positions, radii = point_cloud_points(obj.data)
        scale = uniform_scales(matrix[None])[0]
        if not scale > 0:   # 0, or NaN: not a uniform scale
            self.leave_out(name, "point cloud at scale 0" if scale == 0 else "point cloud under a non-uniform scale")
            return
        shown = radii > 0
        material = self.material(object_material(obj))
        source = self.color_sources[material]
        colors = None if source is None else point_colors(obj, source, name, self.materials[material].name,
                                                          self.warnings)
        self.placed_points.append((positions[shown] @ matrix[:3, :3].T + matrix[:3, 3], radii[shown] * scale,
                                   np.full(int(shown.sum()), material, dtype=np.int64), tags,
                                   None if colors is None else colors[shown]))

    def placed_spheres(self) -> tuple["tracer.Spheres", list]:
        """World-space spheres and the materials they use; spheres under a non-uniform scale or at scale 0
        (which Cycles renders as nothing) are left out."""
        matrices = np.array(self.matrices, dtype=np.float64).reshape(-1, 4, 4)
        scales = uniform_scales(matrices)
        keep = scales > 0
        names = np.array(self.sphere_names, dtype=object)
        for name in names[np.isnan(scales)]:
            self.leave_out(name, "sphere under a non-uniform scale")
        for name in names[scales == 0]:
            self.leave_out(name, "sphere at scale 0")
        centers = np.array(self.local_centers, dtype=np.float64).reshape(-1, 3)
        world = np.einsum("nij,nj->ni", matrices[:, :3, :3], centers) + matrices[:, :3, 3]
        radii = np.array(self.local_radii, dtype=np.float64) * scales
        materials = np.array(self.sphere_materials, dtype=np.int64)
        tags = [np.array([getattr(t, name) for t in self.sphere_tags], dtype=dtype)
                for name, dtype in (("visibility", np.int64), ("holdout", bool), ("pass_index", np.int64))]
        placed = [(world[keep], radii[keep], materials[keep], *(column[keep] for column in tags))]
        placed += [(c, r, m, np.full(len(r), t.visibility), np.full(len(r), t.holdout), np.full(len(r), t.pass_index))
                   for c, r, m, t, _ in self.placed_points]
        columns = [np.concatenate(column) for column in zip(*placed)]
        colors = self.own_colors(keep)
        used, materials = np.unique(columns[2], return_inverse=True)
        spheres = tracer.Spheres(columns[0], columns[1], materials.reshape(-1),
                                 *tracer.sphere_tags_or_none(*columns[3:]), color=colors)
        return spheres, [self.materials[i] for i in used]

    def own_colors(self, keep: np.ndarray) -> np.ndarray | None:
        """Every placed sphere's base colour, its material's where it has none of its own (None: none has)."""
        listed = [color for color, kept in zip(self.sphere_colors, keep) if kept]
        clouds = [(colors, m) for _, _, m, _, colors in self.placed_points]
        if all(color is None for color in listed) and all(colors is None for colors, _ in clouds):
            return None
        material_colors = np.array([m.color for m in self.materials]).reshape(-1, 3)
        kept_materials = np.array(self.sphere_materials, dtype=np.int64)[keep]
        own = [material_colors[m] if color is None else color for color, m in zip(listed, kept_materials)]
        return np.concatenate([np.array(own).reshape(-1, 3)]
                              + [material_colors[m] if colors is None else colors for colors, m in clouds])

    def add_metaballs(self) -> None:
        """The metaball objects read, family by family (:func:`metaball_family`)."""
        families: dict[str, list[MetaballObject]] = {}
        for member in self.metaball_objects:
            families.setdefault(metaball_family(member.name)[0], []).append(member)
        for members in families.values():
            basis = min(members, key=lambda member: metaball_family(member.name)[1])
            material = self.material(basis.material)
            for member in members:
                self.add_metaball(member, basis.threshold, material)
            notes = []
            others = Counter(kind for member in members for kind in member.others)
            if others:
                notes.append(", ".join(f"{count} {kind} element{'s' * (count > 1)}" for kind, count in
                                       sorted(others.items())) + " not modelled (only balls are)")
            if sum(len(member.balls) for member in members) > 1:
                notes.append("balls are rendered as separate spheres (no blending)")
            if notes:   # one line for the family, whatever it holds
                self.warnings.append(f"metaball {basis.name!r}: {'; '.join(notes)}")

    def add_metaball(self, member: MetaballObject, threshold: float, material: int) -> None:
        if np.isnan(uniform_scales(member.matrix[None]))[0]:
            self.leave_out(member.name, "metaball under a non-uniform scale")
            return
        if not member.balls:
            self.leave_out(member.name, "metaball without ball elements")
            return
        for center, radius, stiffness in member.balls:
            if stiffness > threshold:
                # An isolated ball's field s (1 - d^2/R^2)^3 equals the threshold at this distance.
                surface = radius * math.sqrt(1.0 - (threshold / stiffness) ** (1.0 / 3.0))
                self.add_sphere(member.matrix, center, surface, material, member.name, member.tags)

    @tracer.small_pages()   # arrays of millions of instances: see tracer/memory.py
    def collect(self, depsgraph) -> None:
        """Read every object instance ``depsgraph`` shows (after :meth:`__init__`: once per reader); an
        instancer's geometry-nodes instances in bulk where they can be (:meth:`add_geometry_instances`).
        Where the depsgraph does not list them as expected, everything is read again one by one."""
        try:
            self._collect(depsgraph, in_bulk=self.preview_camera is None)   # a preview's stand-ins: one by one
        except UnexpectedInstances:
            self.__init__(self.preview_camera)
            self._collect(depsgraph, in_bulk=False)
        self.add_metaballs()

    def _collect(self, depsgraph, in_bulk: bool) -> None:
        """Every instance, one by one except an instancer's run of instances read in bulk: the depsgraph lists
        an object's instances together, so the run is passed over without a look at each (half the time of
        looking), checked at its last instance and by none of them coming later."""
        read_in_bulk, one_by_one = set(), set()
        instances = iter(depsgraph.object_instances)
        for instance in instances:
            if in_bulk and instance.is_instance:
                instancer = instance.parent
                name = instancer.original.name
                if name in read_in_bulk:
                    raise UnexpectedInstances(name)
                if name not in one_by_one:
                    count = self.add_geometry_instances(instancer, name)
                    if count:
                        read_in_bulk.add(name)
                        pass_over(instances, instance, count, name)
                        continue
                    one_by_one.add(name)
            self.add_instance(instance)

    def add_geometry_instances(self, instancer, name: str) -> int:
        """``instancer``'s geometry-nodes instances read in bulk (instances.py) and placed as its meshes'
        spheres, with their own base colours where a material takes them; how many, or 0, with nothing
        placed, where they are to be read one by one."""
        instances = geometry_instances(instancer)
        if instances is None:
            return 0
        found = [self.object_spheres(mesh, name) for mesh in instances.meshes]
        self.not_movable.add(name)
        for why in found:   # first, as one by one the meshes are read before the spheres are placed
            if isinstance(why, str) and why:
                self.leave_out(name, why)
        scales = uniform_scales(instances.matrices)
        for reason, where in (("sphere under a non-uniform scale", np.isnan(scales)), ("sphere at scale 0", scales == 0)):
            if where.any():
                self.leave_out(name, reason)
        tags = ObjectTags.of(instancer)
        for reference, spheres in enumerate(found):
            if isinstance(spheres, str):
                continue
            reference_spheres, materials = spheres
            rows = np.flatnonzero((scales > 0) & (instances.references == reference))
            matrices = instances.matrices[rows]
            centers = np.einsum("kij,sj->ksi", matrices[:, :3, :3], reference_spheres.centers) + matrices[:, None, :3, 3]
            radii = scales[rows, None] * reference_spheres.radii
            colors = self.reference_colors(instances, reference, rows, materials, name)
            self.placed_points.append((centers.reshape(-1, 3), radii.reshape(-1),
                                       np.tile(materials, len(rows)), tags, colors))
        return len(instances.references)

    def reference_colors(self, instances, reference: int, rows: np.ndarray, materials: np.ndarray,
                        name: str) -> np.ndarray | None:
        """The base colours (len(rows) x spheres, 3) of instances ``rows`` of one reference whose spheres have
        ``materials``: their own where a material takes one per sphere, else the material's; None where no
        material does."""
        if all(self.color_sources[m] is None for m in materials):
            return None
        colors = np.empty((len(rows), len(materials), 3))
        for material in np.unique(materials):   # each material's expression evaluated once
            source = self.color_sources[material]
            own = None if source is None else instance_colors(
                instances.meshes[reference], instances.points, rows, source, name, self.materials[material].name,
                self.warnings)
            colors[:, materials == material] = self.materials[material].color if own is None else own[:, None]
        return colors.reshape(-1, 3)

    def add_instance(self, instance) -> None:
        obj = instance.object
        kind = obj.type
        if kind in IGNORED_TYPES or (hasattr(instance, "show_self") and not instance.show_self):
            return
        original = obj.original if obj.original is not None else obj
        name = original.name
        if instance.is_instance:
            self.not_movable.update((name, instance.parent.original.name))
        elif kind not in ("MESH", "LIGHT"):
            self.not_movable.add(name)
        matrix = matrix_of(instance.matrix_world)
        tags = ObjectTags.of(obj, instance.parent) if instance.is_instance else ObjectTags.of(obj)
        if kind == "LIGHT":
            light = convert_light(obj.data, matrix, name, self.warnings)
            if light is None:
                self.not_movable.add(name)   # moved, it may light again: collect it again
            else:
                if not instance.is_instance:
                    self.own_light[name] = len(self.lights)
                self.lights.append(light)
        elif kind == "META":
            self.metaball_objects.append(MetaballObject.read(obj, name, matrix, tags))
        elif kind == "MESH" and original.type == "META":
            self.not_movable.add(name)   # a metaball family's surface: its objects' balls are the spheres
        elif kind == "MESH":
            first = len(self.matrices)
            self.add_mesh(obj, name, matrix, tags)
            if len(self.matrices) > first and not instance.is_instance:
                self.own_spheres.setdefault(name, []).extend(range(first, len(self.matrices)))
        elif kind == "POINTCLOUD":
            self.add_point_cloud(obj, name, matrix, tags)
        elif not self.add_stand_in(obj, name, matrix, tags):
            self.leave_out(name, kind.lower().replace("_", " "))

    def move(self, depsgraph, names) -> bool:
        """Take the new transforms of the objects ``names`` (each seen as itself: a sphere or a light);
        False, with nothing changed, when one of them is not such an object, or is a light that its new
        transform leaves out (collect again)."""
        objects = {name: depsgraph.objects.get(name) for name in names}
        if any(obj is None or name in self.not_movable or obj.is_instancer for name, obj in objects.items()):
            return False
        matrices = {name: matrix_of(obj.matrix_world) for name, obj in objects.items()}
        lights = {name: convert_light(objects[name].data, matrices[name], name, [])
                  for name in matrices if name in self.own_light}
        if None in lights.values():
            return False
        for name, matrix in matrices.items():
            for row in self.own_spheres.get(name, ()):
                self.matrices[row] = matrix
                self._placed = None
        for name, light in lights.items():
            self.lights[self.own_light[name]] = light
        return True

    def export(self, scene) -> Export:
        """The scene read, with ``scene``'s world; without a camera (the caller's view gives one)."""
        world_warnings: list[str] = []
        world = world_of(scene.world, world_warnings)
        if self._placed is None:
            self._placed = self.placed_spheres()
        spheres, materials = self._placed
        return Export(tracer.Scene(camera=None, spheres=spheres, materials=materials, lights=list(self.lights),
                                   world=world),
                      found=self.warnings + world_warnings, left_out_reasons=dict(self.left_out))

