"""Build the installable extension zips (``make addon``):

    python -m addon.package [--dist dist] [--wheels dist/wheels] [--no-download]

Stages the add-on (this package minus this file), the tracer and its shaders, and the moderngl and
glcontext wheels (fetched with ``pip download`` into a cache) into one extension directory laid out as

    whitted_gl/__init__.py, engine.py, ...   the add-on
    whitted_gl/tracer/                       the tracer (the add-on imports it as a sub-package)
    whitted_gl/shaders/                      found by tracer/program.py as tracer/../shaders
    whitted_gl/wheels/*.whl                  listed in blender_manifest.toml

then builds it with Blender's own ``blender_ext.py build --split-platforms`` (from the bpy module, so
the manifest is validated as Blender validates it): one zip per platform in ``dist/``.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODERNGL, GLCONTEXT = "moderngl==5.13.0", "glcontext==3.1.0"
PYTHONS = ("3.11", "3.13")   # Blender 4.2-5.0 builds use 3.11; newer and distribution builds 3.13
# Blender platform -> pip --platform tags. macos-x64 is left out: moderngl 5.13.0 has no macOS
# x86_64 wheels (its last one is 5.12.0).
PLATFORMS = {
    "linux-x64": ["manylinux_2_17_x86_64", "manylinux2014_x86_64", "manylinux_2_28_x86_64", "manylinux1_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64"],
}
EXCLUDE = {"package.py", "__pycache__"}


def download_wheels(cache: Path) -> list[Path]:
    cache.mkdir(parents=True, exist_ok=True)
    for python in PYTHONS:
        for platform, tags in PLATFORMS.items():
            have = [w for w in cache.glob("*.whl") if _matches(w.name, python, platform)]
            if len(have) >= 2:
                continue
            command = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:", "--no-deps",
                       "--python-version", python, "--implementation", "cp", "--dest", str(cache)]
            for tag in tags:
                command += ["--platform", tag]
            subprocess.run(command + [MODERNGL, GLCONTEXT], check=True)
    wheels = sorted(cache.glob("*.whl"))
    for python in PYTHONS:
        for platform in PLATFORMS:
            found = {w.name.split("-")[0] for w in wheels if _matches(w.name, python, platform)}
            if found != {"moderngl", "glcontext"}:
                raise SystemExit(f"missing wheels for {platform} cp{python.replace('.', '')}: have {sorted(found)}")
    return [w for w in wheels if any(_matches(w.name, p, q) for p in PYTHONS for q in PLATFORMS)]


def _matches(name: str, python: str, platform: str) -> bool:
    if not re.match(r"(moderngl-5\.13\.0|glcontext-3\.1\.0)-", name):
        return False
    tag = "cp" + python.replace(".", "")
    parts = name[:-4].split("-")
    if parts[-3] != tag:
        return False
    plat = parts[-1]
    return {"linux-x64": "linux" in plat and plat.endswith("x86_64"),
            "windows-x64": plat == "win_amd64",
            "macos-arm64": plat.startswith("macosx") and plat.endswith("arm64")}[platform]


def stage(directory: Path, wheels: list[Path]) -> None:
    if directory.exists():
        shutil.rmtree(directory)
    directory.mkdir(parents=True)
    for source in (ROOT / "addon").iterdir():
        if source.name in EXCLUDE or source.suffix == ".pyc" or source.name == "blender_manifest.toml":
            continue
        if source.is_file():
            shutil.copy2(source, directory / source.name)
        else:   # a sub-package (export/)
            shutil.copytree(source, directory / source.name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(ROOT / "tracer", directory / "tracer", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(ROOT / "shaders", directory / "shaders")
    (directory / "wheels").mkdir()
    for wheel in wheels:
        shutil.copy2(wheel, directory / "wheels" / wheel.name)
    manifest = (ROOT / "addon" / "blender_manifest.toml").read_text()
    listing = ",\n".join(f'    "./wheels/{w.name}"' for w in wheels)
    manifest += (f"\nplatforms = [{', '.join(repr(p).replace(chr(39), chr(34)) for p in PLATFORMS)}]\n"
                 f"wheels = [\n{listing},\n]\n")
    (directory / "blender_manifest.toml").write_text(manifest)


def blender_ext() -> Path:
    import bpy  # noqa: F401  (only to find Blender's scripts)
    scripts = Path(bpy.utils.resource_path("LOCAL")) / "scripts"
    candidates = list(scripts.glob("addons_core/bl_pkg/cli/blender_ext.py"))
    if not candidates:
        raise SystemExit(f"blender_ext.py not found under {scripts}")
    return candidates[0]


def build(dist: Path, cache: Path, download: bool = True) -> list[Path]:
    wheels = download_wheels(cache) if download else sorted(cache.glob("*.whl"))
    staging = dist / "stage" / "whitted_gl"
    stage(staging, wheels)
    for old in dist.glob("whitted_gl-*.zip"):
        old.unlink()
    subprocess.run([sys.executable, str(blender_ext()), "build", "--source-dir", str(staging),
                    "--output-dir", str(dist), "--split-platforms"], check=True)
    zips = sorted(dist.glob("whitted_gl-*.zip"))
    if len(zips) != len(PLATFORMS):
        raise SystemExit(f"expected {len(PLATFORMS)} zips, built {[z.name for z in zips]}")
    return zips


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m addon.package", description="build the extension zips")
    parser.add_argument("--dist", type=Path, default=ROOT / "dist")
    parser.add_argument("--wheels", type=Path, default=None, help="wheel cache (default: DIST/wheels)")
    parser.add_argument("--no-download", action="store_true", help="use the cached wheels only")
    args = parser.parse_args(argv)
    zips = build(args.dist, args.wheels or args.dist / "wheels", download=not args.no_download)
    for path in zips:
        print(f"{path}  ({path.stat().st_size // 1024} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
