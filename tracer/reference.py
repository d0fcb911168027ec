"""Float64 reference renderer: the same model as the shaders, written independently in numpy.

It traces the same ray tree with the same sample positions (tracer/sampling.py mirrors the shader's
integer hashing bit for bit), vectorised over all rays of one tree level at a time instead of a
per-pixel stack. Slow, but exact to the model: the ground truth the GPU is tested against.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import sampling
from .layouts import ordered_lights
from .results import RenderResult, differs_from_neighbours
from .reference_bsdf import (dot, fresnel_dielectric, fresnel_schlick, ggx_d, is_singular, normalize, smith_g1,
                             specular_albedo)
from .reference_lights import is_sized, light_sampler, world_sampler
from .scene import FIRST_SAMPLE_PASSES, PASSES, VISIBILITY_BITS, RenderSettings, Scene

UNIT_ROUNDOFF = 2.0 ** -53
REPROJECTION_ERROR = 8.0 * UNIT_ROUNDOFF  # the shader's bound (geometry.glsl), with float64's roundoff


class _Materials:
    """Material properties as arrays indexed by material id."""

    NAMES = ("color", "specular_color", "emission", "ka", "kd", "ks", "kr", "kt", "ior", "shininess", "roughness",
             "pass_index", "fresnel")

    def __init__(self, scene: Scene):
        ms = scene.materials
        self.color = np.array([m.color for m in ms])
        self.specular_color = np.array([m.specular_color for m in ms])
        self.emission = np.array([m.emission for m in ms])
        for name in ("ka", "kd", "ks", "kr", "kt", "ior", "shininess", "roughness", "pass_index"):
            setattr(self, name, np.array([getattr(m, name) for m in ms], dtype=np.float64))
        self.fresnel = np.array([m.fresnel for m in ms])

    def per_sphere(self, spheres) -> None:
        """One material per sphere, its own (Spheres.color) replacing C: the arrays indexed by sphere."""
        for name in self.NAMES:
            setattr(self, name, getattr(self, name)[spheres.materials])
        self.color = spheres.color


class ReferenceRenderer:
    def __init__(self, scene: Scene, settings: RenderSettings):
        self.scene = scene.validate()
        self.settings = settings
        settings.validate()
        self.centers = scene.spheres.centers
        self.radii = scene.spheres.radii
        self.sphere_material = scene.spheres.materials
        self.visibility = scene.spheres.visibility_bits()
        self.holdout = scene.spheres.holdouts()
        self.m = _Materials(scene)
        if scene.spheres.color is not None:
            self.m.per_sphere(scene.spheres)
            self.sphere_material = np.arange(len(scene.spheres))
        self.lights = ordered_lights(scene)
        self.rays = 0

    # ---- geometry ---------------------------------------------------------------------------------

    def _roots(self, o: np.ndarray, d: np.ndarray, i: int):
        f = o - self.centers[i]
        b = dot(f, d)
        perpendicular = f - b[:, None] * d
        r2 = self.radii[i] ** 2
        discriminant = r2 - dot(perpendicular, perpendicular)
        valid = discriminant >= 0.0
        c = dot(f, f) - r2
        q = -b - np.where(b >= 0.0, 1.0, -1.0) * np.sqrt(np.maximum(discriminant, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.where(q != 0.0, c / q, 0.0)
        return valid, np.minimum(t0, q), np.maximum(t0, q)

    def _nearest(self, o: np.ndarray, d: np.ndarray, t_max: np.ndarray, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """The nearest sphere visible to rays of `kind` in (0, t_max), and its t; -1 and inf where none."""
        best = t_max.copy()
        index = np.full(len(o), -1)
        for i in np.flatnonzero(self.visibility & VISIBILITY_BITS[kind]):
            valid, t_near, t_far = self._roots(o, d, i)
            t = np.where(t_near > 0.0, t_near, t_far)
            closer = valid & (t > 0.0) & (t < best)
            best[closer] = t[closer]
            index[closer] = i
        return np.where(index >= 0, best, np.inf), index

    def _occluded(self, o: np.ndarray, d: np.ndarray, t_max: np.ndarray) -> np.ndarray:
        blocked = np.zeros(len(o), dtype=bool)
        for i in np.flatnonzero(self.visibility & VISIBILITY_BITS["shadow"]):
            valid, t_near, t_far = self._roots(o, d, i)
            blocked |= valid & (((t_near > 0.0) & (t_near < t_max)) | ((t_far > 0.0) & (t_far < t_max)))
        return blocked

    def _offset(self, p: np.ndarray, n: np.ndarray, sphere: np.ndarray) -> np.ndarray:
        bound = (np.abs(self.centers[sphere]) + self.radii[sphere][:, None]) * REPROJECTION_ERROR
        moved = p + dot(np.abs(n), bound)[:, None] * n
        return np.nextafter(moved, moved + n)

    # ---- lighting ---------------------------------------------------------------------------------

    def _response(self, mat, n, v, l, irradiance_perp):
        m, settings = self.m, self.settings
        cos_l = dot(n, l)
        ii = irradiance_perp / math.pi
        diffuse = (m.kd[mat] * cos_l)[:, None] * m.color[mat] * ii
        if settings.specular == "phong":
            r = 2.0 * cos_l[:, None] * n - l
            lobe = np.maximum(dot(r, v), 0.0) ** m.shininess[mat]
            return diffuse + (m.ks[mat] * lobe)[:, None] * m.specular_color[mat] * ii
        cos_v = np.maximum(dot(n, v), 1e-6)
        dielectric = m.fresnel[mat] == "dielectric"
        layer = np.where(dielectric, 1.0 - m.ks[mat] * specular_albedo(cos_v, m.roughness[mat], m.ior[mat]), 1.0)
        h = normalize(l + v)
        alpha = np.maximum(m.roughness[mat] ** 2, 1e-3)
        a2 = alpha * alpha
        distribution = ggx_d(np.maximum(dot(n, h), 0.0), a2)
        g_l, g_v = smith_g1(cos_l, a2), smith_g1(cos_v, a2)
        f = self._reflectance(mat, dot(h, v), m.ior[mat])
        lobe = np.where(is_singular(m.roughness[mat]), 0.0, m.ks[mat] * distribution * g_l * g_v / (4.0 * cos_v))
        specular = irradiance_perp * f * lobe[:, None]
        return diffuse * layer[:, None] + specular

    def _reflectance(self, mat, cos_i, eta):
        m = self.m
        kind = m.fresnel[mat][:, None]
        cs = m.specular_color[mat]
        return np.where(kind == "dielectric", fresnel_dielectric(cos_i, eta)[:, None] * cs,
                        np.where(kind == "conductor", fresnel_schlick(cs, cos_i), cs))

    def _transmission_split(self, mat, cos_i, eta):
        m = self.m
        kind = m.fresnel[mat]
        conductor = fresnel_schlick(m.specular_color[mat], cos_i).max(axis=1)
        return np.where(kind == "dielectric", fresnel_dielectric(cos_i, eta),
                        np.where(kind == "conductor", conductor, 0.0))

    def _shadowed(self, mat, p, n, v, l, dist, irradiance_perp, active, cast_shadow):
        """Response of light samples, zero where behind the surface, inactive or blocked (a light that
        casts no shadow is never blocked, and takes no shadow rays)."""
        facing = active & (dot(n, l) > 0.0)
        out = np.zeros((len(p), 3))
        if facing.any():
            idx = np.flatnonzero(facing)
            if cast_shadow:
                self.rays += len(idx)
                idx = idx[~self._occluded(p[idx], l[idx], dist[idx])]
            out[idx] = self._response(mat[idx], n[idx], v[idx], l[idx], irradiance_perp[idx])
        return out

    def _direct(self, mat, p, n, v, seeds, sample, code):
        """Direct light at points p: per light, and for the world where it lights, the mean of its samples'
        shadowed responses."""
        total = np.zeros((len(p), 3))
        for light_index, light in enumerate(self.lights):
            scramble = sampling.light_scramble(seeds, code, light_index)
            sized = is_sized(light)
            count = self.settings.shadow_samples if sized else 1
            sample_light = light_sampler(light, p)
            light_sum = np.zeros((len(p), 3))
            for k in range(count):
                u = sampling.sobol_2d(sample * count + k, scramble) if sized else None
                light_sum += self._shadowed(mat, p, n, v, *sample_light(u), light.cast_shadow)
            total += light_sum / count
        if np.any(self.scene.world.light > 0):   # its samples take the ordinal after the last light's
            scramble = sampling.light_scramble(seeds, code, len(self.lights))
            count = self.settings.shadow_samples
            sample_world = world_sampler(self.scene.world.light, n)
            for k in range(count):
                total += self._shadowed(mat, p, n, v, *sample_world(sampling.sobol_2d(sample * count + k, scramble)),
                                        True) / count
        return total

    # ---- the ray tree -----------------------------------------------------------------------------

    def _trace(self, o, d, w, depth, code, pixel, seeds, sample, radiance, coverage, t_max, kind):
        """Trace a batch of rays of one tree level (rays of `kind`, up to t_max) and recurse into their
        children."""
        self.rays += len(o)
        t, sphere = self._nearest(o, d, t_max, kind)
        miss = sphere < 0
        np.add.at(radiance, pixel[miss], w[miss] * self.scene.world.background)
        hit = ~miss
        if depth == 1:   # camera rays: a holdout leaves the pixel transparent and black
            hit &= ~self.holdout[np.maximum(sphere, 0)]
            coverage[pixel[hit]] += 1.0
        if not hit.any():
            return
        o, d, w, t, sphere, code, pixel = o[hit], d[hit], w[hit], t[hit], sphere[hit], code[hit], pixel[hit]
        m, mat = self.m, self.sphere_material[sphere]
        center, radius = self.centers[sphere], self.radii[sphere]
        outward = normalize(o + t[:, None] * d - center)
        p = center + radius[:, None] * outward
        entering = dot(d, outward) < 0.0
        n = np.where(entering[:, None], outward, -outward)
        v = -d
        eta = np.where(entering, m.ior[mat], 1.0 / m.ior[mat])
        cos_i = dot(n, v)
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
            self._trace(self._offset(p[go], -n[go], sphere[go]), normalize(refracted), refract_weight[go],
                        depth + 1, code[go] * np.uint32(2) + np.uint32(1), pixel[go], seeds, sample,
                        radiance, coverage, np.full(go.sum(), np.inf), "transmission")
        reflect_weight = w * m.kr[mat][:, None] * self._reflectance(mat, cos_i, eta)
        go = (m.kr[mat] > 0) & self._worth(reflect_weight, threshold)
        if go.any():
            reflected = d[go] + 2.0 * cos_i[go][:, None] * n[go]
            self._trace(outside[go], reflected, reflect_weight[go], depth + 1, code[go] * np.uint32(2),
                        pixel[go], seeds, sample, radiance, coverage, np.full(go.sum(), np.inf), "reflection")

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
        o, d = camera.pinhole_rays(film_x, film_y, settings.width, settings.height)
        right, up, forward = camera.basis()
        if camera.aperture_radius > 0:   # (orthographic cameras have none)
            focus = camera.position + d * (camera.focus_distance / (d @ forward))[:, None]
            lx, ly = sampling.concentric_disk(*sampling.sobol_2d(np.full(len(px), sample),
                                                                 sampling.hash_pair(seeds, 1)))
            o = (camera.position + (lx * camera.aperture_radius)[:, None] * right
                 + (ly * camera.aperture_radius)[:, None] * up)
            d = normalize(focus - o)
        # Clipping by depth along the view axis, as Cycles clips: start on the near plane.
        depth_per_t = d @ forward
        o = o + (camera.clip_start / depth_per_t)[:, None] * d
        far = np.inf if camera.clip_end is None else (camera.clip_end - camera.clip_start) / depth_per_t
        return o, d, np.broadcast_to(far, len(o)).astype(np.float64)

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
                o, d, t_max = self._camera_rays(px[where], py[where], seeds[where], sample)
                self._trace(o, d, np.ones((len(o), 3)), 1, np.ones(len(o), dtype=np.uint32), pixel[where],
                            seeds, sample, radiance, coverage, t_max, "camera")
            return np.concatenate([radiance, coverage[:, None]], axis=1)

        image = samples(0, settings.spp, pixel) / settings.spp
        if settings.adaptive_spp > 0:  # Whitted's adaptive supersampling, as the GPU renderer does it
            marked = differs_from_neighbours(image.reshape(height, width, 4), settings.adaptive_threshold).ravel()
            extra = samples(settings.spp, settings.adaptive_spp, pixel[marked])
            total = settings.spp + settings.adaptive_spp
            image[marked] = (image[marked] * settings.spp + extra[marked]) / total
        passes = self._passes(px, py, seeds) if settings.passes else {}
        render_ms = (time.perf_counter() - start) * 1000.0
        stats = {"width": width, "height": height, "spp": settings.spp, "max_depth": settings.max_depth,
                 "min_contribution": settings.min_contribution, "shadow_samples": settings.shadow_samples,
                 "specular": settings.specular, "spheres": len(self.radii), "lights": len(self.lights),
                 "path": "reference", "device": "numpy float64", "compile_ms": 0.0,
                 "render_ms": round(render_ms, 3), "cpu_ms": round((time.process_time() - cpu_start) * 1000.0, 3),
                 "rays": self.rays, "rays_per_s": round(self.rays / max(render_ms / 1000.0, 1e-9), 1)}
        return RenderResult(image=image.reshape(height, width, 4), stats=stats,
                            passes={name: value.reshape(height, width, -1) for name, value in passes.items()})

    def _passes(self, px, py, seeds) -> dict:
        """The render passes (scene.PASSES): per pixel, the mean over its camera samples of what the camera
        ray meets first (FIRST_SAMPLE_PASSES: its first sample's)."""
        camera, world, m = self.scene.camera, self.scene.world, self.m
        _, _, forward = camera.basis()
        sums = {name: np.zeros((len(px), channels)) for name, channels in PASSES.items()}
        for sample in range(self.settings.spp):
            o, d, t_max = self._camera_rays(px, py, seeds, sample)
            t, sphere = self._nearest(o, d, t_max, "camera")
            hit = sphere >= 0
            center, radius = self.centers[sphere[hit]], self.radii[sphere[hit]]
            outward = normalize(o[hit] + t[hit, None] * d[hit] - center)
            p = center + radius[:, None] * outward
            values = {name: np.zeros((len(px), channels)) for name, channels in PASSES.items()}
            values["depth"][:] = 1e10
            values["mist"][:] = 1.0
            values["normal"][hit] = np.where((dot(d[hit], outward) < 0.0)[:, None], outward, -outward)
            values["depth"][hit, 0] = (p - camera.position) @ forward
            values["position"][hit] = p
            distance = values["depth"][hit, 0] if camera.projection == "orthographic" else \
                np.linalg.norm(p - camera.position, axis=1)
            mist = np.clip((distance - world.mist_start) / world.mist_depth, 0.0, 1.0) ** world.mist_falloff
            values["mist"][hit, 0] = mist
            mat = self.sphere_material[sphere[hit]]
            albedo = (m.kd[mat, None] * m.color[mat] + (m.ks[mat] + m.kr[mat])[:, None] * m.specular_color[mat]
                      + m.kt[mat, None] * m.color[mat])
            values["albedo"][hit] = np.clip(albedo, 0.0, 1.0)
            values["material_index"][hit, 0] = m.pass_index[mat]
            values["object_index"][hit, 0] = self.scene.spheres.object_indices()[sphere[hit]]
            for name in PASSES:
                if name not in FIRST_SAMPLE_PASSES:
                    sums[name] += values[name] / self.settings.spp
                elif sample == 0:
                    sums[name] = values[name]
        return {name: sums[name] for name in self.settings.passes}


def render_reference(scene: Scene, settings: RenderSettings) -> RenderResult:
    """Render with the float64 reference; the image is float64 (height, width, 4), row 0 at the top."""
    return ReferenceRenderer(scene, settings).render()
