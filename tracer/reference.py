"""Float64 reference renderer: the same model as shaders/trace.glsl, written independently in numpy.

It traces the same ray tree with the same sample positions (tracer/sampling.py mirrors the shader's
integer hashing bit for bit), vectorised over all rays of one tree level at a time instead of a
per-pixel stack. Slow, but exact to the model: the ground truth the GPU is tested against.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import sampling
from .program import ordered_lights
from .renderer import RenderResult, differs_from_neighbours
from .scene import AreaLight, PointLight, RenderSettings, Scene, SpotLight, SunLight

FRESNEL_DIELECTRIC, FRESNEL_CONDUCTOR, FRESNEL_NONE = 0, 1, 2
F64_ERROR = 8.0 * 2.0 ** -53  # the shader's error bound, with float64's unit roundoff
SINGULAR_ALPHA2 = 2e-10  # Cycles' BSDF_ROUGHNESS_SQ_THRESH: alpha_x * alpha_y at or under it is a delta lobe


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def fresnel_dielectric(cos_i: np.ndarray, eta: np.ndarray) -> np.ndarray:
    c = np.abs(cos_i)
    g2 = eta * eta - 1.0 + c * c
    g = np.sqrt(np.maximum(g2, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (g - c) / (g + c)
        b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
        f = 0.5 * a * a * (1.0 + b * b)
    return np.where(g2 <= 0.0, 1.0, f)


def fresnel_schlick(f0: np.ndarray, cos_i: np.ndarray) -> np.ndarray:
    m = np.clip(1.0 - cos_i, 0.0, 1.0)[:, None]
    return f0 + (1.0 - f0) * m ** 5


def specular_albedo(cos_v: np.ndarray, roughness: np.ndarray, ior: np.ndarray) -> np.ndarray:
    """Directional albedo of a dielectric GGX layer seen from cos_v (Karis' fit of the split-sum table,
    Schlick Fresnel with F0 from the IOR): the part of the base that Principled's layering takes away."""
    f0 = ((ior - 1.0) / (ior + 1.0)) ** 2
    r = roughness[:, None] * np.array([-1.0, -0.0275, -0.572, 0.022]) + np.array([1.0, 0.0425, 1.04, -0.04])
    a004 = np.minimum(r[:, 0] ** 2, np.exp2(-9.28 * cos_v)) * r[:, 0] + r[:, 1]
    return np.clip(f0 * (-1.04 * a004 + r[:, 2]) + (1.04 * a004 + r[:, 3]), 0.0, 1.0)


class _Materials:
    """Material properties as arrays indexed by material id."""

    def __init__(self, scene: Scene):
        ms = scene.materials
        self.color = np.array([m.color for m in ms])
        self.specular_color = np.array([m.specular_color for m in ms])
        self.emission = np.array([m.emission for m in ms])
        for name in ("ka", "kd", "ks", "kr", "kt", "ior", "shininess", "roughness"):
            setattr(self, name, np.array([getattr(m, name) for m in ms], dtype=np.float64))
        kinds = {"dielectric": FRESNEL_DIELECTRIC, "conductor": FRESNEL_CONDUCTOR, "none": FRESNEL_NONE}
        self.fresnel = np.array([kinds[m.fresnel] for m in ms])


class ReferenceRenderer:
    def __init__(self, scene: Scene, settings: RenderSettings):
        self.scene = scene.validate()
        self.settings = settings
        settings.validate()
        self.centers = scene.spheres.centers
        self.radii = scene.spheres.radii
        self.sphere_material = scene.spheres.materials
        self.m = _Materials(scene)
        self.lights = ordered_lights(scene)
        self.rays = 0

    # ---- geometry ---------------------------------------------------------------------------------

    def _roots(self, o: np.ndarray, d: np.ndarray, i: int):
        f = o - self.centers[i]
        b = _dot(f, d)
        perpendicular = f - b[:, None] * d
        r2 = self.radii[i] ** 2
        discriminant = r2 - _dot(perpendicular, perpendicular)
        valid = discriminant >= 0.0
        c = _dot(f, f) - r2
        q = -b - np.where(b >= 0.0, 1.0, -1.0) * np.sqrt(np.maximum(discriminant, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.where(q != 0.0, c / q, 0.0)
        return valid, np.minimum(t0, q), np.maximum(t0, q)

    def _nearest(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        best = np.full(len(o), np.inf)
        index = np.full(len(o), -1)
        for i in range(len(self.radii)):
            valid, t_near, t_far = self._roots(o, d, i)
            t = np.where(t_near > 0.0, t_near, t_far)
            closer = valid & (t > 0.0) & (t < best)
            best[closer] = t[closer]
            index[closer] = i
        return best, index

    def _occluded(self, o: np.ndarray, d: np.ndarray, t_max: np.ndarray) -> np.ndarray:
        blocked = np.zeros(len(o), dtype=bool)
        for i in range(len(self.radii)):
            valid, t_near, t_far = self._roots(o, d, i)
            blocked |= valid & (((t_near > 0.0) & (t_near < t_max)) | ((t_far > 0.0) & (t_far < t_max)))
        return blocked

    def _offset(self, p: np.ndarray, n: np.ndarray, sphere: np.ndarray) -> np.ndarray:
        bound = (np.abs(self.centers[sphere]) + self.radii[sphere][:, None]) * F64_ERROR
        moved = p + _dot(np.abs(n), bound)[:, None] * n
        return np.nextafter(moved, moved + n)

    # ---- lighting ---------------------------------------------------------------------------------

    def _response(self, mat, n, v, l, irradiance_perp):
        m, settings = self.m, self.settings
        cos_l = _dot(n, l)
        ii = irradiance_perp / math.pi
        diffuse = (m.kd[mat] * cos_l)[:, None] * m.color[mat] * ii
        if settings.specular == "phong":
            r = 2.0 * cos_l[:, None] * n - l
            lobe = np.maximum(_dot(r, v), 0.0) ** m.shininess[mat]
            return diffuse + (m.ks[mat] * lobe)[:, None] * m.specular_color[mat] * ii
        cos_v = np.maximum(_dot(n, v), 1e-6)
        dielectric = m.fresnel[mat] == FRESNEL_DIELECTRIC
        layer = np.where(dielectric, 1.0 - m.ks[mat] * specular_albedo(cos_v, m.roughness[mat], m.ior[mat]), 1.0)
        # Cycles evaluates no microfacet lobe with alpha_x * alpha_y <= 2e-10 (singular): no highlight.
        singular = m.roughness[mat] ** 4 <= SINGULAR_ALPHA2
        h = _normalize(l + v)
        alpha = np.maximum(m.roughness[mat] ** 2, 1e-3)
        a2 = alpha * alpha
        cos_h = np.maximum(_dot(n, h), 0.0)
        denominator = cos_h * cos_h * (a2 - 1.0) + 1.0
        distribution = a2 / (math.pi * denominator * denominator)
        g_l = 2.0 * cos_l / (cos_l + np.sqrt(a2 + (1.0 - a2) * cos_l * cos_l))
        g_v = 2.0 * cos_v / (cos_v + np.sqrt(a2 + (1.0 - a2) * cos_v * cos_v))
        f = self._reflectance(mat, _dot(h, v), m.ior[mat])
        lobe = np.where(singular, 0.0, m.ks[mat] * distribution * g_l * g_v / (4.0 * cos_v))
        specular = irradiance_perp * f * lobe[:, None]
        return diffuse * layer[:, None] + specular

    def _reflectance(self, mat, cos_i, eta):
        m = self.m
        kind = m.fresnel[mat][:, None]
        cs = m.specular_color[mat]
        return np.where(kind == FRESNEL_DIELECTRIC, fresnel_dielectric(cos_i, eta)[:, None] * cs,
                        np.where(kind == FRESNEL_CONDUCTOR, fresnel_schlick(cs, cos_i), cs))

    def _transmission_split(self, mat, cos_i, eta):
        m = self.m
        kind = m.fresnel[mat]
        conductor = fresnel_schlick(m.specular_color[mat], cos_i).max(axis=1)
        return np.where(kind == FRESNEL_DIELECTRIC, fresnel_dielectric(cos_i, eta),
                        np.where(kind == FRESNEL_CONDUCTOR, conductor, 0.0))

    def _shadowed(self, mat, p, n, v, l, dist, irradiance_perp, active):
        """Response of light samples, zero where behind the surface, inactive or blocked."""
        facing = active & (_dot(n, l) > 0.0)
        self.rays += int(facing.sum())
        out = np.zeros((len(p), 3))
        if facing.any():
            idx = np.flatnonzero(facing)
            visible = ~self._occluded(p[idx], l[idx], dist[idx])
            idx = idx[visible]
            out[idx] = self._response(mat[idx], n[idx], v[idx], l[idx], irradiance_perp[idx])
        return out

    def _direct(self, mat, p, n, v, seeds, sample, code):
        settings = self.settings
        total = np.zeros((len(p), 3))
        for light_index, light in enumerate(self.lights):
            scramble = sampling.light_scramble(seeds, code, light_index)
            power = light.color * light.strength
            sized = (isinstance(light, (PointLight, SpotLight)) and light.radius > 0
                     or isinstance(light, SunLight) and light.angle_deg > 0 or isinstance(light, AreaLight))
            count = settings.shadow_samples if sized else 1
            mask = np.ones(len(p))
            if isinstance(light, SpotLight):
                cos_half = math.cos(math.radians(light.spot_angle_deg) / 2)
                smooth = light.blend * (1.0 - cos_half)
                cos_axis = _dot(_normalize(p - light.position), np.broadcast_to(light.direction, p.shape))
                mask = (_smoothstep((cos_axis - cos_half) / smooth) if smooth > 0
                        else (cos_axis > cos_half).astype(np.float64))
            active = mask > 0.0
            light_sum = np.zeros((len(p), 3))
            for k in range(count):
                u = sampling.sobol_2d(sample * count + k, scramble) if sized else None
                if isinstance(light, SunLight):
                    to_sun = np.broadcast_to(-light.direction, p.shape)
                    l = to_sun
                    if sized:
                        t, b = sampling.orthonormal_basis(to_sun)
                        dx, dy = sampling.concentric_disk(*u)
                        spread = math.tan(math.radians(light.angle_deg) / 2)
                        l = _normalize(to_sun + (dx * spread)[:, None] * t + (dy * spread)[:, None] * b)
                    dist = np.full(len(p), np.inf)
                    irradiance = np.broadcast_to(power, p.shape)
                    cos_light = np.ones(len(p))
                else:
                    if isinstance(light, AreaLight):
                        dx, dy = sampling.concentric_disk(*u)
                        lx, ly = (0.5 * dx, 0.5 * dy) if light.shape == "disk" else (u[0] - 0.5, u[1] - 0.5)
                        q = (light.position + (lx * light.size[0])[:, None] * light.axis_u
                             + (ly * light.size[1])[:, None] * light.axis_v())
                    elif sized:
                        axis = _normalize(p - light.position)
                        t, b = sampling.orthonormal_basis(axis)
                        dx, dy = sampling.concentric_disk(*u)
                        q = light.position + (dx * light.radius)[:, None] * t + (dy * light.radius)[:, None] * b
                    else:
                        q = np.broadcast_to(light.position, p.shape)
                    to_light = q - p
                    dist = np.linalg.norm(to_light, axis=1)
                    l = to_light / dist[:, None]
                    cos_light = np.ones(len(p))
                    scale = mask / dist ** 2
                    if isinstance(light, AreaLight):
                        sx, sy = light.size
                        area = sx * sy * (math.pi / 4 if light.shape == "disk" else 1.0)
                        cos_light = -(l @ light.direction)
                        scale = area * cos_light / dist ** 2
                    irradiance = power * scale[:, None]
                light_sum += self._shadowed(mat, p, n, v, l, dist, irradiance, active & (cos_light > 0.0))
            total += light_sum / count
        return total

    # ---- the ray tree -----------------------------------------------------------------------------

    def _trace(self, o, d, w, depth, code, pixel, seeds, sample, radiance, coverage):
        """Trace a batch of rays of one tree level and recurse into their children."""
        self.rays += len(o)
        t, sphere = self._nearest(o, d)
        miss = sphere < 0
        np.add.at(radiance, pixel[miss], w[miss] * self.scene.world.background)
        hit = ~miss
        if depth == 1:
            coverage[pixel[hit]] += 1.0
        if not hit.any():
            return
        o, d, w, t, sphere, code, pixel = o[hit], d[hit], w[hit], t[hit], sphere[hit], code[hit], pixel[hit]
        m, mat = self.m, self.sphere_material[sphere]
        centre, radius = self.centers[sphere], self.radii[sphere]
        outward = _normalize(o + t[:, None] * d - centre)
        p = centre + radius[:, None] * outward
        entering = _dot(d, outward) < 0.0
        n = np.where(entering[:, None], outward, -outward)
        v = -d
        eta = np.where(entering, m.ior[mat], 1.0 / m.ior[mat])
        cos_i = _dot(n, v)
        outside = self._offset(p, n, sphere)
        local = (m.emission[mat] + self.scene.world.ambient * (m.ka[mat][:, None] * m.color[mat])
                 + self._direct(mat, outside, n, v, seeds[pixel], sample, code))
        np.add.at(radiance, pixel, w * local)
        if depth >= self.settings.max_depth:
            return
        threshold = self.settings.min_contribution
        # Refraction first, then reflection: the order does not change the sum.
        split = self._transmission_split(mat, cos_i, eta)
        refract_weight = w * (m.kt[mat] * (1.0 - split))[:, None] * m.color[mat]
        ratio = 1.0 / eta
        cos_t2 = 1.0 - ratio ** 2 * (1.0 - cos_i ** 2)  # negative under total internal reflection
        go = (m.kt[mat] > 0) & self._worth(refract_weight, threshold) & (cos_t2 >= 0.0)
        if go.any():
            refracted = (ratio[go, None] * d[go]
                         + (ratio[go] * cos_i[go] - np.sqrt(cos_t2[go]))[:, None] * n[go])
            self._trace(self._offset(p[go], -n[go], sphere[go]), _normalize(refracted), refract_weight[go],
                        depth + 1, code[go] * np.uint32(2) + np.uint32(1), pixel[go], seeds, sample,
                        radiance, coverage)
        reflect_weight = w * m.kr[mat][:, None] * self._reflectance(mat, cos_i, eta)
        go = (m.kr[mat] > 0) & self._worth(reflect_weight, threshold)
        if go.any():
            reflected = d[go] + 2.0 * cos_i[go][:, None] * n[go]
            self._trace(outside[go], reflected, reflect_weight[go], depth + 1, code[go] * np.uint32(2),
                        pixel[go], seeds, sample, radiance, coverage)

    @staticmethod
    def _worth(weight: np.ndarray, threshold: float) -> np.ndarray:
        peak = weight.max(axis=1)
        return (peak > 0.0) & (peak >= threshold)

    def _camera_rays(self, px, py, seeds, sample):
        camera, settings = self.scene.camera, self.settings
        table = sampling.filter_table(settings.pixel_filter, settings.filter_width)
        ux, uy = sampling.sobol_2d(np.full(len(px), sample), sampling.hash_pair(seeds, 0))
        film_x = px + 0.5 + sampling.filter_offset(table, ux)
        film_y = py + 0.5 + sampling.filter_offset(table, uy)
        right, up, forward = camera.basis()
        hx, hy = camera.half_extent(settings.width, settings.height)
        shift = camera.shift * 2.0 * max(hx, hy)
        plane_x = (2.0 * film_x / settings.width - 1.0) * hx + shift[0]
        plane_y = (1.0 - 2.0 * film_y / settings.height) * hy + shift[1]
        offset = plane_x[:, None] * right + plane_y[:, None] * up
        if camera.projection == "orthographic":
            return camera.position + offset, np.broadcast_to(forward, offset.shape).copy()
        d = _normalize(offset + forward)
        if camera.aperture_radius == 0:
            return np.broadcast_to(camera.position, d.shape).copy(), d
        focus = camera.position + d * (camera.focus_distance / (d @ forward))[:, None]
        lx, ly = sampling.concentric_disk(*sampling.sobol_2d(np.full(len(px), sample),
                                                             sampling.hash_pair(seeds, 1)))
        o = (camera.position + (lx * camera.aperture_radius)[:, None] * right
             + (ly * camera.aperture_radius)[:, None] * up)
        return o, _normalize(focus - o)

    def render(self) -> RenderResult:
        settings = self.settings
        x0, y0, width, height = settings.window()
        py, px = np.mgrid[y0:y0 + height, x0:x0 + width]
        px, py = px.ravel().astype(np.float64), py.ravel().astype(np.float64)
        seeds = sampling.pixel_seed(px.astype(np.int64), py.astype(np.int64))
        pixel = np.arange(len(px))
        cpu_start, start = time.process_time(), time.perf_counter()

        def samples(first: int, count: int, where: np.ndarray) -> np.ndarray:
            """Sum of RGB and coverage over samples first..first+count-1 of the pixels `where`."""
            radiance, coverage = np.zeros((len(px), 3)), np.zeros(len(px))
            for sample in range(first, first + count):
                o, d = self._camera_rays(px[where], py[where], seeds[where], sample)
                self._trace(o, d, np.ones((len(o), 3)), 1, np.ones(len(o), dtype=np.uint32), pixel[where],
                            seeds, sample, radiance, coverage)
            return np.concatenate([radiance, coverage[:, None]], axis=1)

        image = samples(0, settings.spp, pixel) / settings.spp
        if settings.adaptive_spp > 0:  # Whitted's adaptive supersampling, as the GPU renderer does it
            marked = differs_from_neighbours(image.reshape(height, width, 4), settings.adaptive_threshold).ravel()
            extra = samples(settings.spp, settings.adaptive_spp, pixel[marked])
            total = settings.spp + settings.adaptive_spp
            image[marked] = (image[marked] * settings.spp + extra[marked]) / total
        render_ms = (time.perf_counter() - start) * 1000.0
        stats = {"width": width, "height": height, "spp": settings.spp, "max_depth": settings.max_depth,
                 "min_contribution": settings.min_contribution, "shadow_samples": settings.shadow_samples,
                 "specular": settings.specular, "spheres": len(self.radii), "lights": len(self.lights),
                 "path": "reference", "device": "numpy float64", "compile_ms": 0.0,
                 "render_ms": round(render_ms, 3), "cpu_ms": round((time.process_time() - cpu_start) * 1000.0, 3),
                 "rays": self.rays, "rays_per_s": round(self.rays / max(render_ms / 1000.0, 1e-9), 1)}
        return RenderResult(image=image.reshape(height, width, 4), stats=stats)


def render_reference(scene: Scene, settings: RenderSettings) -> RenderResult:
    """Render with the float64 reference; the image is float64 (height, width, 4), row 0 at the top."""
    return ReferenceRenderer(scene, settings).render()
