"""Export of the committed blend scenes against their descriptions in blend_scenes/build.py, and of
cameras against Blender's own view frame."""

import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import bpy
from mathutils import Vector

import blender_util as bu
from addon import export, report
from blend_scenes.build import SCENES


def exported(depsgraph=None):
    return export.export_scene(depsgraph or bpy.context.evaluated_depsgraph_get())


def sphere_rows(scene):
    """Sorted (x, y, z, r, material name) rows of an exported scene."""
    rows = [(*c, r, scene.materials[m].name) for c, r, m in
            zip(scene.spheres.centers, scene.spheres.radii, scene.spheres.materials)]
    return sorted(rows, key=lambda row: (round(row[3], 4), round(row[0], 4), round(row[1], 4), round(row[2], 4)))


def expected_rows(spec):
    rows = [(*center, radius, material) for center, radius, material in spec["spheres"]]
    if "collection" in spec:
        for instancer in spec["collection"]["instancers"]:
            angle, scale = instancer["rotation_z"], instancer["scale"]
            rotation = np.array([[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0],
                                 [0, 0, 1]])
            for center, radius, material in spec["collection"]["spheres"]:
                world = rotation @ (scale * np.array(center)) + np.array(instancer["location"])
                rows.append((*world, radius * scale, material))
    if "geometry_nodes" in spec:
        gn = spec["geometry_nodes"]
        for i in range(gn["count"]):
            center = np.array(gn["start"]) + i * np.array(gn["offset"])
            rows.append((*center, gn["radius"], gn["material"]))
    return sorted(rows, key=lambda row: (round(row[3], 4), round(row[0], 4), round(row[1], 4), round(row[2], 4)))


def test_every_committed_blend_file_is_described_and_saved_by_the_oldest_supported_blender():
    """Blender reads older files, not newer ones (4.x cannot read 5.0's format): the committed scenes are
    saved by 4.2 LTS, so that every supported version opens them (make test-versions opens each in each)."""
    files = sorted(path.stem for path in bu.BLEND_SCENES.glob("*.blend"))
    assert files == sorted(SCENES)
    for name in files:
        bu.open_blend(name)
        assert tuple(bpy.data.version[:2]) == (4, 2), f"{name}.blend was saved by Blender {bpy.data.version}"


@pytest.mark.parametrize("name", sorted(SCENES))
def test_spheres_of_every_blend_scene(name):
    bu.open_blend(name)
    result = exported()
    got, want = sphere_rows(result.scene), expected_rows(SCENES[name])
    assert len(got) == len(want), f"{name}: {len(got)} spheres exported, {len(want)} expected"
    for g, w in zip(got, want):
        np.testing.assert_allclose(g[:3], w[:3], atol=2e-4 * max(1.0, w[3]), err_msg=f"{name}: centre")
        np.testing.assert_allclose(g[3], w[3], rtol=1e-4, err_msg=f"{name}: radius")
        assert g[4] == w[4]


def light_direction(spec):
    if "direction" in spec:
        return np.array(spec["direction"]) / np.linalg.norm(spec["direction"])
    d = np.array(spec["look_at"]) - np.array(spec["location"])
    return d / np.linalg.norm(d)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_lights_of_every_blend_scene(name):
    bu.open_blend(name)
    lights = exported().scene.lights
    specs = SCENES[name]["lights"]
    assert len(lights) == len(specs)
    types = {"POINT": "point", "SPOT": "spot", "SUN": "sun", "AREA": "area"}
    for light, spec in zip(sorted(lights, key=lambda l: l.type), sorted(specs, key=lambda s: types[s["type"]])):
        assert light.type == types[spec["type"]]
        np.testing.assert_allclose(light.color, spec.get("color", (1, 1, 1)), rtol=1e-6)
        if light.type in ("point", "spot"):
            np.testing.assert_allclose(light.position, spec["location"], atol=1e-6)
            assert light.strength == pytest.approx(spec["energy"] / (4 * math.pi), rel=1e-6)
            assert light.radius == pytest.approx(spec.get("radius", 0.0), abs=1e-6)
        if light.type == "spot":
            np.testing.assert_allclose(light.direction, light_direction(spec), atol=1e-5)
            assert light.spot_angle_deg == pytest.approx(math.degrees(spec["spot_size"]), rel=1e-5)
            assert light.blend == pytest.approx(spec["spot_blend"], abs=1e-6)
        if light.type == "sun":
            np.testing.assert_allclose(light.direction, light_direction(spec), atol=1e-5)
            assert light.strength == pytest.approx(spec["strength"], rel=1e-6)
            assert light.angle_deg == pytest.approx(math.degrees(spec.get("angle", 0.0)), rel=1e-5)
    areas = {l.name if hasattr(l, "name") else i: l for i, l in enumerate(lights) if l.type == "area"}
    area_specs = [s for s in specs if s["type"] == "AREA"]
    for light, spec in zip([l for l in lights if l.type == "area"], area_specs):
        sx = spec["size"]
        sy = spec.get("size_y", sx) if spec["shape"] in ("RECTANGLE", "ELLIPSE") else sx
        np.testing.assert_allclose(light.size, (sx, sy), rtol=1e-6)
        assert light.shape == ("disk" if spec["shape"] in ("DISK", "ELLIPSE") else "rectangle")
        area = sx * sy * (math.pi / 4 if light.shape == "disk" else 1.0)
        assert light.strength == pytest.approx(spec["energy"] / (math.pi * area), rel=1e-6)
        np.testing.assert_allclose(light.position, spec["location"], atol=1e-6)
        np.testing.assert_allclose(light.direction, light_direction(spec), atol=1e-5)
    assert len(areas) == len(area_specs)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_world_camera_and_settings_of_every_blend_scene(name):
    spec = SCENES[name]
    scene = bu.open_blend(name)
    result = exported()
    world = spec["world"]
    np.testing.assert_allclose(result.scene.world.background, np.array(world["color"]) * world["strength"], rtol=1e-6)
    camera = result.scene.camera
    np.testing.assert_allclose(camera.position, spec["camera"]["position"], atol=1e-5)
    forward = np.array(spec["camera"]["look_at"]) - np.array(spec["camera"]["position"])
    np.testing.assert_allclose(camera.forward, forward / np.linalg.norm(forward), atol=1e-5)
    assert (result.settings.width, result.settings.height) == spec["resolution"]
    assert result.settings.filter_width == pytest.approx(scene.render.filter_size)
    assert result.settings.spp == scene.whitted_gl.samples
    assert result.left_out == [] or name == "mixed"


def test_material_mapping_of_the_principled_variants():
    bu.open_blend("materials")
    result = exported()
    by_name = {m.name: m for m in result.scene.materials}
    specs = SCENES["materials"]["materials"]
    diffuse = by_name["diffuse"]
    assert (diffuse.kd, diffuse.ks, diffuse.kr, diffuse.kt) == (1.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(diffuse.color, specs["diffuse"]["base"], rtol=1e-6)
    plastic = by_name["plastic"]
    assert plastic.fresnel == "dielectric" and plastic.kd == 1.0 and plastic.ks == pytest.approx(1.0)
    assert 0.0 < plastic.kr < 1.0 and plastic.roughness == pytest.approx(0.1)
    rough = by_name["rough_metal"]
    assert rough.fresnel == "conductor" and rough.kd == 0.0 and rough.ks == 1.0 and rough.kr == 0.0
    np.testing.assert_allclose(rough.specular_color, specs["rough_metal"]["base"], rtol=1e-6)
    mirror = by_name["smooth_metal"]
    assert mirror.fresnel == "conductor" and mirror.kd == 0.0 and mirror.kr == 1.0 and mirror.ks == 1.0
    np.testing.assert_allclose(mirror.specular_color, specs["smooth_metal"]["base"], rtol=1e-6)
    glass = by_name["glass"]
    assert (glass.kd, glass.kr, glass.kt, glass.fresnel) == (0.0, 1.0, 1.0, "dielectric")
    assert glass.ior == pytest.approx(1.45)
    emission = by_name["emission"]
    np.testing.assert_allclose(emission.emission, np.array(specs["emission"]["emission"]) * 3.0, rtol=1e-6)
    assert result.warnings == []
    # Shininess follows roughness: smoother is sharper.
    assert plastic.shininess > rough.shininess > by_name["diffuse"].shininess


def test_left_out_objects_are_named_once_in_one_warning(capfd):
    scene = bu.open_blend("mixed")
    scene.render.resolution_percentage = 25
    _, result, _ = bu.render_recorded(scene)
    assert sorted(n.split(" (")[0] for n in result.left_out) == sorted(i["name"] for i in SCENES["mixed"]["left_out"])
    left_out_warnings = [w for w in result.warnings if "left out" in w]
    assert len(left_out_warnings) == 1
    for item in SCENES["mixed"]["left_out"]:
        assert left_out_warnings[0].count(item["name"]) == 1
    printed = capfd.readouterr()
    console = printed.out + printed.err
    assert ("left out 3 objects it cannot model (only spheres are rendered): 1 mesh, 8 vertices, not a sphere "
            "(Cube); 1 sphere under a non-uniform scale (Ellipsoid); 1 mesh, not a sphere (Torus)") in console


def test_thousands_of_left_out_objects_give_one_short_line_grouped_by_reason():
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -10, 0), (0, 0, 0))
    cube = bpy.data.meshes.new("Cube")
    cube.from_pydata([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], [], [])
    for _ in range(3000):
        scene.collection.objects.link(bpy.data.objects.new("Cube", cube))
    bu.add_sphere(scene, (0, 0, 0), 1.0, name="Egg").scale = (1, 1, 2)
    bu.add_sphere(scene, (0, 0, 0), 1.0, name="Ball")
    result = exported()
    assert result.warnings == ["left out 3,001 objects it cannot model (only spheres are rendered): 3,000 mesh, "
                               "8 vertices, not a sphere (Cube, Cube.001, Cube.002, ...); 1 sphere under a "
                               "non-uniform scale (Egg)"]
    assert len(result.left_out) == 3001 and "Cube.2999 (mesh, 8 vertices, not a sphere)" in result.left_out


def test_warnings_that_differ_only_in_the_name_are_one_line_with_a_count():
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -10, 0), (0, 0, 0))
    bu.add_sphere(scene, (0, 0, 0), 1.0)
    for i in range(5):
        light = bpy.data.lights.new(f"Lamp {i}", "POINT")
        light.diffuse_factor = 0.5
        obj = bpy.data.objects.new(f"Lamp {i}", light)
        scene.collection.objects.link(obj)
    obj.data.specular_factor = 0.25
    assert exported().warnings == [
        "5 lights: diffuse factor 0.5 is not modelled (1 used) (Lamp 0, Lamp 1, Lamp 2, ...)",
        "light 'Lamp 4': specular factor 0.25 is not modelled (1 used)"]


def test_one_line_per_kind_keeps_the_names_as_blender_spells_them():
    lines = report.one_line_per_kind([
        "material \"Bob's\": metallic 0.5 is neither 0 nor 1", "material 'Plain': metallic 0.5 is neither 0 nor 1",
        "camera: panoramic cameras are not modelled", "camera: panoramic cameras are not modelled",
        "material 'Other': nothing connected"])
    assert lines == ["2 materials: metallic 0.5 is neither 0 nor 1 (Bob's, Plain)",
                     "camera: panoramic cameras are not modelled", "material 'Other': nothing connected"]


def test_build_py_builds_the_sphereflake_when_run_from_a_checkout(tmp_path):
    """As `blender -b --python blend_scenes/build.py -- sphereflake` runs it: a script whose folder's parent
    (the checkout) is on no path, so build.py must put it there before it describes the sphereflake."""
    checkout = tmp_path / "checkout"
    (checkout / "blend_scenes").mkdir(parents=True)
    shutil.copy(bu.BLEND_SCENES / "build.py", checkout / "blend_scenes" / "build.py")
    for package in ("tracer", "addon"):
        (checkout / package).symlink_to(bu.ROOT / package)
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    done = subprocess.run([sys.executable, str(checkout / "blend_scenes" / "build.py"), "sphereflake"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (checkout / "blend_scenes" / "sphereflake.blend").stat().st_size > 0


def test_instances_of_many_spheres_export_once_each():
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -10, 0), (0, 0, 0))
    material = bu.diffuse_material()
    source = bu.add_sphere(scene, (0, 0, 0), 0.25, material, "Source")
    collection = bpy.data.collections.new("One")
    scene.collection.objects.unlink(source)
    collection.objects.link(source)
    for i in range(50):
        empty = bpy.data.objects.new(f"Instance {i}", None)
        empty.instance_type = "COLLECTION"
        empty.instance_collection = collection
        empty.location = (i * 0.6, 0, 0)
        scene.collection.objects.link(empty)
    result = exported()
    assert len(result.scene.spheres) == 50
    np.testing.assert_allclose(sorted(result.scene.spheres.centers[:, 0]), [i * 0.6 for i in range(50)], atol=1e-5)
    assert len(result.scene.materials) == 1


# ---- cameras against Blender's own view frame ----------------------------------------------------

def tracer_frame(camera, width, height):
    """Image-plane corners at distance 1 (perspective) or in units (ortho): x range, y range."""
    half = np.array(camera.half_extent(width, height))
    shift = camera.shift * 2.0 * half.max()
    return (shift[0] - half[0], shift[0] + half[0]), (shift[1] - half[1], shift[1] + half[1])


@pytest.mark.parametrize("resolution,fit,shift,kind", [
    ((64, 48), "AUTO", (0.0, 0.0), "PERSP"),
    ((48, 64), "AUTO", (0.1, -0.2), "PERSP"),
    ((48, 64), "HORIZONTAL", (0.15, 0.05), "PERSP"),
    ((64, 48), "VERTICAL", (-0.1, 0.3), "PERSP"),
    ((64, 32), "AUTO", (0.2, 0.1), "ORTHO"),
    ((32, 64), "HORIZONTAL", (0.1, 0.2), "ORTHO"),
])
def test_camera_matches_blenders_view_frame(resolution, fit, shift, kind):
    scene = bu.empty_scene()
    bu.set_resolution(scene, *resolution)
    camera = bu.add_camera(scene, (1, -5, 2), (0, 0, 0), lens=42.0)
    camera.data.sensor_fit = fit
    camera.data.sensor_width, camera.data.sensor_height = 36.0, 20.0
    camera.data.shift_x, camera.data.shift_y = shift
    camera.data.type = kind
    camera.data.ortho_scale = 5.0
    bu.add_sphere(scene, (0, 0, 0), 1.0)
    result = exported()
    frame = [Vector(v) for v in camera.data.view_frame(scene=scene)]
    xs, ys = [v.x for v in frame], [v.y for v in frame]
    depth = -frame[0].z
    (x0, x1), (y0, y1) = tracer_frame(result.scene.camera, *resolution)
    scale = depth if kind == "PERSP" else 1.0
    np.testing.assert_allclose([x0 * scale, x1 * scale, y0 * scale, y1 * scale],
                               [min(xs), max(xs), min(ys), max(ys)], rtol=1e-5, atol=1e-6)
    assert result.scene.camera.projection == ("orthographic" if kind == "ORTHO" else "perspective")


def test_depth_of_field_and_focus_object():
    scene = bu.empty_scene()
    camera = bu.add_camera(scene, (0, -5, 0), (0, 0, 0), lens=50.0)
    target = bu.add_sphere(scene, (0, 3, 0), 1.0)
    camera.data.dof.use_dof = True
    camera.data.dof.aperture_fstop = 2.0
    camera.data.dof.focus_distance = 4.0
    cam = exported().scene.camera
    assert cam.aperture_radius == pytest.approx(0.050 / 4.0)
    assert cam.focus_distance == pytest.approx(4.0)
    camera.data.dof.focus_object = target
    assert exported().scene.camera.focus_distance == pytest.approx(8.0, rel=1e-5)


def test_resolution_percentage_border_and_filter():
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -5, 0), (0, 0, 0))
    bu.add_sphere(scene, (0, 0, 0), 1.0)
    bu.set_resolution(scene, 200, 100)
    scene.render.resolution_percentage = 50
    scene.render.filter_size = 2.25
    scene.render.use_border = True
    scene.render.border_min_x, scene.render.border_max_x = 0.25, 0.75
    scene.render.border_min_y, scene.render.border_max_y = 0.0, 0.5
    settings = exported().settings
    assert (settings.width, settings.height) == (100, 50)
    assert settings.region == (25, 25, 50, 25)    # from the top-left: the bottom half
    assert settings.filter_width == pytest.approx(2.25)


def test_unit_scale_does_not_change_the_export():
    from tracer import scene_to_dict
    scene = bu.open_blend("whitted")
    before = scene_to_dict(exported().scene)
    scene.unit_settings.system = "METRIC"
    scene.unit_settings.scale_length = 0.01
    after = scene_to_dict(exported().scene)
    assert before == after


def test_light_color_temperature_exposure_and_scaled_area():
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -5, 0), (0, 0, 0))
    bu.add_sphere(scene, (0, 0, 0), 1.0)
    light = bpy.data.lights.new("Area", "AREA")
    light.shape = "RECTANGLE"
    light.size, light.size_y = 1.0, 0.5
    light.energy = 100.0
    exposure = 1.0 if hasattr(light, "exposure") else 0.0   # Blender 4.4 added a light's exposure
    if exposure:
        light.exposure = exposure
    light.color = (1.0, 0.5, 0.25)
    obj = bpy.data.objects.new("Area", light)
    obj.scale = (2.0, 3.0, 1.0)
    obj.location = (0, 0, 3)
    scene.collection.objects.link(obj)
    (area,) = exported().scene.lights
    np.testing.assert_allclose(area.size, (2.0, 1.5), rtol=1e-6)
    assert area.strength == pytest.approx(100.0 * 2.0 ** exposure / (math.pi * 3.0), rel=1e-6)
    np.testing.assert_allclose(area.color, (1.0, 0.5, 0.25), rtol=1e-6)
    np.testing.assert_allclose(area.direction, (0, 0, -1), atol=1e-6)


def test_particle_instances_of_a_sphere():
    scene = bu.empty_scene()
    bu.add_camera(scene, (0, -10, 3), (0, 0, 0))
    ball = bu.add_sphere(scene, (0, 0, -50), 0.1, bu.diffuse_material(), "Ball")
    import bmesh
    mesh = bpy.data.meshes.new("Emitter")
    bm = bmesh.new()
    bmesh.ops.create_grid(bm, x_segments=4, y_segments=4, size=2.0)
    bm.to_mesh(mesh)
    bm.free()
    emitter = bpy.data.objects.new("Emitter", mesh)
    scene.collection.objects.link(emitter)
    modifier = emitter.modifiers.new("Particles", "PARTICLE_SYSTEM")
    settings = modifier.particle_system.settings
    settings.type = "HAIR"
    settings.count = 7
    settings.render_type = "OBJECT"
    settings.instance_object = ball
    settings.particle_size = 2.0
    settings.hair_length = 1.0            # hair instances are scaled by the hair length too
    settings.use_rotation_instance = False
    emitter.show_instancer_for_render = False
    emitter.show_instancer_for_viewport = False
    depsgraph = bpy.context.evaluated_depsgraph_get()
    result = exported(depsgraph)
    on_grid = [c for c, r in zip(result.scene.spheres.centers, result.scene.spheres.radii) if abs(c[2]) < 1e-3]
    assert len(on_grid) == 7
    radii = [r for c, r in zip(result.scene.spheres.centers, result.scene.spheres.radii) if abs(c[2]) < 1e-3]
    np.testing.assert_allclose(radii, 0.2, rtol=1e-4)      # particle size 2 x radius 0.1
    assert all(abs(c[0]) <= 2.0 + 1e-6 and abs(c[1]) <= 2.0 + 1e-6 for c in on_grid)
