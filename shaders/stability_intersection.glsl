// Stability benchmark for ray-sphere intersection (tests/bench/stability.py). Assembled as
// "#version 430" + geometry.glsl + this file, so the "tracer" method is exactly the tracer's
// intersect_sphere; the seed's geometric method and the textbook quadratic are defined here beside it.
// Per query: origin, direction (float32, unit), sphere (centre, radius). Per query and method the
// output is (hit, t_near, t_far, 0); the host poisons the buffer with NaN first, so a query the shader
// skipped cannot pass for a result.

layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Queries { vec4 queries[]; };   // 3 vec4 per query
layout(std430, binding = 1) writeonly buffer Results { vec4 results[]; };  // N_METHODS vec4 per query
uniform int u_count;

const int N_METHODS = 3;  // 0 geometric, 1 quadratic, 2 tracer (the order of INTERSECTION_METHODS)

// The seed's geometric method: t0 = (c - p0, l), d^2 = |c - p0|^2 - t0^2, then t0 -/+ sqrt(r^2 - d^2).
// d^2 is a difference of two numbers of size |c - p0|^2: it cancels when the sphere is far away.
bool intersect_geometric(vec3 o, vec3 d, vec4 sphere, out float t_near, out float t_far) {
    vec3 to_center = sphere.xyz - o;
    float t0 = dot(to_center, d);
    float d2 = dot(to_center, to_center) - t0 * t0;
    float r2 = sphere.w * sphere.w;
    t_near = t_far = 0.0;
    if (d2 > r2) return false;
    float half_chord = sqrt(r2 - d2);
    t_near = t0 - half_chord;
    t_far = t0 + half_chord;
    return true;
}

// The textbook quadratic a t^2 + b t + c = 0 with b = 2 (f, d), discriminant b^2 - 4ac and roots
// (-b -/+ sqrt(disc)) / 2a: the discriminant cancels like d^2 above, and the near root cancels too
// when the origin is close to the sphere.
bool intersect_quadratic(vec3 o, vec3 d, vec4 sphere, out float t_near, out float t_far) {
    vec3 f = o - sphere.xyz;
    float a = dot(d, d);
    float b = 2.0 * dot(f, d);
    float c = dot(f, f) - sphere.w * sphere.w;
    float disc = b * b - 4.0 * a * c;
    t_near = t_far = 0.0;
    if (disc < 0.0) return false;
    float root = sqrt(disc);
    t_near = (-b - root) / (2.0 * a);
    t_far = (-b + root) / (2.0 * a);
    return true;
}

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= u_count) return;
    vec3 o = queries[3 * i].xyz;
    vec3 d = queries[3 * i + 1].xyz;
    vec4 sphere = queries[3 * i + 2];
    float t0, t1;
    bool hit = intersect_geometric(o, d, sphere, t0, t1);
    results[N_METHODS * i] = vec4(hit ? 1.0 : 0.0, t0, t1, 0.0);
    hit = intersect_quadratic(o, d, sphere, t0, t1);
    results[N_METHODS * i + 1] = vec4(hit ? 1.0 : 0.0, t0, t1, 0.0);
    t0 = t1 = 0.0;
    hit = intersect_sphere(o, d, sphere, t0, t1);
    results[N_METHODS * i + 2] = vec4(hit ? 1.0 : 0.0, hit ? t0 : 0.0, hit ? t1 : 0.0, 0.0);
}
