"""Every sphere a Blender user makes (issue 13): UV and ico spheres smoothed by a Subdivision Surface
modifier (their outline against Cycles'), the copies of an Array modifier and of Realize Instances,
point clouds (PointCloud objects and geometry-nodes points), every metaball object of a family; and
what is no sphere left out: a sphere with faces deleted, a smoothed cube, an egg, a ring."""

import math

import bmesh
import numpy as np
import pytest

import bpy
from mathutils import Matrix, Vector

import blender_util as bu
from addon import engine, export
from addon.export.reader import SceneReader


def exported():
    return export.export_scene(bpy.context.evaluated_depsgraph_get())


def camera_scene():
    scene = bu.empty_scene()
    bu.set_resolution(scene, 32, 24)
    bu.add_camera(scene, (0, -20, 0), (0, 0, 0))
    return scene


def uv_sphere(segments=32, rings=16, radius=1.0):
    return lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=rings, radius=radius)


def ico_sphere(subdivisions, radius=1.0):
    return lambda bm: bmesh.ops.create_icosphere(bm, subdivisions=subdivisions, radius=radius)


def subdivided(obj, levels):
    """``obj`` under a Subdivision Surface modifier of ``levels`` (none for 0)."""
    if levels:
        modifier = obj.modifiers.new("Subdivision", "SUBSURF")
        modifier.levels = modifier.render_levels = levels
    return obj


def surface_radius(obj) -> float:
    """The radius of the sphere with the surface area of ``obj``'s evaluated mesh."""
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    return math.sqrt(sum(polygon.area for polygon in mesh.polygons) / (4 * math.pi))


def assert_spheres(result, expected, tolerance=1e-5):
    """The exported spheres are ``expected``, (x, y, z, r, material name) rows in any order."""
    spheres, materials = result.scene.spheres, result.scene.materials
    got = sorted((*np.round(c, 4), r, materials[m].name)
                 for c, r, m in zip(spheres.centers, spheres.radii, spheres.materials))
    expected = sorted((*np.round(c, 4), r, name) for *c, r, name in expected)
    assert [row[4] for row in got] == [row[4] for row in expected]
    np.testing.assert_allclose([row[:4] for row in got], [row[:4] for row in expected], atol=tolerance)


# ---- smoothed spheres ----------------------------------------------------------------------------

@pytest.mark.parametrize("make, levels", [(uv_sphere(), 1), (uv_sphere(), 2), (uv_sphere(), 3),
                                          (uv_sphere(64, 32), 2), (ico_sphere(2), 2), (ico_sphere(3), 1)],
                         ids=["uv-1", "uv-2", "uv-3", "uv64-2", "ico2-2", "ico3-1"])
def test_a_sphere_smoothed_by_subdivision_surface_is_one_sphere_of_its_surface_radius(make, levels):
    scene = camera_scene()
    obj = subdivided(bu.add_bmesh_object(scene, "Smooth", make, location=(1, 2, 3)), levels)
    result = exported()
    assert result.left_out == []
    (center,), (radius,) = result.scene.spheres.centers, result.scene.spheres.radii
    np.testing.assert_allclose(center, (1, 2, 3), atol=1e-5)
    assert radius == pytest.approx(surface_radius(obj), rel=1e-6)


def coverage(scene) -> np.ndarray:
    return bu.render(scene)[..., 3]


@pytest.mark.parametrize("eye", [(0, -6, 0), (0, -0.001, 6), (3.4, -3.4, 3.4)], ids=["side", "top", "oblique"])
def test_the_outline_of_a_smoothed_uv_sphere_matches_cycles(eye):
    """Blender's default UV sphere (32 x 16) under Subdivision Surface level 2, about 20 px in radius:
    the alpha of Cycles' render of the mesh against ours of the sphere. Measured: the outline lies
    within 0.07 px of Cycles' on average (the pole-flattened mesh's outline is 0.5% out of round)."""
    scene = bu.empty_scene()
    bu.set_resolution(scene, 64, 64)
    bu.black_world(scene)
    scene.render.film_transparent = True
    bu.add_camera(scene, eye, (0, 0, 0), lens=70)
    obj = subdivided(bu.add_bmesh_object(scene, "Smooth", uv_sphere(), material=bu.diffuse_material()), 2)
    for polygon in obj.data.polygons:
        polygon.use_smooth = True
    bu.use_cycles_whitted(scene, max_depth=1, samples=64)
    cycles = coverage(scene)
    scene.render.engine = "WHITTED_GL"
    scene.whitted_gl.samples = 64
    ours = coverage(scene)
    radius_px = math.sqrt(cycles.sum() / math.pi)
    outline_px = (ours.sum() - cycles.sum()) / (2 * math.pi * radius_px)
    print(f"{eye}: radius {radius_px:.1f} px, our outline {outline_px:+.3f} px from Cycles', "
          f"largest alpha difference {np.abs(ours - cycles).max():.2f}")
    assert abs(outline_px) < 0.15
    assert np.abs(ours - cycles).max() < 0.3


def capped_cylinder(bm):
    """A ring: a short closed cylinder, every vertex at one distance from its centre."""
    bmesh.ops.create_cone(bm, cap_ends=True, segments=32, radius1=1.0, radius2=1.0, depth=0.3)


def half_sphere(capped):
    def build(bm):
        uv_sphere()(bm)
        bmesh.ops.bisect_plane(bm, geom=bm.verts[:] + bm.edges[:] + bm.faces[:], plane_co=(0, 0, 0),
                               plane_no=(0, 0, 1), clear_inner=True)
        if capped:
            bmesh.ops.holes_fill(bm, edges=bm.edges[:])
    return build


def sphere_with_faces_deleted(count=None):
    """A UV sphere with its first ``count`` faces (all where None) deleted, its vertices kept on the sphere."""
    def build(bm):
        uv_sphere()(bm)
        bmesh.ops.delete(bm, geom=bm.faces[:count], context="FACES_ONLY")
    return build


def egg(bm):
    uv_sphere()(bm)
    bmesh.ops.scale(bm, vec=(1, 1, 1.03), verts=bm.verts)


@pytest.mark.parametrize("make, levels, reason", [
    (lambda bm: bmesh.ops.create_cube(bm, size=2), 2, "mesh, not a sphere"),    # spread 3.1%
    (uv_sphere(16, 8), 2, "mesh, not a sphere"),                                 # lumpy: 3.4%
    (egg, 0, "mesh, not a sphere"),
    (egg, 2, "mesh, not a sphere"),
    (capped_cylinder, 0, "mesh, not a sphere"),
    (half_sphere(capped=True), 0, "mesh, not a sphere"),
    (half_sphere(capped=False), 0, "mesh, open (edges of one face: an uncapped tube, a sphere with faces deleted), "
                                   "not a closed sphere"),
    (sphere_with_faces_deleted(), 0, "mesh, no faces, not a sphere"),   # Cycles shows no vertex or edge
], ids=["smoothed-cube", "smoothed-16x8", "egg", "smoothed-egg", "ring", "capped-half", "open-half", "no-faces"])
def test_what_is_not_a_sphere_stays_left_out(make, levels, reason):
    scene = camera_scene()
    subdivided(bu.add_bmesh_object(scene, "Shape", make), levels)
    result = exported()
    assert len(result.scene.spheres) == 0
    assert result.left_out == [f"Shape ({reason})"]


def test_a_sphere_with_faces_deleted_is_left_out_with_a_warning():
    scene = camera_scene()
    bu.add_bmesh_object(scene, "Holed", sphere_with_faces_deleted(3))
    result = exported()
    assert len(result.scene.spheres) == 0
    assert result.warnings[0] == ("left out 1 object it cannot model (only spheres are rendered): 1 mesh, open "
                                  "(edges of one face: an uncapped tube, a sphere with faces deleted), not a "
                                  "closed sphere (Holed)")
    with pytest.raises(engine.RenderFailed, match=r"nothing to render: .*open \(edges of one face"):
        engine.render_scene(bpy.context.evaluated_depsgraph_get())


# ---- several spheres in one mesh -----------------------------------------------------------------

def arrayed(obj, count, offset):
    modifier = obj.modifiers.new("Array", "ARRAY")
    modifier.count = count
    modifier.use_relative_offset = False
    modifier.use_constant_offset = True
    modifier.constant_offset_displace = offset
    return obj


@pytest.mark.parametrize("levels", [0, 2])
def test_the_copies_of_an_array_modifier_are_spheres_that_move_with_their_object(levels):
    scene = camera_scene()
    obj = arrayed(subdivided(bu.add_bmesh_object(scene, "Row", uv_sphere(radius=0.5), location=(0, 0, 1),
                                                 material=bu.diffuse_material("row")), levels), 3, (2, 0, 0))
    radius = 0.5 if levels == 0 else surface_radius(obj) / math.sqrt(3)   # three spheres share the area
    reader = SceneReader()
    reader.collect(bpy.context.evaluated_depsgraph_get())
    spheres = reader.export(scene).scene.spheres
    np.testing.assert_allclose(sorted(spheres.centers.tolist()), [(0, 0, 1), (2, 0, 1), (4, 0, 1)], atol=1e-5)
    np.testing.assert_allclose(spheres.radii, radius, rtol=1e-5)
    obj.location = (0, 1, 1)     # seen as itself: the viewport moves its spheres without exporting
    bpy.context.view_layer.update()
    assert reader.move(bpy.context.evaluated_depsgraph_get(), {"Row"})
    np.testing.assert_allclose(sorted(reader.export(scene).scene.spheres.centers.tolist()),
                               [(0, 1, 1), (2, 1, 1), (4, 1, 1)], atol=1e-5)


def test_a_mesh_of_spheres_with_one_piece_not_a_sphere_is_left_out():
    scene = camera_scene()

    def sphere_and_cube(bm):
        uv_sphere()(bm)
        bmesh.ops.create_cube(bm, size=1.0, matrix=Matrix.Translation((3, 0, 0)))
    bu.add_bmesh_object(scene, "Mixed", sphere_and_cube)
    result = exported()
    assert len(result.scene.spheres) == 0
    assert result.left_out == ["Mixed (mesh of 2 pieces, 1 not a sphere)"]


def test_realized_instances_are_spheres_with_their_own_materials():
    """Geometry nodes: two lines of UV-sphere instances, one red and one blue, joined and realized into
    one mesh of four spheres."""
    scene = camera_scene()
    holder = bpy.data.objects.new("Realized", bpy.data.meshes.new("Realized"))
    scene.collection.objects.link(holder)
    tree, _, output = bu.add_node_tree(holder, "Realized spheres")
    nodes, links = tree.nodes, tree.links
    join = nodes.new("GeometryNodeJoinGeometry")
    for z, color in ((0.0, "red"), (2.0, "blue")):
        line = nodes.new("GeometryNodeMeshLine")
        line.inputs["Count"].default_value = 2
        line.inputs["Start Location"].default_value = (0, 0, z)
        line.inputs["Offset"].default_value = (3, 0, 0)
        sphere = nodes.new("GeometryNodeMeshUVSphere")
        sphere.inputs["Radius"].default_value = 0.5
        material = nodes.new("GeometryNodeSetMaterial")
        material.inputs["Material"].default_value = bu.diffuse_material(color)
        instances = nodes.new("GeometryNodeInstanceOnPoints")
        links.new(sphere.outputs["Mesh"], material.inputs["Geometry"])
        links.new(line.outputs["Mesh"], instances.inputs["Points"])
        links.new(material.outputs["Geometry"], instances.inputs["Instance"])
        links.new(instances.outputs["Instances"], join.inputs["Geometry"])
    realize = nodes.new("GeometryNodeRealizeInstances")
    links.new(join.outputs["Geometry"], realize.inputs["Geometry"])
    links.new(realize.outputs["Geometry"], output.inputs["Geometry"])
    result = exported()
    assert result.left_out == []
    assert_spheres(result, [(0, 0, 0, 0.5, "red"), (0, 0, 2, 0.5, "blue"), (3, 0, 0, 0.5, "red"),
                            (3, 0, 2, 0.5, "blue")])


# ---- point clouds --------------------------------------------------------------------------------

@bu.needs_point_cloud_objects
def test_every_point_of_a_point_cloud_object_is_a_sphere_of_its_radius():
    """200,000 points read as one batch (1,000,000 export in about 0.3 s); points of radius 0 show
    nothing in Cycles and are dropped."""
    scene = camera_scene()
    count = 200_000
    rng = np.random.default_rng(13)
    positions = rng.uniform(-5, 5, (count, 3)).astype(np.float32)
    radii = rng.uniform(0.01, 0.05, count).astype(np.float32)
    radii[:10] = 0.0
    cloud = bu.add_point_cloud(scene, "Cloud", positions, radii, bu.diffuse_material("dust"))
    cloud.location, cloud.scale = (1, 2, 3), (2, 2, 2)
    result = exported()
    spheres = result.scene.spheres
    assert len(spheres) == count - 10 and result.left_out == []
    for row in (0, 1, 99_999, len(spheres) - 1):
        np.testing.assert_allclose(spheres.centers[row], 2 * positions[10 + row] + (1, 2, 3), rtol=1e-6)
        assert spheres.radii[row] == pytest.approx(2 * radii[10 + row], rel=1e-6)
    assert [m.name for m in result.scene.materials] == ["dust"]


@bu.needs_point_cloud_objects
def test_a_point_cloud_takes_its_first_material_and_cycles_default_radius():
    """As Cycles renders it: a material_index attribute changes nothing (measured in Cycles 5.0.1: both
    points red), and points without a radius attribute are 0.01 in radius."""
    scene = camera_scene()
    cloud = bu.add_point_cloud(scene, "Pair", [(0, 0, 0), (1, 0, 0)])
    for color in ("red", "blue"):
        cloud.data.materials.append(bu.diffuse_material(color))
    cloud.data.attributes.new("material_index", "INT", "POINT").data.foreach_set("value", [0, 1])
    assert_spheres(exported(), [(0, 0, 0, 0.01, "red"), (1, 0, 0, 0.01, "red")], tolerance=1e-8)


@bu.needs_point_cloud_objects
def test_an_empty_or_stretched_point_cloud():
    scene = camera_scene()
    scene.collection.objects.link(bpy.data.objects.new("Empty cloud", bpy.data.pointclouds.new("Empty cloud")))
    bu.add_point_cloud(scene, "Stretched", [(0, 0, 0), (1, 0, 0)]).scale = (1, 1, 2)
    result = exported()
    assert len(result.scene.spheres) == 0
    assert result.left_out == ["Stretched (point cloud under a non-uniform scale)"]


def test_geometry_nodes_mesh_to_points_are_spheres():
    scene = camera_scene()
    holder = bpy.data.objects.new("Points", bpy.data.meshes.new("Points"))
    holder.location = (0, 0, 1)
    scene.collection.objects.link(holder)
    holder.data.materials.append(bu.diffuse_material("points"))
    tree, _, output = bu.add_node_tree(holder, "Grid points")
    grid = tree.nodes.new("GeometryNodeMeshGrid")
    grid.inputs["Size X"].default_value = grid.inputs["Size Y"].default_value = 2.0
    grid.inputs["Vertices X"].default_value = grid.inputs["Vertices Y"].default_value = 3
    to_points = tree.nodes.new("GeometryNodeMeshToPoints")
    to_points.inputs["Radius"].default_value = 0.2
    material = tree.nodes.new("GeometryNodeSetMaterial")
    material.inputs["Material"].default_value = bpy.data.materials["points"]
    tree.links.new(grid.outputs["Mesh"], to_points.inputs["Mesh"])
    tree.links.new(to_points.outputs["Points"], material.inputs["Geometry"])
    tree.links.new(material.outputs["Geometry"], output.inputs["Geometry"])
    result = exported()
    assert result.left_out == []
    assert_spheres(result, [(x, y, 1, 0.2, "points") for x in (-1, 0, 1) for y in (-1, 0, 1)])


def test_a_mesh_ground_of_radius_1e9_is_the_analytic_sphere():
    """A UV sphere scaled by 1e9 under a camera 1.5 above its top: the fit's float32 rounding (radius
    1.00000021) put the top 215 units above where it is, the camera inside, and the render black."""
    scene = camera_scene()
    ground = bu.add_sphere(scene, (0, 0, -1e9), 1.0, bu.diffuse_material("ground"), "Ground")
    ground.scale = (1e9,) * 3
    result = exported()
    (row,) = [i for i, r in enumerate(result.scene.spheres.radii) if r > 1]
    assert result.scene.spheres.radii[row] == 1e9
    np.testing.assert_array_equal(result.scene.spheres.centers[row], (0.0, 0.0, -1e9))


@pytest.mark.parametrize("radius,center", [(0.37, (0.1, -2.5, 3.25)), (1.7e-3, (0.0, 0.0, 0.0)), (123.4, (1e4, 0, 0))])
def test_an_exact_spheres_radius_and_center_are_the_numbers_that_made_it(radius, center):
    scene = camera_scene()
    bu.add_sphere(scene, center, radius, bu.diffuse_material("m"), "Made", 64, 32)
    spheres = exported().scene.spheres
    assert spheres.radii.tolist() == [radius]
    # The object's location is Blender's float32; the mesh's rounding adds nothing to it.
    np.testing.assert_array_equal(spheres.centers[0], np.asarray(center, dtype=np.float32))


# ---- metaballs -----------------------------------------------------------------------------------

def add_metaball(scene, name, location, balls, threshold=0.6, scale=1.0, material=None):
    data = bpy.data.metaballs.new(name)
    data.threshold = threshold
    data.resolution = data.render_resolution = 0.05
    for center, radius in balls:
        element = data.elements.new()
        element.co, element.radius = center, radius
    if material is not None:
        data.materials.append(material)
    obj = bpy.data.objects.new(name, data)
    obj.location, obj.scale = location, (scale, scale, scale)
    scene.collection.objects.link(obj)
    return obj


def test_a_metaballs_balls_render_whatever_other_elements_it_has():
    """Two balls and a cube rendered nothing, with two warnings that contradicted each other ("left out ...
    non-ball elements" and "balls are rendered as separate spheres"), then "nothing to render"."""
    scene = camera_scene()
    obj = add_metaball(scene, "Mixed", (0, 0, 0), [((0, 0, 0), 1.0), ((2, 0, 0), 1.0)], material=bu.diffuse_material("m"))
    obj.data.elements.new(type="CUBE").co = (0, 2, 0)
    negative = obj.data.elements.new()
    negative.co, negative.use_negative = (0, 0, 2), True
    result = exported()
    assert_spheres(result, [(0, 0, 0, ball_radius(1.0, 0.6), "m"), (2, 0, 0, ball_radius(1.0, 0.6), "m")])
    assert result.left_out == []
    assert result.warnings == ["metaball 'Mixed': 1 cube element, 1 negative ball element not modelled (only balls "
                               "are); balls are rendered as separate spheres (no blending)"]


def ball_radius(radius, threshold, stiffness=2.0):
    return radius * math.sqrt(1.0 - (threshold / stiffness) ** (1.0 / 3.0))


def test_every_metaball_object_of_every_family_is_exported():
    """Family "Ball": its basis Ball and Ball.001, which Blender draws through the basis (its threshold
    and material); family "Blob": Blob.002 and its basis Blob.001. Each object's balls lie where
    Blender's own surface for the family is."""
    scene = camera_scene()
    add_metaball(scene, "Ball", (0, 0, 0), [((0, 0, 0), 1.0)], material=bu.diffuse_material("basis"))
    add_metaball(scene, "Ball.001", (4, 0, 0), [((0, 0, 0), 1.0), ((0, 0, 2), 0.8)], threshold=0.3, scale=1.5,
                 material=bu.diffuse_material("member"))
    add_metaball(scene, "Blob.002", (0, 6, 0), [((0, 0, 0), 1.2)], material=bu.diffuse_material("blob member"))
    add_metaball(scene, "Blob.001", (0, 9, 0), [((0, 0, 0), 1.0)], material=bu.diffuse_material("blob"))
    result = exported()
    assert_spheres(result, [
        (0, 0, 0, ball_radius(1.0, 0.6), "basis"), (0, 6, 0, ball_radius(1.2, 0.6), "blob"),
        (0, 9, 0, ball_radius(1.0, 0.6), "blob"), (4, 0, 0, 1.5 * ball_radius(1.0, 0.6), "basis"),
        (4, 0, 3, 1.5 * ball_radius(0.8, 0.6), "basis")])
    assert result.left_out == []
    assert result.warnings == ["2 metaballs: balls are rendered as separate spheres (no blending) (Ball, Blob.001)"]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    spheres = result.scene.spheres
    for instance in depsgraph.object_instances:
        if instance.object.type == "MESH":   # a family's surface, as Blender polygonises it
            surface = np.array([instance.matrix_world @ Vector(v.co) for v in instance.object.data.vertices])
            gaps = np.linalg.norm(surface[:, None] - spheres.centers[None], axis=2) - spheres.radii[None]
            assert np.abs(gaps.min(axis=1)).max() < 0.05, instance.object.original.name
