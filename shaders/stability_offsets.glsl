// Stability benchmark for shadow-ray origins (tests/bench/stability.py). Assembled as
// "#version 430" + geometry.glsl + this file, so "error_bounded" is exactly the tracer's offset_origin.
// Per sample: a camera ray and a sun direction; the scene's spheres are uniforms. The camera ray finds
// its nearest hit and shading normal as the tracer does (trace.glsl: the tracer's intersect_sphere,
// normal from the unprojected point); then each method places the shadow ray's origin (and its t_min) and the shadow
// ray is tested against every sphere, the one it starts on ("self") apart from the others.
// Transmitted rays too: each method also places the origin of the refracted ray (IOR 1.5) inside the
// sphere, which must find the sphere's far side, not its own entry point.
// Output per sample and method, two vec4: (hit sphere, n.l > 0, blocked by self, blocked by another)
// and (t of the refracted ray's hit on its own sphere, -1 for none, 0, 0, 0); the host poisons the
// buffer with NaN first.

layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Samples { vec4 samples[]; };   // 3 vec4 per sample
layout(std430, binding = 1) writeonly buffer Results { vec4 results[]; };  // 2 N_METHODS vec4 per sample
uniform int u_count;
uniform vec4 u_spheres[N_SCENE_SPHERES];
uniform float u_control_offset;  // method 5, a control for the counting: a fixed push along n

const int N_METHODS = 6;  // the order of OFFSET_METHODS + [CONTROL_METHOD] in tests/bench/stability.py
const float FIXED_EPSILON = 1e-4;      // the seed-style constant t_min, in scene units
const float RELATIVE_EPSILON = 5e-4;   // pbrt-v2's sphere: t_min = 5e-4 * t_hit of the incoming ray

// Ray Tracing Gems ch. 6 (Waechter & Binder), "A fast and robust method for avoiding
// self-intersection": move each component 256 ULPs along the normal, or 1/65536 near the origin.
vec3 offset_ray_ulp(vec3 p, vec3 n) {
    ivec3 of_i = ivec3(256.0 * n);
    ivec3 bits = floatBitsToInt(p);
    vec3 p_i = intBitsToFloat(ivec3(bits.x + (p.x < 0.0 ? -of_i.x : of_i.x),
                                    bits.y + (p.y < 0.0 ? -of_i.y : of_i.y),
                                    bits.z + (p.z < 0.0 ? -of_i.z : of_i.z)));
    vec3 near_origin = p + (1.0 / 65536.0) * n;
    return vec3(abs(p.x) < 1.0 / 32.0 ? near_origin.x : p_i.x,
                abs(p.y) < 1.0 / 32.0 ? near_origin.y : p_i.y,
                abs(p.z) < 1.0 / 32.0 ? near_origin.z : p_i.z);
}

// The tracer's nearest-hit rule on one sphere: the first root beyond t_min, or -1.
float first_hit(vec3 o, vec3 d, vec4 sphere, float t_min) {
    float t0, t1;
    if (!intersect_sphere(o, d, sphere, t0, t1)) return -1.0;
    return t0 > t_min ? t0 : (t1 > t_min ? t1 : -1.0);
}

// Shadow ray toward the sun (no t_max): blocked if a root lies beyond t_min.
bool blocks(vec3 o, vec3 l, vec4 sphere, float t_min) {
    float t0, t1;
    if (!intersect_sphere(o, l, sphere, t0, t1)) return false;
    return t0 > t_min || t1 > t_min;
}

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= u_count) return;
    vec3 o = samples[3 * i].xyz;
    vec3 d = samples[3 * i + 1].xyz;
    vec3 l = samples[3 * i + 2].xyz;
    float t = 3.0e38;
    int id = -1;
    for (int k = 0; k < N_SCENE_SPHERES; ++k) {
        float t0, t1;
        if (!intersect_sphere(o, d, u_spheres[k], t0, t1)) continue;
        float tk = t0 > 0.0 ? t0 : t1;
        if (tk > 0.0 && tk < t) { t = tk; id = k; }
    }
    if (id < 0) {
        for (int m = 0; m < 2 * N_METHODS; ++m) results[2 * N_METHODS * i + m] = vec4(-1.0, 0.0, 0.0, 0.0);
        return;
    }
    vec4 sphere = u_spheres[id];
    vec3 unprojected = o + t * d;
    vec3 n = normalize(unprojected - sphere.xyz);
    vec3 projected = sphere.xyz + sphere.w * n;
    bool lit_side = dot(n, l) > 0.0;  // the tracer's gate before it casts a shadow ray
    vec3 refracted = normalize(refract(d, n, 1.0 / 1.5));
    for (int m = 0; m < N_METHODS; ++m) {
        vec3 origin, inside;
        float t_min = 0.0;
        if (m == 0) { origin = inside = unprojected; t_min = FIXED_EPSILON; }
        else if (m == 1) { origin = inside = unprojected; t_min = RELATIVE_EPSILON * t; }
        else if (m == 2) origin = inside = projected;
        else if (m == 3) { origin = offset_ray_ulp(projected, n); inside = offset_ray_ulp(projected, -n); }
        else if (m == 4) {
            origin = offset_origin(projected, n, reprojection_error(sphere));
            inside = offset_origin(projected, -n, reprojection_error(sphere));
        }
        else { origin = projected + u_control_offset * n; inside = projected - u_control_offset * n; }
        bool self_blocked = false, other_blocked = false;
        for (int k = 0; k < N_SCENE_SPHERES; ++k) {
            bool b = blocks(origin, l, u_spheres[k], t_min);
            if (k == id) self_blocked = b; else other_blocked = other_blocked || b;
        }
        results[2 * N_METHODS * i + m] = vec4(float(id), lit_side ? 1.0 : 0.0, self_blocked ? 1.0 : 0.0,
                                              other_blocked ? 1.0 : 0.0);
        results[2 * N_METHODS * i + N_METHODS + m] = vec4(first_hit(inside, refracted, sphere, t_min), 0.0, 0.0, 0.0);
    }
}
