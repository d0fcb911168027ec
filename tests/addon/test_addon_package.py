"""The extension zip from `make addon` installs into a fresh Blender user folder, enables and renders."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import blender_util as bu

DIST = bu.ROOT / "dist"


def newest_source_time() -> float:
    """When the newest file the zip packages was changed."""
    return max(path.stat().st_mtime for folder in ("addon", "tracer", "shaders")
               for path in (bu.ROOT / folder).rglob("*") if path.suffix in (".py", ".glsl", ".vert", ".toml"))


def linux_zip() -> Path:
    """The Linux zip, built again when a packaged source is newer (a stale zip tests old code)."""
    zips = sorted(DIST.glob("whitted_gl-*-linux_x64.zip"))
    if not zips or zips[-1].stat().st_mtime < newest_source_time():
        # Build it (fetches the wheels with pip on first use; cached in dist/wheels afterwards).
        env = dict(os.environ, PYTHONPATH=str(bu.ROOT))
        done = subprocess.run([sys.executable, "-m", "addon.package"], cwd=bu.ROOT, env=env,
                              capture_output=True, text=True, timeout=600)
        if done.returncode != 0 and "pip" in done.stderr and not list((DIST / "wheels").glob("*.whl")):
            pytest.skip(f"cannot fetch the wheels to build the extension: {done.stderr[-400:]}")
        assert done.returncode == 0, done.stderr
        zips = sorted(DIST.glob("whitted_gl-*-linux_x64.zip"))
    assert zips
    return zips[-1]


def test_zip_contents():
    names = set(zipfile.ZipFile(linux_zip()).namelist())
    for required in ("blender_manifest.toml", "__init__.py", "engine.py", "export/__init__.py", "export/reader.py", "materials.py",
                     "tracer/__init__.py", "tracer/program.py", "shaders/trace.glsl"):
        assert required in names, required
    wheels = [n for n in names if n.startswith("wheels/")]
    for package in ("moderngl", "glcontext"):
        for python in ("cp311", "cp313"):
            assert any(package in w and f"-{python}-" in w for w in wheels), (package, python)
    assert not any("win_amd64" in w or "macosx" in w for w in wheels)    # split per platform
    import tomllib
    manifest = tomllib.loads(zipfile.ZipFile(linux_zip()).read("blender_manifest.toml").decode())
    assert manifest["id"] == "whitted_gl" and "permissions" not in manifest
    assert manifest["blender_version_min"] == "4.2.0"
    assert manifest["build"]["generated"]["platforms"] == ["linux-x64"]


def test_install_enable_and_render_in_a_fresh_user_folder(tmp_path):
    from PIL import Image
    user = tmp_path / "user"
    user.mkdir()
    out = tmp_path / "out.png"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["BLENDER_USER_RESOURCES"] = str(user)
    done = subprocess.run([sys.executable, str(Path(__file__).with_name("install_check.py")), str(linux_zip()),
                           str(bu.BLEND_SCENES / "whitted.blend"), str(out)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "STATS 6 160 120" in done.stdout
    installed = user / "extensions" / "user_default" / "whitted_gl"
    assert (installed / "tracer" / "renderer.py").is_file() and (installed / "shaders" / "trace.glsl").is_file()
    site = list((user / "extensions" / ".local").glob("lib/python*/site-packages/moderngl"))
    assert site, "the moderngl wheel was not installed"
    image = np.asarray(Image.open(out))
    assert image.shape[:2] == (120, 160) and image[..., :3].mean() > 20
