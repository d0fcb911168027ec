// Ray-sphere geometry in float32, included before the tracer's other parts (and by the stability
// benchmarks' test shaders, so they measure exactly what the tracer runs).

// Float32's unit roundoff, 2^-24; pbrt's gamma(n) = n u / (1 - n u) bounds n roundings.
const float UNIT_ROUNDOFF = 5.9604645e-8;
// Bound on the error of a re-projected hit point, relative to |centre| + radius: 8u exceeds gamma(7).
const float REPROJECTION_ERROR = 8.0 * UNIT_ROUNDOFF;

// Ray (o, unit d) against a sphere, in the robust form (Hearn & Baker; Ray Tracing Gems ch. 7):
// the discriminant from the perpendicular distance, and the stable quadratic roots c/q and q.
bool intersect_sphere(vec3 o, vec3 d, vec4 sphere, out float t_near, out float t_far) {
    vec3 f = o - sphere.xyz;
    float b = dot(f, d);
    vec3 perpendicular = f - b * d;
    float r2 = sphere.w * sphere.w;
    float discriminant = r2 - dot(perpendicular, perpendicular);
    if (discriminant < 0.0) return false;
    float c = dot(f, f) - r2;
    float q = -b - (b >= 0.0 ? 1.0 : -1.0) * sqrt(discriminant);
    float t0 = q != 0.0 ? c / q : 0.0;
    t_near = min(t0, q);
    t_far = max(t0, q);
    return true;
}

// A sphere far larger than the scene (a ground of radius 1e7 under objects of size 1) in a local
// frame: `anchor` is a point on it near the scene, `normal` the outward normal there (both from
// float64 on the CPU, tracer/program.py). With g = o - anchor, the centre's offset f = g + r n is never
// formed, where it would round to ulp(r): (f, d) = (g, d) + r (n, d), and |f|^2 - r^2 = |g|^2 + 2r (g, n)
// comes from numbers of the scene's size. The near root c/q then keeps the scene's precision.
bool intersect_large_sphere(vec3 o, vec3 d, vec3 anchor, vec3 normal, float radius, out float t_near,
                            out float t_far) {
    vec3 g = o - anchor;
    float b = dot(g, d) + radius * dot(normal, d);
    float c = dot(g, g) + 2.0 * radius * dot(g, normal);
    float discriminant = b * b - c;
    if (discriminant < 0.0) return false;
    float q = -b - (b >= 0.0 ? 1.0 : -1.0) * sqrt(discriminant);
    float t0 = q != 0.0 ? c / q : 0.0;
    t_near = min(t0, q);
    t_far = max(t0, q);
    return true;
}

// A point p near that sphere moved onto it along the outward normal: its height above the sphere is
// |f| - r = (|g|^2 + 2r (g, n)) / (|f| + r), again from the scene's numbers. The result is within
// REPROJECTION_ERROR of the sphere relative to |p| + |anchor| + |g| (large_sphere_error).
vec3 onto_large_sphere(vec3 p, vec3 anchor, vec3 normal, float radius, out vec3 outward) {
    vec3 g = p - anchor;
    vec3 f = g + radius * normal;
    outward = normalize(f);
    float height = (dot(g, g) + 2.0 * radius * dot(g, normal)) / (length(f) + radius);
    return p - height * outward;
}

vec3 large_sphere_error(vec3 p, vec3 anchor) {
    return (abs(p) + abs(anchor) + length(p - anchor)) * REPROJECTION_ERROR;
}

// How far from a sphere (centre, radius) its re-projected point c + r n may lie: REPROJECTION_ERROR
// relative to |centre| + radius, per axis.
vec3 reprojection_error(vec4 sphere) { return (abs(sphere.xyz) + sphere.w) * REPROJECTION_ERROR; }

// Error-bounded ray origin (after pbrt-v4): a point within error_bound of its surface moves past that
// bound along the normal, then one more ULP away in each component.
vec3 offset_origin(vec3 p, vec3 n, vec3 error_bound) {
    vec3 moved = p + dot(abs(n), error_bound) * n;
    ivec3 bits = floatBitsToInt(moved);
    ivec3 away = ivec3(sign(n) * sign(moved));  // +1 where moving along n grows |moved|
    return intBitsToFloat(bits + away);
}
