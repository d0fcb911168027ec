"""The Whitted integrator of the equal-quality benchmark (plugin name "whitted_bench"), in Python with Dr.Jit:
the tracer's model, as tracer/reference.py evaluates it (_trace, _response, _reflectance, _transmission_split),
on Mitsuba's analytic spheres, with the tracer's lights evaluated in the integrator (light_sample, as
_light_sampler; the Mitsuba scene has no emitters, and no light is visible); power = the tracer's strength x
colour:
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

Mitsuba's types exist only once a variant is set, so mitsuba_whitted.import_mitsuba imports this module after
setting it; the import registers the plugin.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

SINGULAR_ALPHA2 = 2e-10   # tracer/reference.py: roughness^4 at or under it is a delta lobe (no highlight)
COLOR_FIELDS = ("color", "specular_color", "emission")


# ---- the shading model's terms ------------------------------------------------------------------------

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


def vec3(v):
    return mi.Vector3f(*map(float, v))


class HitMaterial:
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
                value = mi.Color3f(*map(float, value)) if name in COLOR_FIELDS else mi.Float(float(value))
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


# ---- the lights -----------------------------------------------------------------------------------------

def light_sample(light, sampler, si, active):
    """tracer/reference.py _light_sampler, one sample of one light at the hit points si.p: the unit
    direction to the sample, the point to send the shadow ray to (None: to infinity), the irradiance on
    a surface facing it, and where it counts. A sized light draws its sample point from the path's
    sampler (one independent point per light per path, where the tracer takes shadow_samples stratified
    ones: the same expectation); a light without a size draws nothing."""
    power = mi.Color3f(*map(float, light.color * light.strength))
    if light.type == "sun":
        return sun_sample(light, sampler, active, power)
    if light.type == "area":
        return area_sample(light, sampler, si, active, power)
    return point_sample(light, sampler, si, active, power)


def sun_sample(light, sampler, active, power):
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


def area_sample(light, sampler, si, active, power):
    """A one-sided rectangle or disk (ellipse) emitting along its direction."""
    position = vec3(light.position)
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


def point_sample(light, sampler, si, active, power):
    """Point and spot lights: a disk of the light's radius facing the shaded point; a spot's cone as a mask."""
    position = vec3(light.position)
    mask, valid = mi.Float(1.0), mi.Bool(True)
    if light.type == "spot":
        mask = spot_mask(light, si, position)
        valid = mask > 0.0
    q = mi.Point3f(position)
    if light.radius > 0:
        frame = mi.Frame3f(dr.normalize(si.p - position))
        disk = mi.warp.square_to_uniform_disk_concentric(sampler.next_2d(active))
        q = mi.Point3f(position + (light.radius * disk.x) * frame.s + (light.radius * disk.y) * frame.t)
    to_light = q - si.p
    dist2 = dr.squared_norm(to_light)
    return to_light * dr.rsqrt(dist2), q, power * (mask / dist2), valid


def spot_mask(light, si, position):
    cos_half = math.cos(math.radians(light.spot_angle_deg) / 2)
    smooth = light.blend * (1.0 - cos_half)
    cos_axis = dr.dot(dr.normalize(si.p - position), vec3(light.direction))
    if smooth > 0:
        x = dr.clip((cos_axis - cos_half) / smooth, 0.0, 1.0)
        return x * x * (3.0 - 2.0 * x)
    return dr.select(cos_axis > cos_half, 1.0, 0.0)


# ---- the integrator -----------------------------------------------------------------------------------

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
            m = HitMaterial(self.table, si, hit)
            d = ray.d
            outward = dr.normalize(si.n)
            entering = dr.dot(d, outward) < 0.0
            n = dr.select(entering, outward, -outward)
            v = -d
            radiance += dr.select(hit, throughput * self.local_radiance(scene, sampler, si, hit, m, n, v), 0.0)
            if depth == self.max_depth:
                break
            direction, weight, go = self.specular_bounce(sampler, hit, m, d, v, n, entering)
            throughput = dr.select(go, throughput * weight, 0.0)
            ray = si.spawn_ray(direction)
            alive = go
        return radiance, mi.Bool(active), []   # valid: the film's alpha only (rgb film: unused)

    def local_radiance(self, scene, sampler, si, hit, m, n, v):
        """Emission, ambient and the direct light of every light at the hits, seen from v."""
        local = m.emission + self.ambient * (m.ka * m.color)
        for light in self.lights:
            l, target, irradiance, valid = light_sample(light, sampler, si, hit)
            cos_l = dr.dot(n, l)
            lit = hit & valid & (cos_l > 0.0)
            if light.cast_shadow:   # every sphere blocks, up to the sample point (a sun's: infinity)
                shadow = si.spawn_ray(l) if target is None else si.spawn_ray_to(target)
                lit &= ~scene.ray_test(shadow, lit)
            local += dr.select(lit, m.response(n, v, l, cos_l, irradiance), 0.0)
        return local

    @staticmethod
    def specular_bounce(sampler, hit, m, d, v, n, entering):
        """One of the delta lobes (refraction, mirror reflection) drawn by weight: the new direction, the
        throughput's factor, and the lanes that go on."""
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
        return direction, weight, go

    def aov_names(self):
        return []

    def to_string(self):
        return f"WhittedIntegrator[max_depth={self.max_depth}]"


mi.register_integrator("whitted_bench", lambda props: WhittedIntegrator(props))
