"""Scene model: validation names the element and the problem; JSON round-trips."""

import copy
import json
import math

import numpy as np
import pytest

from tracer import (VISIBLE_TO_ALL, PointLight, SceneError, SpotLight, load_scene, save_scene, scene_from_dict,
                    scene_to_dict)


def base() -> dict:
    return {
        "camera": {"position": [0, -5, 1], "look_at": [0, 0, 1]},
        "materials": [{"name": "grey"}, {"name": "glass", "kt": 1.0, "kr": 1.0, "ior": 1.5}],
        "spheres": [{"center": [0, 0, 1], "radius": 1.0, "material": "grey"},
                    {"center": [2, 0, 1], "radius": 0.5, "material": 1}],
        "lights": [{"type": "point", "position": [3, -3, 5], "strength": 10.0}],
    }


def test_base_scene_is_valid():
    scene, settings = scene_from_dict(base())
    assert len(scene.spheres) == 2
    assert scene.spheres.materials.tolist() == [0, 1]
    np.testing.assert_allclose(scene.camera.forward, [0, 1, 0])


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("camera"), "scene has no camera"),
    (lambda d: d["spheres"][1].update(radius=-1.0), "spheres[1]: radius must be > 0"),
    (lambda d: d["spheres"][0].update(radius=0.0), "spheres[0]: radius must be > 0"),
    (lambda d: d["spheres"][1].update(center=[0, float("nan"), 0]), "spheres[1].center: NaN or Inf"),
    (lambda d: d["spheres"][0].update(radius=float("inf")), "spheres[0].radius: NaN or Inf"),
    (lambda d: d["spheres"][1].update(material=7), "spheres[1]: material index 7 out of range"),
    (lambda d: d["spheres"][1].update(center=[0, 2e15, 0]), "spheres[1]: centre [0.0, 2000000000000000.0, 0.0] and radius 0.5 reach beyond ±1e+15"),
    (lambda d: d["spheres"][0].update(radius=1.5e15), "reach beyond ±1e+15"),
    (lambda d: d["camera"].update(position=[0, 0, -3e15]), "camera.position: [0.0, 0.0, -3000000000000000.0] is beyond ±1e+15"),
    (lambda d: d["spheres"][1].update(material="gold"), "spheres[1]: unknown material 'gold'"),
    (lambda d: d["materials"][1].update(ior=0.0), "materials[1] ('glass').ior: must be > 0"),
    (lambda d: d["materials"][1].update(ior=-1.3), "materials[1] ('glass').ior: must be > 0"),
    (lambda d: d["materials"][0].update(kd=-0.5), "materials[0] ('grey').kd: must be >= 0"),
    (lambda d: d["materials"][0].update(color=[1, 0.5]), "materials[0] ('grey').color: expected 3 numbers"),
    (lambda d: d["materials"][0].update(roughness=1.5), "materials[0] ('grey').roughness: must be <= 1"),
    (lambda d: d["materials"][0].update(fresnel="metal"), "fresnel: unknown 'metal'"),
    (lambda d: d["materials"][0].update(emission=[0, float("inf"), 0]), "emission: NaN or Inf"),
    (lambda d: d["lights"][0].update(strength="bright"), "lights[0] (point).strength: expected a number"),
    (lambda d: d["lights"][0].update(position=[0, 0]), "lights[0] (point).position: expected 3 numbers"),
    (lambda d: d["lights"].append({"type": "laser"}), "lights[1]: unknown type 'laser'"),
    (lambda d: d["lights"].append({"type": "sun", "direction": [0, 0, 0]}), "lights[1] (sun).direction: zero-length"),
    (lambda d: d["lights"].append({"type": "area", "position": [0, 0, 3], "direction": [0, 0, -1],
                                   "axis_u": [0, 0, 1]}), "axis_u is parallel to direction"),
    (lambda d: d["lights"].append({"type": "spot", "position": [0, 0, 3], "direction": [0, 0, -1],
                                   "spot_angle_deg": 0}), "spot_angle_deg: must be > 0"),
    (lambda d: d["camera"].update(fov_deg=180), "camera.fov_deg: must be <= 179"),
    (lambda d: d["camera"].update(up=[0, 1, 0]), "camera: up [0.0, 1.0, 0.0] is parallel to forward"),
    (lambda d: d["camera"].update(zoom=2), "camera: unknown field(s) ['zoom']"),
    (lambda d: d.update(render={"spp": 0}), "render.spp: must be an integer from 1 to"),
    (lambda d: d.update(render={"max_depth": 2.5}), "render.max_depth: must be an integer from 1 to"),
    (lambda d: d.update(render={"min_contribution": -0.1}), "render.min_contribution: must be >= 0"),
    (lambda d: d.update(render={"specular": "blinn"}), "render.specular: 'phong' or 'ggx'"),
    (lambda d: d.update(render={"region": [600, 0, 100, 10]}), "render.region"),
    (lambda d: d.update(stuff=1), "unknown section(s) ['stuff']"),
])
def test_invalid_scene_raises_scene_error_naming_the_problem(change, message):
    data = base()
    change(data)
    with pytest.raises(SceneError) as error:
        scene_from_dict(data)
    assert message in str(error.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text('{"camera": {"position": [0, 0, 0],\n "look_at": }')
    with pytest.raises(SceneError, match="invalid JSON at line 2"):
        load_scene(broken)


def test_validation_is_not_clamping():
    """A valid scene comes back unchanged: nothing is clamped or normalised except directions."""
    data = base()
    data["materials"][0].update(kd=3.0, color=[2.0, 0.0, 5.0])
    scene, _ = scene_from_dict(data)
    assert scene.materials[0].kd == 3.0
    assert scene.materials[0].color.tolist() == [2.0, 0.0, 5.0]


def test_json_round_trip(tmp_path, scenes_dir):
    scene, settings = load_scene(scenes_dir / "whitted.json")
    path = tmp_path / "copy.json"
    save_scene(path, scene, settings)
    again, settings_again = load_scene(path)
    assert json.dumps(scene_to_dict(again, settings_again)) == json.dumps(scene_to_dict(scene, settings))
    np.testing.assert_array_equal(again.spheres.centers, scene.spheres.centers)
    assert settings_again == settings


def test_every_test_scene_loads(scenes_dir):
    paths = sorted(scenes_dir.glob("*.json"))
    assert len(paths) >= 12
    kinds = set()
    for path in paths:
        scene, _ = load_scene(path)
        kinds |= {light.type for light in scene.lights}
    assert kinds == {"point", "spot", "sun", "area"}


def test_camera_extent_follows_the_fit_axis():
    scene, _ = scene_from_dict(base())
    scene.camera.fov_deg = 90.0
    hx, hy = scene.camera.half_extent(200, 100)
    assert math.isclose(hx, 1.0) and math.isclose(hy, 0.5)
    hx, hy = scene.camera.half_extent(100, 200)
    assert math.isclose(hy, 1.0) and math.isclose(hx, 0.5)


def test_scene_types_compare_by_value():
    """The exporter tells what changed by ``==``: arrays by value, a field of another value or shape
    differs, None differs from an array, another type is never equal, and none of them hash."""
    first, _ = scene_from_dict(base())
    second, _ = scene_from_dict(json.loads(json.dumps(base())))
    assert first == second and first.camera == second.camera and first.materials == second.materials
    assert first.spheres == second.spheres and first.lights == second.lights and first.world == second.world
    moved = copy.deepcopy(first.camera)
    moved.position = moved.position + [0.0, 0.0, 1e-12]
    assert moved != first.camera
    second.spheres.visibility = np.full(2, VISIBLE_TO_ALL)   # the same rays, spelt out: a different value
    assert second.spheres != first.spheres
    second.spheres.visibility = None
    second.spheres.centers = first.spheres.centers[:1]
    assert second.spheres != first.spheres
    tinted = copy.deepcopy(first.materials)
    tinted[1].color = tinted[1].color * 0.5
    assert tinted != first.materials and tinted[0] == first.materials[0]
    assert PointLight(position=[0, 0, 1]) != SpotLight(position=[0, 0, 1], direction=[0, 0, -1])
    assert first.camera != None   # noqa: E711 (the comparison under test)
    with pytest.raises(TypeError):
        hash(first.camera)
