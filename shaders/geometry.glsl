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

// Error-bounded ray origin (after pbrt-v4): the re-projected hit point is within REPROJECTION_ERROR
// of the sphere, scaled by the magnitudes involved; move past that bound along the normal, then one
// more ULP away in each component.
vec3 offset_origin(vec3 p, vec3 n, vec4 sphere) {
    vec3 error_bound = (abs(sphere.xyz) + sphere.w) * REPROJECTION_ERROR;
    vec3 moved = p + dot(abs(n), error_bound) * n;
    ivec3 bits = floatBitsToInt(moved);
    ivec3 away = ivec3(sign(n) * sign(moved));  // +1 where moving along n grows |moved|
    return intBitsToFloat(bits + away);
}
