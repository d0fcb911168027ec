"""Scene files in both formats (JSON, .npz): exact round trips, the same errors naming the first bad sphere,
and time linear in the sphere count."""

import copy
import json
import random
import time
import zipfile
from dataclasses import fields

import numpy as np
import pytest

from tracer import (Camera, Material, PointLight, RenderSettings, Scene, SceneError, Spheres, SunLight, World,
                    load_scene, save_scene, scene_to_dict)
from tracer.scene_dicts import _sphere_columns, _spheres_one_by_one, sphere_records

FORMATS = ["json", "npz"]


def random_scene(n: int, seed: int = 1, tags: bool = True) -> Scene:
    """n random spheres over three materials; with ``tags``, some hidden from rays, held out and indexed, and
    each its own colour."""
    rng = np.random.default_rng(seed)
    visibility = np.where(rng.random(n) < 0.2, rng.integers(0, 16, n), 15) if tags else None
    holdout = rng.random(n) < 0.1 if tags else None
    object_index = np.where(rng.random(n) < 0.3, rng.integers(0, 2 ** 24, n), 0) if tags else None
    spheres = Spheres(rng.normal(size=(n, 3)) * 10, rng.random(n) + 0.01, rng.integers(0, 3, n), visibility,
                      holdout, object_index, rng.random((n, 3)) if tags else None)
    materials = [Material("grey"), Material("glass", kt=1.0, ior=1.45), Material("gold", fresnel="conductor")]
    # Directions of length 1 exactly: loading normalises them again, which may move the last bit of others.
    lights = [PointLight(np.array([3.0, -3.0, 5.0]), strength=10.0, radius=0.1),
              SunLight(np.array([0.0, 0.0, -1.0]), cast_shadow=False)]
    camera = Camera(np.array([0.0, -40.0, 3.0]), np.array([0.0, 1.0, 0.0]), fov_deg=35.0, clip_end=90.0)
    return Scene(camera, spheres, materials, lights, World(np.array([0.1, 0.2, 0.3]), mist_falloff=1.0)).validate()


def assert_same_scene(again: Scene, scene: Scene) -> None:
    for name in ("camera", "spheres", "world"):
        assert getattr(again, name) == getattr(scene, name), name
    assert again.materials == scene.materials and again.lights == scene.lights
    for name in ("visibility", "holdout", "object_index", "color"):
        assert (getattr(again.spheres, name) is None) == (getattr(scene.spheres, name) is None), name
    assert again.spheres.materials.dtype == np.int64 and again.spheres.centers.dtype == np.float64


@pytest.mark.parametrize("suffix", FORMATS)
@pytest.mark.parametrize("tags", [True, False])
def test_save_then_load_gives_the_scene_back_exactly(tmp_path, suffix, tags):
    scene = random_scene(500, tags=tags)
    assert (scene.spheres.visibility is None) == (not tags)
    settings = RenderSettings(width=96, height=72, spp=3, max_depth=5, specular="ggx", region=(8, 4, 40, 30))
    save_scene(tmp_path / f"s.{suffix}", scene, settings)
    again, settings_again = load_scene(tmp_path / f"s.{suffix}")
    assert_same_scene(again, scene)
    assert settings_again == settings
    save_scene(tmp_path / f"bare.{suffix}", scene)   # no render section: the defaults
    assert load_scene(tmp_path / f"bare.{suffix}")[1] == RenderSettings()


def test_both_formats_load_the_same_scene_and_json_writes_a_sphere_a_line(tmp_path):
    scene = random_scene(300)
    save_scene(tmp_path / "s.json", scene)
    save_scene(tmp_path / "s.npz", scene)
    assert_same_scene(load_scene(tmp_path / "s.json")[0], load_scene(tmp_path / "s.npz")[0])
    lines = [line for line in (tmp_path / "s.json").read_text().splitlines() if '"center"' in line]
    assert [json.loads(line.rstrip(",")) for line in lines] == scene_to_dict(scene)["spheres"]
    with np.load(tmp_path / "s.npz") as archive:   # numpy reads it as it is
        assert archive["materials"].dtype == np.uint8 and archive["visibility"].dtype == np.uint8
        np.testing.assert_array_equal(archive["centers"], scene.spheres.centers)
        assert "spheres" not in json.loads(archive["scene.json"])


def test_save_and_load_take_time_linear_in_the_sphere_count(tmp_path):
    """A complexity check, not a time limit: CPU seconds for 4x the spheres stay under 8x (a save that
    recomputes an array per sphere, as before, took 10x)."""
    def cost(n: int, suffix: str) -> float:
        scene, best = random_scene(n, tags=False), float("inf")
        for _ in range(2):
            start = time.process_time()
            save_scene(tmp_path / f"s.{suffix}", scene)
            load_scene(tmp_path / f"s.{suffix}")
            best = min(best, time.process_time() - start)
        return best
    for suffix, n in (("json", 20_000), ("npz", 100_000)):
        ratio = cost(4 * n, suffix) / cost(n, suffix)
        assert ratio < 8, (suffix, ratio)


def flake_records(n: int) -> dict:
    data = scene_to_dict(random_scene(n, tags=False))
    for record in data["spheres"][::7]:
        record.update(hidden_from=["shadow"], holdout=True, object_index=3, material="glass", color=[1, 0.5, 0])
    return data


@pytest.mark.parametrize("changes, message", [
    ({9_000: {"center": [0, float("nan"), 0]}}, "spheres[9000].center: NaN or Inf"),
    ({11_999: {"radius": "big"}, 11_998: {"center": [1, 2]}}, "spheres[11998].center: expected 3 numbers"),
    ({7_500: {"material": "lead"}, 9_300: {"radius": None}}, "spheres[7500]: unknown material 'lead'"),
    ({6_001: {"holdout": 1}}, "spheres[6001].holdout: expected true or false"),
    ({4_321: {"hidden_from": [["camera"]]}}, "spheres[4321].hidden_from: expected a list of camera"),
    ({10_000: {"object_index": True}}, "spheres[10000].object_index: an integer from 0 to"),
    ({8_000: {"color": [0, -1, 0]}, 8_001: {"color": [1, 2]}}, "spheres[8000].color: negative colour"),
    ({1: {"radius": -1.0}, 3: {"centre": [0, 0, 0]}}, "spheres[3]: expected {center, radius"),
    ({2: {"radius": -1.0}, 9_999: {"radius": 1e39}}, "spheres[9999].radius: 1e+39 is beyond the GPU's float32"),
    ({2: {"radius": -1.0}}, "spheres[2]: radius must be > 0"),
])
def test_a_big_json_file_names_its_first_bad_sphere(tmp_path, changes, message):
    """Checked in bulk, the per-sphere rules come first (as record by record) and the first bad sphere is named."""
    data = flake_records(12_000)
    for index, fields in changes.items():
        data["spheres"][index].update(fields)
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(SceneError) as error:
        load_scene(tmp_path / "bad.json")
    assert str(error.value).startswith(f"{tmp_path / 'bad.json'}: {message}"), error.value


def test_column_reading_is_never_more_lenient_than_record_by_record():
    """Random mutations of sphere records (fixed seed): reading by columns gives the same spheres as
    reading record by record, or leaves it to that, wherever the latter rejects the records."""
    values = [None, True, False, 0, -1, 7, 1.5, 1e39, float("nan"), "1.5", "grey", "glass", "", [], [1, 2],
              [0, 0, 0], [0.5, 1, 2], [-1, 0, 0], ["1", 2, 3], [True, 0, 0], ["camera"], ["glossy"], [[1]], {}, 2 ** 24,
              2 ** 70]
    keys = ["center", "radius", "material", "hidden_from", "holdout", "object_index", "color", "colour"]
    records = flake_records(6)["spheres"]
    materials, rng, agreed = random_scene(0).materials, random.Random(23), 0
    for _ in range(3000):
        mutated = copy.deepcopy(records)
        for _ in range(rng.randint(1, 2)):
            mutated[rng.randrange(len(mutated))][rng.choice(keys)] = copy.deepcopy(rng.choice(values))
        columns = _sphere_columns(mutated, materials)
        try:
            one_by_one = _spheres_one_by_one(mutated, materials)
        except (SceneError, OverflowError):
            assert columns is None
            continue
        assert columns is None or columns == one_by_one
        agreed += columns is not None
    assert agreed > 100   # the mutations leave some files valid: the test compares both readings


def write_npz(path, scene_json, arrays: dict) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        if scene_json is not None:
            archive.writestr("scene.json", scene_json if isinstance(scene_json, str) else json.dumps(scene_json))
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", "w") as member:
                np.lib.format.write_array(member, np.asarray(array), allow_pickle=True)


def npz_parts(n: int = 5) -> tuple[dict, dict]:
    data = scene_to_dict(random_scene(n, tags=False))
    spheres = data.pop("spheres")
    arrays = {"centers": [s["center"] for s in spheres], "radii": [s["radius"] for s in spheres],
              "materials": np.array([s["material"] for s in spheres], dtype=np.uint8)}
    return data, arrays


@pytest.mark.parametrize("change, message", [
    (lambda d, a: a.update(radii=[0.5, -1.0, 0.5, 0.5, 0.5]), "spheres[1]: radius must be > 0"),
    (lambda d, a: a.update(materials=np.array([0, 0, 0, 9, 0])),
     "spheres[3]: material index 9 out of range (scene has 3 materials)"),
    (lambda d, a: a["centers"].__setitem__(2, [0, 2e15, 0]), "spheres[2]: centre [0.0, 2000000000000000.0"),
    (lambda d, a: a["centers"].__setitem__(4, [0, float("inf"), 0]), "spheres[4]: NaN or Inf"),
    (lambda d, a: a.update(visibility=np.array([15, 15, 99, 15, 15])), "spheres: visibility masks are sums"),
    (lambda d, a: a.update(object_index=np.array([0, 2 ** 24, 0, 0, 0])), "object indices from 0 to"),
    (lambda d, a: a.update(color=np.array([[0, 0, 0]] * 4 + [[0, -1, 0]])), "spheres[4].color: [0.0, -1.0, 0.0]"),
    (lambda d, a: a.update(color=np.zeros((5, 4))), "color.npy: expected (N, 3) numbers, got float64 (5, 4)"),
    (lambda d, a: d["camera"].update(fov_deg=180), "camera.fov_deg: must be <= 179"),
    (lambda d, a: d.update(spheres=[]), "scene.json: the spheres belong in the arrays"),
    (lambda d, a: d.update(stuff=1), "scene file: unknown section(s) ['stuff']"),
    (lambda d, a: a.update(centers=np.zeros((5, 2))), "centers.npy: expected (N, 3) numbers, got float64 (5, 2)"),
    (lambda d, a: a.update(radii=np.array(["1"] * 5)), "radii.npy: expected (N,) numbers, got <U1 (5,)"),
    (lambda d, a: a.update(holdout=np.ones(5)), "holdout.npy: expected (N,) bools, got float64"),
    (lambda d, a: a.update(materials=np.zeros(5)), "materials.npy: expected (N,) integers"),
    (lambda d, a: a.update(object_index=np.array([1, None, 1, 1, 1])),
     "object_index.npy: expected (N,) integers, got object"),
    (lambda d, a: a.update(radii=np.ones(4)), "one length for every sphere array, got {'centers': 5, 'radii': 4"),
    (lambda d, a: a.update(colors=np.ones(5)), "unknown member(s) ['colors.npy']"),
    (lambda d, a: a.pop("materials"), "no materials.npy in the archive"),
])
def test_npz_errors_name_the_file_and_the_problem(tmp_path, change, message):
    data, arrays = npz_parts()
    change(data, arrays)
    arrays["centers"] = np.asarray(arrays["centers"], dtype=float)
    write_npz(tmp_path / "bad.npz", data, arrays)
    with pytest.raises(SceneError) as error:
        load_scene(tmp_path / "bad.npz")
    assert str(error.value).startswith(f"{tmp_path / 'bad.npz'}: "), error.value
    assert message in str(error.value), error.value


def test_damaged_or_foreign_npz_files_give_one_error(tmp_path, monkeypatch):
    data, arrays = npz_parts(2000)
    save_scene(tmp_path / "good.npz", random_scene(2000))
    whole = (tmp_path / "good.npz").read_bytes()
    cases = {"cut.npz": (whole[:len(whole) // 2], "not a readable .npz scene"),
             "text.npz": (b"{}", "not a readable .npz scene"),
             "missing.npz": (None, "cannot read")}
    for name, (content, message) in cases.items():
        if content is not None:
            (tmp_path / name).write_bytes(content)
        with pytest.raises(SceneError, match=message):
            load_scene(tmp_path / name)
    write_npz(tmp_path / "latin1.npz", None, arrays)
    with zipfile.ZipFile(tmp_path / "latin1.npz", "a") as archive:
        archive.writestr("scene.json", '{"camera": "caf\xe9"}'.encode("latin-1"))
    with pytest.raises(SceneError, match=r"latin1\.npz:scene\.json:1: not UTF-8 text"):
        load_scene(tmp_path / "latin1.npz")
    with zipfile.ZipFile(tmp_path / "huge.npz", "w") as archive:   # a header that claims 10^12 spheres
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", "w") as member:
                header = {"descr": np.lib.format.dtype_to_descr(np.asarray(array).dtype), "fortran_order": False,
                          "shape": (10 ** 12,) + np.shape(array)[1:]}
                np.lib.format.write_array_header_1_0(member, header)
                member.write(np.asarray(array).tobytes())
        archive.writestr("scene.json", json.dumps(data))
    with pytest.raises(SceneError, match=r"huge\.npz: centers\.npy: float64 \(1000000000000, 3\) is more than"):
        load_scene(tmp_path / "huge.npz")
    write_npz(tmp_path / "broken.npz", '{"camera": \n}', arrays)
    with pytest.raises(SceneError, match=r"broken\.npz:scene\.json: invalid JSON at line 2"):
        load_scene(tmp_path / "broken.npz")
    from tracer import memory
    monkeypatch.setattr(memory, "available_bytes", lambda: 100_000)   # the arrays need about 200 kB
    with pytest.raises(SceneError, match=r"good\.npz \(.*MiB\) needs about .* of memory.*too large to read"):
        load_scene(tmp_path / "good.npz")


def test_the_cli_writes_and_renders_both_formats(tmp_path):
    from tests.tracer.test_cli import run
    images = []
    for suffix in FORMATS:
        done = run("sphereflake", "--level", "2", "-o", tmp_path / f"flake.{suffix}")
        assert done.returncode == 0 and "91 spheres" in done.stdout, done.stderr
        done = run("render", tmp_path / f"flake.{suffix}", "-o", tmp_path / f"{suffix}.npy", "--reference",
                   "--width", "16", "--height", "12", "--spp", "1")
        assert done.returncode == 0, done.stderr
        images.append(np.load(tmp_path / f"{suffix}.npy"))
    np.testing.assert_array_equal(images[0], images[1])
    assert images[0][..., 3].any()   # the flake is in view
    (tmp_path / "bad.npz").write_bytes((tmp_path / "flake.npz").read_bytes()[:-100])
    done = run("render", tmp_path / "bad.npz", "-o", tmp_path / "bad.png")
    assert done.returncode == 1 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"error: {tmp_path / 'bad.npz'}: not a readable .npz scene"), done.stderr


DIRECTIONS = {"forward", "up", "direction", "axis_u"}


def written(path) -> dict:
    """What a scene file holds, as scene_to_dict's data (the .npz's arrays as its sphere records)."""
    if path.suffix == ".json":
        return json.loads(path.read_text())
    with np.load(path) as archive:
        spheres = Spheres(*(archive[f.name] if f.name in archive.files else None for f in fields(Spheres)))
        return {**json.loads(archive["scene.json"]), "spheres": sphere_records(spheres)}


@pytest.mark.parametrize("suffix", FORMATS)
def test_every_test_scene_and_an_empty_one_round_trip(tmp_path, scenes_dir, suffix):
    """A file holds the scene's numbers exactly; loading normalises directions again (validation), which
    may move their last bit, and leaves every other number as it was."""
    for path in sorted(scenes_dir.glob("*.json")):
        scene, settings = load_scene(path)
        save_scene(tmp_path / f"copy.{suffix}", scene, settings)
        data = json.loads(json.dumps(scene_to_dict(scene, settings)))   # tuples as lists
        assert written(tmp_path / f"copy.{suffix}") == data, path
        again, settings_again = load_scene(tmp_path / f"copy.{suffix}")
        assert settings_again == settings and again.spheres == scene.spheres and again.world == scene.world
        assert again.materials == scene.materials
        for mine, theirs in zip([again.camera, *again.lights], [scene.camera, *scene.lights], strict=True):
            for name in (f.name for f in fields(theirs)):
                compare = np.testing.assert_array_max_ulp if name in DIRECTIONS else np.testing.assert_array_equal
                compare(getattr(mine, name), getattr(theirs, name))
    empty = random_scene(0, tags=False)
    save_scene(tmp_path / f"empty.{suffix}", empty)
    assert_same_scene(load_scene(tmp_path / f"empty.{suffix}")[0], empty)
