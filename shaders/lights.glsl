// Lights: the samples each type takes, and direct_light, which sums them all (a struct and a loader
// per type: tracer/layouts.py, LIGHTS). Lights are numbered across types in tracer/layouts.py's
// LIGHT_ORDER, FIRST_<TYPE> the first of a type: the number selects the light's sample scramble.

uniform int u_shadow_samples;

// Light `ordinal` (the numbering above) is about to be sampled: whether it casts shadows.
#if HAS_SHADOWLESS
uniform uint u_shadowless[SHADOWLESS_WORDS];   // bit ordinal % 32 of word ordinal / 32: casts none
void select_light(int ordinal) {
    g_light_casts_shadow = (u_shadowless[ordinal / 32] & (1u << uint(ordinal % 32))) == 0u;
}
#else
void select_light(int ordinal) {}
#endif

// Samples per light of a kind: a constant 1 where no light of the kind has a size, so that the sample
// loop unrolls away (llvmpipe runs every loop's body at least once, and every branch, for all lanes).
int light_sample_count(float size) { return size > 0.0 ? u_shadow_samples : 1; }
#if SOFT_POINT
#define POINT_SAMPLES(size) light_sample_count(size)
#else
#define POINT_SAMPLES(size) 1
#endif
#if SOFT_SPOT
#define SPOT_SAMPLES(size) light_sample_count(size)
#else
#define SPOT_SAMPLES(size) 1
#endif
#if SOFT_SUN
#define SUN_SAMPLES(size) light_sample_count(size)
#else
#define SUN_SAMPLES(size) 1
#endif

// Point on a disk of `radius` centred at `center`, facing `p`.
vec3 disk_facing(vec3 center, vec3 p, float radius, vec2 u) {
    vec3 axis = normalize(p - center);
    vec3 t, b;
    orthonormal_basis(axis, t, b);
    vec2 d = concentric_disk(u) * radius;
    return center + d.x * t + d.y * b;
}

// A point or spot light of intensity W/sr: `count` samples of its disk of `radius` facing the point
// (`soft`: a constant, false where no light of the kind has a size, which compiles the disk out).
vec3 disk_light_response(Material mat, ShadingPoint at, vec3 position, float radius, vec3 intensity,
                         int count, bool soft, uint sample_index, uint scramble) {
    vec3 sum = vec3(0.0);
    for (int k = 0; k < count; ++k) {
        vec3 q = position;
        if (soft && radius > 0.0)
            q = disk_facing(position, at.position, radius, sobol_2d(sample_index * uint(count) + uint(k), scramble));
        vec3 to_light = q - at.position;
        float dist = length(to_light);
        sum += shadowed_response(mat, at, to_light / dist, dist, intensity / (dist * dist));
    }
    return sum / float(count);
}

vec3 point_light_response(Material mat, ShadingPoint at, PointLight light, uint sample_index, uint scramble) {
    return disk_light_response(mat, at, light.position, light.radius, light.intensity,
                               POINT_SAMPLES(light.radius), SOFT_POINT != 0, sample_index, scramble);
}

// A spot is a point light under a cone whose edge is smoothed over `smooth_width` in cosine.
vec3 spot_light_response(Material mat, ShadingPoint at, SpotLight light, uint sample_index, uint scramble) {
    float cos_axis = dot(normalize(at.position - light.position), light.direction);
    float mask = light.smooth_width > 0.0 ? smoothstep(0.0, 1.0, (cos_axis - light.cos_half_angle) / light.smooth_width)
                                          : float(cos_axis > light.cos_half_angle);
    if (mask <= 0.0) return vec3(0.0);
    return disk_light_response(mat, at, light.position, light.radius, mask * light.intensity,
                               SPOT_SAMPLES(light.radius), SOFT_SPOT != 0, sample_index, scramble);
}

// A sun of angular diameter 2 atan(tan_half_angle): directions sampled over its disk.
vec3 sun_light_response(Material mat, ShadingPoint at, SunLight light, uint sample_index, uint scramble) {
    int count = SUN_SAMPLES(light.tan_half_angle);
    vec3 sum = vec3(0.0);
    for (int k = 0; k < count; ++k) {
        vec3 l = light.to_sun;
        float weight = 1.0;
        if (SOFT_SUN != 0 && light.tan_half_angle > 0.0) {
            vec3 t, b;
            orthonormal_basis(light.to_sun, t, b);
            vec2 d = concentric_disk(sobol_2d(sample_index * uint(count) + uint(k), scramble)) * light.tan_half_angle;
            l = normalize(light.to_sun + d.x * t + d.y * b);
            // Uniform radiance over the disk, as Cycles' sun: the direction's density on the tangent plane
            // is 1 / cos^3 of its angle to the axis, and 1 + tan^2 makes a facing surface's irradiance exact.
            float cos_axis = dot(l, light.to_sun);
            weight = cos_axis * cos_axis * cos_axis * (1.0 + light.tan_half_angle * light.tan_half_angle);
        }
        sum += weight * shadowed_response(mat, at, l, NO_HIT, light.irradiance);
    }
    return sum / float(count);
}

// A one-sided rectangle or disk (an ellipse when its sizes differ) of radiance W/(m^2 sr), emitting
// along `direction`: always sampled.
vec3 area_light_response(Material mat, ShadingPoint at, AreaLight light, uint sample_index, uint scramble) {
    vec3 axis_v = cross(light.direction, light.axis_u);
    vec3 sum = vec3(0.0);
    for (int k = 0; k < u_shadow_samples; ++k) {
        vec2 u = sobol_2d(sample_index * uint(u_shadow_samples) + uint(k), scramble);
        vec2 local = light.disk ? 0.5 * concentric_disk(u) : u - 0.5;
        vec3 q = light.position + local.x * light.size_u * light.axis_u + local.y * light.size_v * axis_v;
        vec3 to_light = q - at.position;
        float dist = length(to_light);
        vec3 l = to_light / dist;
        float cos_light = -dot(light.direction, l);
        if (cos_light <= 0.0) continue;
        sum += shadowed_response(mat, at, l, dist, light.radiance * (light.area * cos_light / (dist * dist)));
    }
    return sum / float(u_shadow_samples);
}

vec3 direct_light(Material mat, ShadingPoint at, uint pixel_seed, uint sample_index, uint path_code) {
    vec3 total = vec3(0.0);
#if N_POINT > 0
    for (int i = 0; i < N_POINT; ++i) {
        select_light(FIRST_POINT + i);
        total += point_light_response(mat, at, load_point_light(i), sample_index,
                                      light_scramble(pixel_seed, path_code, FIRST_POINT + i));
    }
#endif
#if N_SPOT > 0
    for (int i = 0; i < N_SPOT; ++i) {
        select_light(FIRST_SPOT + i);
        total += spot_light_response(mat, at, load_spot_light(i), sample_index,
                                     light_scramble(pixel_seed, path_code, FIRST_SPOT + i));
    }
#endif
#if N_SUN > 0
    for (int i = 0; i < N_SUN; ++i) {
        select_light(FIRST_SUN + i);
        total += sun_light_response(mat, at, load_sun_light(i), sample_index,
                                    light_scramble(pixel_seed, path_code, FIRST_SUN + i));
    }
#endif
#if N_AREA > 0
    for (int i = 0; i < N_AREA; ++i) {
        select_light(FIRST_AREA + i);
        total += area_light_response(mat, at, load_area_light(i), sample_index,
                                     light_scramble(pixel_seed, path_code, FIRST_AREA + i));
    }
#endif
    return total;
}
