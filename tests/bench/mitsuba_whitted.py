"""Mitsuba 3 side of the equal-quality benchmark (tests/bench/equal_quality.py): the tracer's scene as a
Mitsuba scene, and a Whitted integrator written for it in Python with Dr.Jit.

Needs .venv-bench (requirements-bench.txt: mitsuba, drjit) and LLVM 19 for the llvm_ad_rgb variant
(Dr.Jit loads libLLVM at run time; the system's LLVM 14/15 abort). find_libllvm() looks for it, and
import_mitsuba() sets DRJIT_LIBLLVM_PATH before importing mitsuba, or exits with one line saying what to
install.

The integrator (WhittedIntegrator, plugin name "whitted_bench", the tracer's model on Mitsuba's analytic
spheres) is in tests/bench/mitsuba_integrator.py, which import_mitsuba() imports once the variant is set.
"""

from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
VARIANT = "llvm_ad_rgb"
LLVM_CANDIDATES = [
    ROOT / "dist/libllvm19/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1",          # Debian bookworm's libllvm19
    ROOT / "dist/blender-trixie/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1",     # trixie's (needs glibc 2.38)
    Path("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"),
    Path("/usr/lib/llvm-19/lib/libLLVM.so.1"),
]
INSTALL_HINT = ("Mitsuba's llvm_ad_rgb needs LLVM 19: `apt-get download libllvm19 && dpkg-deb -x libllvm19_*.deb "
                "dist/libllvm19` (Debian bookworm's 1:19.1.7-3~deb12u1; or apt-get install libllvm19), or set "
                "DRJIT_LIBLLVM_PATH to a libLLVM.so.19.1")
MITSUBA_HINT = ("the equal-quality benchmark needs Mitsuba 3: python3.11 -m venv .venv-bench && "
                ".venv-bench/bin/pip install -r requirements.lock -r requirements-bench.txt, then run it with "
                ".venv-bench/bin/python -m tests.bench equal_quality")


def find_libllvm() -> tuple[Path | None, list[str]]:
    """The first LLVM 19 library that loads here (DRJIT_LIBLLVM_PATH first, if set), and why the others did not."""
    candidates = ([Path(os.environ["DRJIT_LIBLLVM_PATH"])] if os.environ.get("DRJIT_LIBLLVM_PATH") else []) \
        + LLVM_CANDIDATES
    why = []
    for path in candidates:
        if not path.exists():
            why.append(f"{path}: absent")
            continue
        try:
            ctypes.CDLL(str(path))
        except OSError as error:
            why.append(f"{path}: {error}")
            continue
        return path, why
    return None, why


def import_mitsuba():
    """mitsuba and drjit, the variant set, with Dr.Jit pointed at LLVM 19; exits with one line if either is missing."""
    import importlib.util
    if importlib.util.find_spec("mitsuba") is None:
        sys.exit(f"equal_quality: no mitsuba module; {MITSUBA_HINT}")
    library, _ = find_libllvm()
    if library is None:
        sys.exit(f"equal_quality: no LLVM 19 found. {INSTALL_HINT}")
    if "drjit" not in sys.modules:
        os.environ["DRJIT_LIBLLVM_PATH"] = str(library)
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError:
        sys.exit(f"equal_quality: no mitsuba module; {MITSUBA_HINT}")
    mi.set_variant(VARIANT)
    if not dr.has_backend(dr.JitBackend.LLVM):
        sys.exit(f"equal_quality: Dr.Jit could not initialise its LLVM backend with {library}. {INSTALL_HINT}")
    from tests.bench import mitsuba_integrator  # noqa: F401 (registers "whitted_bench"; needs the variant set)
    return mi, dr, library


# ---- the scene --------------------------------------------------------------------------------------

def scene_dict(mi, scene, width: int, height: int) -> dict:
    """The tracer's scene (tracer.Scene: its spheres, a pinhole camera) as a Mitsuba scene dictionary."""
    camera = scene.camera
    if camera.projection != "perspective" or camera.aperture_radius > 0 or camera.shift.any():
        raise ValueError("equal_quality: only a pinhole perspective camera without shift is mapped")
    horizontal = camera.fov_axis == "horizontal" or (camera.fov_axis == "auto" and width >= height)
    target = camera.position + camera.forward
    data = {
        "type": "scene",
        "sensor": {
            "type": "perspective", "fov": float(camera.fov_deg), "fov_axis": "x" if horizontal else "y",
            "near_clip": 1e-3, "far_clip": 1e7,
            "to_world": mi.ScalarTransform4f().look_at(origin=camera.position.tolist(), target=target.tolist(),
                                                       up=camera.up.tolist()),
            "sampler": {"type": "independent", "sample_count": 1},
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"},
                     "pixel_format": "rgb", "component_format": "float32", "sample_border": False},
        },
    }
    for i, (center, radius) in enumerate(zip(scene.spheres.centers, scene.spheres.radii)):
        data[f"sphere_{i:03d}"] = {"type": "sphere", "center": center.tolist(), "radius": float(radius)}
    # No emitters: the lights (every kind the tracer has) are evaluated by the integrator itself
    # (WhittedIntegrator.configure, light_sample), as tracer/reference.py samples them; none is visible.
    return data


def load(mi, scene, settings):
    """The Mitsuba scene and the Whitted integrator for the tracer's scene and settings."""
    if settings.specular != "ggx":
        raise ValueError("equal_quality: the Mitsuba integrator evaluates the GGX highlight only")
    if scene.spheres.visibility is not None or scene.spheres.holdout is not None:
        raise ValueError("equal_quality: sphere visibility flags and holdouts are not mapped")
    mitsuba_scene = mi.load_dict(scene_dict(mi, scene, settings.width, settings.height))
    integrator = mi.load_dict({"type": "whitted_bench", "max_depth": settings.max_depth})
    by_id = {shape.id(): shape for shape in mitsuba_scene.shapes()}
    table = []
    for i, material_index in enumerate(scene.spheres.materials):
        table.append((mi.ShapePtr(by_id[f"sphere_{i:03d}"]), scene.materials[int(material_index)]))
    integrator.configure(table, list(scene.lights), scene.world.background, scene.world.ambient)
    return mitsuba_scene, integrator


def render(mi, mitsuba_scene, integrator, spp: int, seed: int):
    """One render, evaluated: (height, width, 3) float32 linear RGB, row 0 at the top."""
    import numpy as np
    image = mi.render(mitsuba_scene, integrator=integrator, spp=spp, seed=seed)
    return np.array(image)[..., :3]


def render_mean(mi, mitsuba_scene, integrator, spp: int, pass_spp: int, seed: int):
    """`spp` samples as renders of `pass_spp` each, seeded seed, seed + 1, ...: their float64 mean."""
    passes = spp // pass_spp
    return sum(render(mi, mitsuba_scene, integrator, pass_spp, seed + k).astype("float64")
               for k in range(passes)) / passes
