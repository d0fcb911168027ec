// What a ray can hit: the sphere table, through the BVH or brute force, and the large spheres, each
// in its local frame (geometry.glsl, intersect_large_sphere). tracer/program.py (split_spheres) says
// which spheres are large: those far larger than the rest of the scene, at most MAX_LARGE. A scene
// without any (most scenes) compiles none of their code. Hits are numbered: table spheres from 0,
// large sphere k as -2 - k, and -1 for none.

#if N_LARGE > 0
// Whether ray (o, d) meets large sphere k (struct LargeSphere, load_large_sphere: tracer/layouts.py) at
// a t in (0, t_max).
bool large_hit_in_range(vec3 o, vec3 d, int k, float t_max, out float t) {
    LargeSphere sphere = load_large_sphere(k);
#if HAS_VISIBILITY
    if ((sphere.flags & g_ray_visibility) == 0u) return false;
#endif
    float t0, t1;
    if (!intersect_large_sphere(o, d, sphere.anchor, sphere.normal, sphere.radius, t0, t1)) return false;
    t = t0 > 0.0 ? t0 : t1;
    return t > 0.0 && t < t_max;
}
#endif

// The nearest hit in (0, t_max); large spheres first, so that a near ground culls the table's traversal.
float nearest_surface(vec3 o, vec3 d, float t_max, out int id) {
    float best = t_max;
    int large = -1;
#if N_LARGE > 0
    for (int k = 0; k < N_LARGE; ++k) {
        float t;
        if (large_hit_in_range(o, d, k, best, t)) { best = t; large = k; }
    }
#endif
    int table;
    best = nearest_hit(o, d, best, table);
    id = table >= 0 ? table : (large >= 0 ? -2 - large : -1);
    return best;
}

// Shadow rays: every object, transparent or not, blocks the light.
bool light_blocked(vec3 o, vec3 d, float t_max) {
#if N_LARGE > 0
    for (int k = 0; k < N_LARGE; ++k) {
        float t;
        if (large_hit_in_range(o, d, k, t_max, t)) return true;
    }
#endif
    return occluded(o, d, t_max);
}

#if AUX_PASS == 4
uniform isampler2D u_object_index;   // per table sphere, in the table's order

// Surface `id`'s object pass index, for the object_index pass.
float object_index_of(int id) {
#if N_LARGE > 0
    if (id <= -2) return load_large_sphere(-2 - id).object_index;
#endif
    return float(texelFetch(u_object_index, texel(id, SPHERE_TEX_WIDTH), 0).r);
}
#endif

#if HAS_SPHERE_COLORS
// Per-sphere base colours (Spheres.color), each replacing its material's C. The materials loaded after
// surface_at (shaders/trace.glsl: the hit's, the albedo pass's) are all that surface's, so load_material
// stands for surface_material from here on, with trace.glsl as it is without them.
uniform sampler2D u_sphere_colors;   // the large spheres', then the table's in its texel order
vec3 g_surface_color;                // surface_at's

vec3 sphere_color_of(int id) {
    return texelFetch(u_sphere_colors, texel(id >= 0 ? N_LARGE + id : -2 - id, SPHERE_TEX_WIDTH), 0).rgb;
}

Material surface_material(int index) {
    Material mat = load_material(index);
    mat.color = g_surface_color;
    return mat;
}
#define load_material surface_material
#endif

// Where a ray met surface `id` (>= 0 or <= -2) at `hit`: the point moved onto the surface, the
// outward normal, the bound on the point's distance from the surface, the material, and whether camera
// rays that meet it leave the pixel transparent (HAS_HOLDOUT).
struct Surface { vec3 position; vec3 outward; vec3 error_bound; int material; bool holdout; };

Surface surface_at(int id, vec3 hit) {
    Surface s;
#if HAS_SPHERE_COLORS
    g_surface_color = sphere_color_of(id);
#endif
#if N_LARGE > 0
    if (id <= -2) {
        LargeSphere sphere = load_large_sphere(-2 - id);
        s.material = sphere.material;
        s.position = onto_large_sphere(hit, sphere.anchor, sphere.normal, sphere.radius, s.outward);
        s.error_bound = large_sphere_error(s.position, sphere.anchor);
        s.holdout = HAS_HOLDOUT != 0 && (sphere.flags & HOLDOUT_FLAG) != 0u;
        return s;
    }
#endif
    vec4 sphere = sphere_at(id);
    s.outward = normalize(hit - sphere.xyz);
    s.position = sphere.xyz + sphere.w * s.outward;  // re-projected onto the sphere
    s.error_bound = reprojection_error(sphere);
    s.material = sphere_material_at(id);
#if HAS_HOLDOUT
    s.holdout = (sphere_flags_at(id) & HOLDOUT_FLAG) != 0u;
#else
    s.holdout = false;
#endif
    return s;
}
