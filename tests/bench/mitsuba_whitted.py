"""Mitsuba 3 side of the equal-quality benchmark (tests/bench/equal_quality.py): the tracer's scene as a
Mitsuba scene, and a Whitted integrator written for it in Python with Dr.Jit.

Needs .venv-bench (requirements-bench.txt: mitsuba, drjit) and LLVM 19 for the llvm_ad_rgb variant
(Dr.Jit loads libLLVM at run time; the system's LLVM 14/15 abort). find_libllvm() looks for it, and
import_mitsuba() sets DRJIT_LIBLLVM_PATH before importing mitsuba, or exits with one line saying what to
install.

The integrator (WhittedIntegrator, plugin name "whitted_bench") is the tracer's model, as
tracer/reference.py evaluates it (_trace, _response, _reflectance, _transmission_split), on Mitsuba's
analytic spheres and point lights (intensity = the tracer's strength x colour, W/sr):
* at every hit, emission + ambient x ka x C + direct light from every point light: a shadow ray (every
  sphere blocks, glass too), the diffuse term kd C I cos / (pi d^2) times the dielectric layering
  1 - ks albedo, and the GGX highlight ks F D G / (4 cos_v) (no highlight on a singular lobe);
* rays that leave the scene see the world background (camera and specular rays alike);
* the delta lobes, mirror reflection kr F and refraction kt (1 - F) C (total internal reflection: none),
  are followed by sampling ONE of them with probability proportional to its weight (mean over RGB) and
  dividing by that probability, so one sample is one path: an unbiased estimate of the tracer's ray tree
  up to max_depth segments, without the tracer's min_contribution pruning.
The loop over depths is unrolled in Python (max_depth 5: one kernel per render).
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
VARIANT = "llvm_ad_rgb"
SINGULAR_ALPHA2 = 2e-10   # tracer/reference.py: roughness^4 at or under it is a delta lobe (no highlight)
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
    _register(mi, dr)
    return mi, dr, library


# ---- the scene --------------------------------------------------------------------------------------

def scene_dict(mi, scene, width: int, height: int) -> dict:
    """The tracer's scene (tracer.Scene: point lights, a pinhole camera) as a Mitsuba scene dictionary."""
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
    for i, (centre, radius) in enumerate(zip(scene.spheres.centers, scene.spheres.radii)):
        data[f"sphere_{i:03d}"] = {"type": "sphere", "center": centre.tolist(), "radius": float(radius)}
    for i, light in enumerate(scene.lights):
        if light.type != "point" or light.radius > 0 or not light.cast_shadow:
            raise ValueError("equal_quality: only shadow-casting point lights without a radius are mapped")
        data[f"light_{i:02d}"] = {"type": "point", "position": light.position.tolist(),
                                  "intensity": {"type": "rgb", "value": (light.color * light.strength).tolist()}}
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
    integrator.configure(table, list(mitsuba_scene.emitters()), scene.world.background, scene.world.ambient)
    return mitsuba_scene, integrator


def render(mi, mitsuba_scene, integrator, spp: int, seed: int):
    """One render, evaluated: (height, width, 3) float32 linear RGB, row 0 at the top."""
    import numpy as np
    image = mi.render(mitsuba_scene, integrator=integrator, spp=spp, seed=seed)
    return np.array(image)[..., :3]


# ---- the integrator -----------------------------------------------------------------------------------

def _register(mi, dr) -> None:
    if getattr(_register, "done", False):
        return

    def fresnel_dielectric(cos_i, eta):
        c = dr.abs(cos_i)
        g2 = eta * eta - 1.0 + c * c
        g = dr.safe_sqrt(g2)
        a = (g - c) / (g + c)
        b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
        return dr.select(g2 <= 0.0, 1.0, 0.5 * a * a * (1.0 + b * b))

    def fresnel_schlick(f0, cos_i):
        m = dr.clip(1.0 - cos_i, 0.0, 1.0)
        m2 = m * m
        return f0 + (1.0 - f0) * (m2 * m2 * m)

    def specular_albedo(cos_v, roughness, ior):
        f0 = dr.square((ior - 1.0) / (ior + 1.0))
        r0, r1 = 1.0 - roughness, 0.0425 - 0.0275 * roughness
        r2, r3 = 1.04 - 0.572 * roughness, 0.022 * roughness - 0.04
        a004 = dr.minimum(r0 * r0, dr.exp2(-9.28 * cos_v)) * r0 + r1
        return dr.clip(f0 * (-1.04 * a004 + r2) + (1.04 * a004 + r3), 0.0, 1.0)

    def smith_g1(cos_w, a2):
        return 2.0 * cos_w / (cos_w + dr.sqrt(a2 + (1.0 - a2) * cos_w * cos_w))

    def mean3(c):
        return (c.x + c.y + c.z) * (1.0 / 3.0)

    class Mat:
        """The material at each lane's hit, gathered by selects over the (few) spheres."""

        def __init__(self, table, si, active):
            zero, black = mi.Float(0.0), mi.Color3f(0.0)
            fields = {"kd": zero, "ks": zero, "kr": zero, "kt": zero, "ka": zero, "ior": mi.Float(1.5),
                      "roughness": zero, "color": black, "specular_color": black, "emission": black}
            self.dielectric = mi.Bool(False)
            self.conductor = mi.Bool(False)
            self.singular = mi.Bool(False)
            for shape, m in table:
                here = active & (si.shape == shape)
                for name in fields:
                    value = getattr(m, name)
                    value = mi.Color3f(*map(float, value)) if name in ("color", "specular_color", "emission") \
                        else mi.Float(float(value))
                    fields[name] = dr.select(here, value, fields[name])
                self.dielectric |= here & (m.fresnel == "dielectric")
                self.conductor |= here & (m.fresnel == "conductor")
                self.singular |= here & (m.roughness ** 4 <= SINGULAR_ALPHA2)
            self.__dict__.update(fields)

        def reflectance(self, cos_i, eta):
            return dr.select(self.dielectric, fresnel_dielectric(cos_i, eta) * self.specular_color,
                             dr.select(self.conductor, fresnel_schlick(self.specular_color, cos_i),
                                       self.specular_color))

        def transmission_split(self, cos_i, eta):
            conductor = dr.max(fresnel_schlick(self.specular_color, cos_i))
            return dr.select(self.dielectric, fresnel_dielectric(cos_i, eta),
                             dr.select(self.conductor, conductor, 0.0))

        def response(self, n, v, l, cos_l, irradiance):
            """tracer/reference.py _response, GGX: the reflected radiance of one light sample."""
            diffuse = (self.kd * cos_l * (1.0 / math.pi)) * self.color * irradiance
            cos_v = dr.maximum(dr.dot(n, v), 1e-6)
            layer = dr.select(self.dielectric, 1.0 - self.ks * specular_albedo(cos_v, self.roughness, self.ior), 1.0)
            h = dr.normalize(l + v)
            alpha = dr.maximum(self.roughness * self.roughness, 1e-3)
            a2 = alpha * alpha
            cos_h = dr.maximum(dr.dot(n, h), 0.0)
            sin_h2 = dr.squared_norm(dr.cross(n, h))   # 1 - cos^2 without float32 cancellation at the peak
            denominator = sin_h2 + a2 * cos_h * cos_h
            distribution = a2 / (math.pi * denominator * denominator)
            lobe = self.ks * distribution * smith_g1(cos_l, a2) * smith_g1(cos_v, a2) / (4.0 * cos_v)
            lobe = dr.select(self.singular, 0.0, lobe)
            f = self.reflectance(dr.dot(h, v), self.ior)
            return diffuse * layer + irradiance * f * lobe

    class WhittedIntegrator(mi.SamplingIntegrator):
        def __init__(self, props):
            super().__init__(props)
            self.max_depth = int(props.get("max_depth", 5))
            self.table, self.lights = [], []
            self.background = mi.Color3f(0.0)
            self.ambient = mi.Color3f(0.0)

        def configure(self, table, lights, background, ambient):
            """table: (ShapePtr, tracer Material) per sphere; lights: the scene's point emitters."""
            self.table, self.lights = table, lights
            self.background = mi.Color3f(*map(float, background))
            self.ambient = mi.Color3f(*map(float, ambient))

        def sample(self, scene, sampler, ray, medium=None, active=True):
            ray = mi.Ray3f(ray)
            radiance = mi.Color3f(0.0)
            throughput = mi.Color3f(1.0)
            alive = mi.Bool(active)
            for depth in range(1, self.max_depth + 1):
                si = scene.ray_intersect(ray, alive)
                hit = alive & si.is_valid()
                radiance += dr.select(alive & ~si.is_valid(), throughput * self.background, 0.0)
                m = Mat(self.table, si, hit)
                d = ray.d
                outward = dr.normalize(si.n)
                entering = dr.dot(d, outward) < 0.0
                n = dr.select(entering, outward, -outward)
                v = -d
                local = m.emission + self.ambient * (m.ka * m.color)
                for light in self.lights:
                    ds, irradiance = light.sample_direction(si, mi.Point2f(0.5), hit)   # I / d^2, exact
                    cos_l = dr.dot(n, ds.d)
                    facing = hit & (cos_l > 0.0)
                    blocked = scene.ray_test(si.spawn_ray_to(ds.p), facing)
                    lit = facing & ~blocked
                    local += dr.select(lit, m.response(n, v, ds.d, cos_l, irradiance), 0.0)
                radiance += dr.select(hit, throughput * local, 0.0)
                if depth == self.max_depth:
                    break
                eta = dr.select(entering, m.ior, dr.rcp(m.ior))
                cos_i = dr.dot(n, v)
                ratio = dr.rcp(eta)
                cos_t2 = 1.0 - ratio * ratio * (1.0 - cos_i * cos_i)   # < 0: total internal reflection
                can_refract = (m.kt > 0.0) & (cos_t2 >= 0.0)
                refract_weight = dr.select(can_refract, m.kt * (1.0 - m.transmission_split(cos_i, eta)) * m.color, 0.0)
                reflect_weight = dr.select(m.kr > 0.0, m.kr * m.reflectance(cos_i, eta), 0.0)
                p_refract, p_reflect = mean3(refract_weight), mean3(reflect_weight)
                total = p_refract + p_reflect
                go = hit & (total > 0.0)
                p_refract = dr.select(go, p_refract / total, 0.0)
                refract = go & (sampler.next_1d(go) < p_refract)
                refracted = ratio * d + (ratio * cos_i - dr.safe_sqrt(cos_t2)) * n
                reflected = d + 2.0 * cos_i * n
                direction = dr.normalize(dr.select(refract, refracted, reflected))
                weight = dr.select(refract, refract_weight / dr.maximum(p_refract, 1e-30),
                                   reflect_weight / dr.maximum(1.0 - p_refract, 1e-30))
                throughput = dr.select(go, throughput * weight, 0.0)
                ray = si.spawn_ray(direction)
                alive = go
            return radiance, mi.Bool(active), []   # valid: the film's alpha only (rgb film: unused)

        def aov_names(self):
            return []

        def to_string(self):
            return f"WhittedIntegrator[max_depth={self.max_depth}]"

    mi.register_integrator("whitted_bench", lambda props: WhittedIntegrator(props))
    _register.done = True
