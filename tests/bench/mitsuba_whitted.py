"""Mitsuba 3 side of the equal-quality benchmark (tests/bench/equal_quality.py): the tracer's scene as a
Mitsuba scene, and a Whitted integrator written for it in Python with Dr.Jit.

Needs .venv-bench (requirements-bench.txt: mitsuba, drjit) and LLVM 19 for the llvm_ad_rgb variant
(Dr.Jit loads libLLVM at run time; the system's LLVM 14/15 abort). find_libllvm() looks for it, and
import_mitsuba() sets DRJIT_LIBLLVM_PATH before importing mitsuba, or exits with one line saying what to
install.

The integrator (WhittedIntegrator, plugin name "whitted_bench") is the tracer's model, as
tracer/reference.py evaluates it (_trace, _response, _reflectance, _transmission_split), on Mitsuba's
analytic spheres, with the tracer's lights evaluated in the integrator (light_sample, as _light_sampler;
the Mitsuba scene has no emitters, and no light is visible); power = the tracer's strength x colour:
* point lights, intensity W/sr, irradiance power / d^2; with a radius, a point drawn uniformly on a disk
  of that radius facing the shaded point; spot lights the same, times the cone's mask (full angle
  spot_angle_deg, smoothstep over blend x (1 - cos half angle) in cosine, from the light's centre);
* sun lights, irradiance power with no falloff, along -direction, or for angle_deg > 0 a direction drawn
  over a disk of tan(angle / 2) around it; the shadow ray goes to infinity;
* area lights (one-sided rectangle or disk/ellipse, radiance power, emitting along direction): a point
  drawn uniformly on it, irradiance power x area x cos_light / d^2 where cos_light = -direction . l > 0;
* a sized light takes ONE independent sample per light per path from the path's sampler (the tracer
  takes shadow_samples stratified ones: the same expectation); a light without a size draws nothing;
* at every hit, emission + ambient x ka x C + direct light from every light: a shadow ray (every sphere
  blocks, glass too, up to the light sample; none for a light with cast_shadow False), the diffuse term
  kd C E cos / pi times the dielectric layering 1 - ks albedo, and the GGX highlight E ks F D G / (4 cos_v)
  (no highlight on a singular lobe);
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
    for i, (centre, radius) in enumerate(zip(scene.spheres.centers, scene.spheres.radii)):
        data[f"sphere_{i:03d}"] = {"type": "sphere", "center": centre.tolist(), "radius": float(radius)}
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


# ---- the integrator -----------------------------------------------------------------------------------

def _register(mi, dr) -> None:
    if getattr(_register, "done", False):
        return
    import numpy as np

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

    def vec3(v):
        return mi.Vector3f(*map(float, v))

    def light_sample(light, sampler, si, active):
        """tracer/reference.py _light_sampler, one sample of one light at the hit points si.p: the unit
        direction to the sample, the point to send the shadow ray to (None: to infinity), the irradiance on
        a surface facing it, and where it counts. A sized light draws its sample point from the path's
        sampler (one independent point per light per path, where the tracer takes shadow_samples stratified
        ones: the same expectation); a light without a size draws nothing."""
        power = mi.Color3f(*map(float, light.color * light.strength))
        if light.type == "sun":
            to_sun = -np.asarray(light.direction, dtype=np.float64)
            l = vec3(to_sun)
            if light.angle_deg > 0:   # directions over a disk of tan(half angle) around the sun's
                spread = math.tan(math.radians(light.angle_deg) / 2)
                t = np.cross(to_sun, [1.0, 0.0, 0.0] if abs(to_sun[0]) < 0.9 else [0.0, 1.0, 0.0])
                t /= np.linalg.norm(t)
                b = np.cross(to_sun, t)
                disk = mi.warp.square_to_uniform_disk_concentric(sampler.next_2d(active))
                l = dr.normalize(l + (spread * disk.x) * vec3(t) + (spread * disk.y) * vec3(b))
            return l, None, power, mi.Bool(True)
        position = vec3(light.position)
        if light.type == "area":   # a one-sided rectangle or disk (ellipse) emitting along its direction
            sx, sy = map(float, light.size)
            area = sx * sy * (math.pi / 4 if light.shape == "disk" else 1.0)
            u = sampler.next_2d(active)
            if light.shape == "disk":
                disk = mi.warp.square_to_uniform_disk_concentric(u)
                lx, ly = 0.5 * disk.x, 0.5 * disk.y
            else:
                lx, ly = u.x - 0.5, u.y - 0.5
            q = mi.Point3f(position + (lx * sx) * vec3(light.axis_u) + (ly * sy) * vec3(light.axis_v()))
            to_light = q - si.p
            dist2 = dr.squared_norm(to_light)
            l = to_light * dr.rsqrt(dist2)
            cos_light = -dr.dot(l, vec3(light.direction))
            return l, q, power * (area * cos_light / dist2), cos_light > 0.0
        # Point and spot lights: a disk of the light's radius facing the shaded point; a spot's cone as a mask.
        mask, valid = mi.Float(1.0), mi.Bool(True)
        if light.type == "spot":
            cos_half = math.cos(math.radians(light.spot_angle_deg) / 2)
            smooth = light.blend * (1.0 - cos_half)
            cos_axis = dr.dot(dr.normalize(si.p - position), vec3(light.direction))
            if smooth > 0:
                x = dr.clip((cos_axis - cos_half) / smooth, 0.0, 1.0)
                mask = x * x * (3.0 - 2.0 * x)
            else:
                mask = dr.select(cos_axis > cos_half, 1.0, 0.0)
            valid = mask > 0.0
        q = mi.Point3f(position)
        if light.radius > 0:
            frame = mi.Frame3f(dr.normalize(si.p - position))
            disk = mi.warp.square_to_uniform_disk_concentric(sampler.next_2d(active))
            q = mi.Point3f(position + (light.radius * disk.x) * frame.s + (light.radius * disk.y) * frame.t)
        to_light = q - si.p
        dist2 = dr.squared_norm(to_light)
        return to_light * dr.rsqrt(dist2), q, power * (mask / dist2), valid

    class WhittedIntegrator(mi.SamplingIntegrator):
        def __init__(self, props):
            super().__init__(props)
            self.max_depth = int(props.get("max_depth", 5))
            self.table, self.lights = [], []
            self.background = mi.Color3f(0.0)
            self.ambient = mi.Color3f(0.0)

        def configure(self, table, lights, background, ambient):
            """table: (ShapePtr, tracer Material) per sphere; lights: the tracer's lights (tracer.scene
            PointLight, SpotLight, SunLight, AreaLight), evaluated by light_sample."""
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
                    l, target, irradiance, valid = light_sample(light, sampler, si, hit)
                    cos_l = dr.dot(n, l)
                    lit = hit & valid & (cos_l > 0.0)
                    if light.cast_shadow:   # every sphere blocks, up to the sample point (a sun's: infinity)
                        shadow = si.spawn_ray(l) if target is None else si.spawn_ray_to(target)
                        lit &= ~scene.ray_test(shadow, lit)
                    local += dr.select(lit, m.response(n, v, l, cos_l, irradiance), 0.0)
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
