"""python -m tracer render, end to end in a subprocess."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tracer import load_scene, with_settings
from tracer.images import linear_to_srgb, read_exr

ROOT = Path(__file__).resolve().parents[2]
STATS_KEYS = {"width", "height", "spp", "spheres", "lights", "compile_ms", "render_ms", "cpu_ms", "rays",
              "rays_per_s"}


def run(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "tracer", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)


def test_render_png_with_stats_matches_a_direct_render(compute_renderer, tmp_path, scenes_dir):
    out = tmp_path / "whitted.png"
    done = run("render", scenes_dir / "whitted.json", "-o", out, "--width", 48, "--height", 36, "--spp", 2,
               "--max-depth", 4, "--min-contribution", 0.01, "--specular", "phong", "--stats")
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout.strip().splitlines()[-1])
    assert STATS_KEYS <= stats.keys()
    assert (stats["width"], stats["height"], stats["spp"], stats["spheres"], stats["lights"]) == (48, 36, 2, 6, 2)
    assert stats["rays"] > 48 * 36 * 2 and stats["rays_per_s"] > 0
    scene, settings = load_scene(scenes_dir / "whitted.json")
    direct = compute_renderer.render(scene, with_settings(settings, width=48, height=36, spp=2, max_depth=4,
                                                    min_contribution=0.01, specular="phong"))
    assert direct.stats["rays"] == stats["rays"]
    expected = np.round(linear_to_srgb(direct.image[..., :3]) * 255).astype(np.uint8)
    np.testing.assert_array_equal(np.asarray(Image.open(out)), expected)


def test_exr_npy_and_reference(tmp_path, scenes_dir):
    exr, npy = tmp_path / "a.exr", tmp_path / "b.npy"
    assert run("render", scenes_dir / "light_sun.json", "-o", exr, "--width", 24, "--height", 16).returncode == 0
    done = run("render", scenes_dir / "light_sun.json", "-o", npy, "--width", 24, "--height", 16, "--reference",
               "--stats")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["path"] == "reference"
    gpu, reference = read_exr(exr), np.load(npy)
    assert gpu.shape == reference.shape == (16, 24, 4)
    np.testing.assert_allclose(gpu, reference, rtol=1e-3, atol=1e-4)


def test_errors_print_one_line_and_exit_non_zero(tmp_path, scenes_dir):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"camera": {"position": [0, 0, 0], "forward": [0, 1, 0]},
                               "materials": [{}], "spheres": [{"center": [0, 3, 0], "radius": -2}]}))
    for args in ((bad, "-o", tmp_path / "x.png"), (tmp_path / "none.json", "-o", tmp_path / "x.png"),
                 (scenes_dir / "whitted.json", "-o", tmp_path / "x.gif")):
        done = run("render", *args)
        assert done.returncode == 1
        assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr
    assert "spheres[0]: radius must be > 0" in run("render", bad, "-o", tmp_path / "x.png").stderr


def test_an_output_that_cannot_be_written_fails_before_the_render(tmp_path, scenes_dir):
    """Checked first: a long render is not lost to a bad output path (and no traceback)."""
    import os
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    outputs = [tmp_path / "x.gif", tmp_path / "a_file" / "x.png"]
    (tmp_path / "a_file").write_text("not a folder")
    if os.geteuid() != 0:   # root may write anywhere
        outputs += [locked / "x.exr"]
    for output in outputs:
        done = run("render", scenes_dir / "whitted.json", "-o", output, "--spp", "1000000", "--stats")
        assert done.returncode == 1 and done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr
        assert done.stdout == ""   # no stats line: nothing was rendered


def test_spd_rules_override_the_sampling_options(tmp_path, scenes_dir):
    done = run("render", scenes_dir / "spd" / "balls2.nff", "-o", tmp_path / "balls2.png", "--spp", 8,
               "--max-depth", 2, "--spd-rules", "--stats")
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout.strip().splitlines()[-1])
    assert (stats["width"], stats["height"], stats["spp"], stats["max_depth"], stats["min_contribution"]) == \
        (513, 513, 1, 5, 0.0)


@pytest.mark.parametrize("suffix", [".png", ".exr", ".npy"])
def test_a_full_disk_fails_naming_the_file_and_keeps_the_previous_one(full_disk, scenes_dir, suffix):
    previous = (full_disk / "previous.png").read_bytes()
    target = full_disk / f"previous{suffix}"
    if suffix != ".png":
        target.write_bytes(previous)   # something to keep, whatever its format
    done = run("render", scenes_dir / "whitted.json", "-o", target, "--spp", "1")
    assert done.returncode == 1 and done.stderr.count("\n") == 1 and str(target) in done.stderr, done.stderr
    assert "previous file is unchanged" in done.stderr and "Traceback" not in done.stderr
    assert target.read_bytes() == previous
    assert sorted(p.name for p in full_disk.iterdir()) == sorted({"filler", "previous.png", target.name})


def test_an_image_that_does_not_read_back_never_replaces_the_previous_one(tmp_path, monkeypatch):
    """The same without a full disk: a writer that stops half-way, as libpng does there, is caught by
    reading the file back."""
    from tracer import images
    target = tmp_path / "out.png"
    images.write_image(target, np.full((8, 8, 4), 0.5, dtype=np.float32))
    previous = target.read_bytes()
    real_write = images._write

    def half_written(path, rgba):
        real_write(path, rgba)
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    monkeypatch.setattr(images, "_write", half_written)
    with pytest.raises(OSError, match="out.png: the image written is incomplete"):
        images.write_image(target, np.zeros((8, 8, 4), dtype=np.float32))
    assert target.read_bytes() == previous and [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_a_folder_as_the_output_fails_before_the_render(tmp_path, scenes_dir):
    (tmp_path / "adir.png").mkdir()
    done = run("render", scenes_dir / "whitted.json", "-o", tmp_path / "adir.png", "--stats")
    assert done.returncode == 1 and "is a folder" in done.stderr and done.stdout == "", done.stderr


def test_an_immutable_or_read_only_output_fails_before_the_render(unwritable_outputs, scenes_dir):
    for output in unwritable_outputs:
        done = run("render", scenes_dir / "whitted.json", "-o", output, "--stats")
        assert done.returncode == 1 and f"error: {output}: cannot write there" in done.stderr, done.stderr
        assert done.stdout == ""   # no stats: nothing was rendered


def test_ctrl_c_stops_the_render_with_one_line_and_keeps_the_previous_output(tmp_path, scenes_dir):
    import signal
    import time
    output = tmp_path / "kept.png"
    output.write_bytes(b"the previous image")
    process = subprocess.Popen([sys.executable, "-m", "tracer", "render", str(scenes_dir / "whitted.json"), "-o",
                                str(output), "--spp", "100000"], env=dict(os.environ, PYTHONPATH=str(ROOT)),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)   # imported and rendering: 100,000 samples take minutes
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert err == f"interrupted: {output} was not written\n" and out == ""
    assert output.read_bytes() == b"the previous image"
