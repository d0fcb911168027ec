"""A plain (non-editable) install works: the wheel built from the checkout, installed with only its runtime
dependencies into a clean venv, renders a PNG from outside the checkout (so its shaders were installed
where tracer/program.py looks for them), and refuses .exr with one clear line, since OpenEXR is optional."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "tests" / "scenes" / "whitted.json"
PIP_TIMEOUT = 900   # a fresh machine downloads moderngl, numpy and pillow


def run(command, cwd, env, timeout=300):
    return subprocess.run([str(part) for part in command], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def checked(command, cwd, env, timeout=300):
    result = run(command, cwd, env, timeout)
    assert result.returncode == 0, f"{command} exited {result.returncode}:\n{result.stdout}\n{result.stderr}"
    return result


def copy_tracked_files(destination: Path) -> None:
    """The checkout as git sees it (new files too, but not .venv, build outputs or other ignored files)."""
    listing = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                             capture_output=True, check=True, timeout=60).stdout.decode()
    for name in filter(None, listing.split("\0")):
        source = ROOT / name
        if source.is_file():   # a file deleted but not yet staged is still listed
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, destination / name)


def test_plain_install_renders_outside_the_checkout(tmp_path):
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "PYTHONHOME")}
    source, wheels, venv, cwd = (tmp_path / name for name in ("src", "wheels", "venv", "cwd"))
    cwd.mkdir()
    copy_tracked_files(source)
    checked([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", wheels, source], cwd, env, PIP_TIMEOUT)
    checked([sys.executable, "-m", "venv", venv], cwd, env)   # no --system-site-packages
    python = venv / "bin" / "python"
    checked([python, "-m", "pip", "install", "-q", *wheels.glob("*.whl")], cwd, env, PIP_TIMEOUT)

    where = checked([python, "-c", "import tracer; print(tracer.__file__)"], cwd, env).stdout.strip()
    assert Path(where).resolve().is_relative_to(venv.resolve()), where

    size = ["--width", 32, "--height", 24, "--spp", 1]
    checked([venv / "bin" / "whitted-gl", "render", SCENE, "-o", "out.png", *size], cwd, env)
    # the fragment path also needs shaders/fullscreen.vert (not a .glsl file)
    checked([python, "-m", "tracer", "render", SCENE, "-o", "fragment.png", "--path", "fragment", *size], cwd, env)
    for name in ("out.png", "fragment.png"):
        with Image.open(cwd / name) as image:
            assert image.size == (32, 24)
            assert np.asarray(image.convert("RGB")).max() > 0, f"{name} is black"

    exr = run([venv / "bin" / "whitted-gl", "render", SCENE, "-o", "out.exr", *size], cwd, env)
    lines = exr.stderr.splitlines()
    assert exr.returncode == 1, (exr.returncode, exr.stderr)
    assert len(lines) == 1 and lines[0].startswith("error:") and "OpenEXR" in lines[0], exr.stderr
    assert "Traceback" not in exr.stderr + exr.stdout
    assert not (cwd / "out.exr").exists()
