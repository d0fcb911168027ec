"""Hostile scene files: random structural mutations of the test scenes (fixed seeds) give a SceneError that
names the element, never another exception (a traceback for the user)."""

import copy
import json
import math
import random

import pytest

from tracer import SceneError, scene_from_dict

# What a mutation puts in place of a value: other types, empty and short containers, non-finite numbers,
# and numbers beyond float32 (Inf on the GPU) or a GPU int.
VALUES = [None, True, 0, -1, 1.5, 1e39, -1e39, math.nan, math.inf, "a", "", [], [1], [1, 2], [0, 0, 0], {},
          {"x": 1}, 2 ** 31, 2 ** 40]
TRIALS = 1500


def paths(node, path=()):
    yield path
    children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in children:
        yield from paths(child, path + (key,))


def mutated(data: dict, rng: random.Random) -> dict:
    data = copy.deepcopy(data)
    for _ in range(rng.randint(1, 3)):
        path = rng.choice([p for p in paths(data) if p])
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = copy.deepcopy(rng.choice(VALUES))
    return data


def test_mutated_scene_files_raise_scene_errors_only(scenes_dir):
    bases = [json.loads(path.read_text()) for path in sorted(scenes_dir.glob("*.json"))]
    rng = random.Random(2026)
    rejected = 0
    for _ in range(TRIALS):
        data = mutated(rng.choice(bases), rng)
        try:
            scene_from_dict(data)
        except SceneError as error:
            assert str(error).split(":")[0], error   # names where the problem is
            rejected += 1
    assert rejected > TRIALS // 2   # the mutations mostly break something: the test exercises the errors


@pytest.mark.parametrize("change, message", [
    (lambda d: d.__setitem__("camera", [0, 0, 0]), "camera: expected an object, got list"),
    (lambda d: d.__setitem__("materials", 3), "materials: expected a list, got int"),
    (lambda d: d["render"].__setitem__("region", [0, 0]), "render.region"),
    (lambda d: d["spheres"][0].__setitem__("center", ["a", 0, 0]), "spheres[0].center: expected 3 numbers"),
    (lambda d: d["lights"][0].__setitem__("strength", 1e39), "beyond the GPU's float32 range"),
    (lambda d: d["render"].__setitem__("spp", 2 ** 31), "render.spp: must be an integer from 1 to 2,147,483,647"),
])
def test_wrong_types_and_ranges_name_the_element(scenes_dir, change, message):
    data = json.loads((scenes_dir / "whitted.json").read_text())
    data.setdefault("render", {})
    change(data)
    with pytest.raises(SceneError, match=message.replace("[", r"\[").replace("]", r"\]")):
        scene_from_dict(data)


def hostile_files(folder):
    """Files that are no scene: (name, content, what the one error line says)."""
    import os
    nff_camera = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 40\nhither 1\n"
    files = {
        "deep.json": ("[" * 10_000 + "]" * 10_000, "nested too deeply"),
        "random.json": (os.urandom(4096).replace(b"\n", b"") + b"\xff", "not UTF-8 text"),
        "random.nff": (b"\xfe" + os.urandom(4096), "not UTF-8 text"),
        "huge.nff": (nff_camera + "resolution 99999999 99999999\nf 1 1 1 1 0 30 0 0\ns 0 0 0 1\n",
                     "99999999x99999999 region needs about"),
    }
    for name, (content, _) in files.items():
        path = folder / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return {folder / name: message for name, (_, message) in files.items()}


def test_hostile_files_give_one_error_line_naming_the_file(tmp_path):
    """Nesting, encoding and a frame beyond the machine's memory: one `error:` line within seconds (the
    99999999-pixel frame was killed by the kernel at 24 GB after 143 s), never a traceback."""
    import subprocess
    import sys
    import time
    for path, message in hostile_files(tmp_path).items():
        start = time.monotonic()
        done = subprocess.run([sys.executable, "-m", "tracer", "render", str(path), "-o", str(tmp_path / "x.png")],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 1 and done.stderr.count("\n") == 1, done.stderr
        assert done.stderr.startswith("error: ") and message in done.stderr, done.stderr
        assert path.name in done.stderr or "region" in message, done.stderr
        assert time.monotonic() - start < 60   # not the kernel's OOM kill after minutes


def test_a_scene_file_larger_than_memory_allows_is_refused_before_it_is_read(tmp_path, monkeypatch, scenes_dir):
    from tracer import load_scene, memory
    monkeypatch.setattr(memory, "available_bytes", lambda: 1000)
    with pytest.raises(SceneError, match=r"whitted\.json \(.*MiB\) needs about .* of memory.*too large to read"):
        load_scene(scenes_dir / "whitted.json")
