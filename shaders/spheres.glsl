// The scene's spheres: their texels and the range test both traversals (bvh.glsl, brute_force.glsl)
// share.

uniform isampler2D u_sphere_material;

// Per sphere: centre.xyz, radius.
SCENE_TEXELS(sphere_at, u_spheres, u_sphere_image, SPHERE_IMAGE_UNIT, SPHERE_TEX_WIDTH)

// A sphere's material index; with HAS_SPHERE_FLAGS its flags (VISIBLE_* and HOLDOUT_FLAG bits) sit
// above MATERIAL_BITS in the same texel.
#if IMAGE_LOADS
layout(r32i, binding = SPHERE_MATERIAL_IMAGE_UNIT) uniform readonly iimage2D u_sphere_material_image;
int sphere_material_word(int i) { return imageLoad(u_sphere_material_image, texel(i, SPHERE_TEX_WIDTH)).r; }
#else
int sphere_material_word(int i) { return texelFetch(u_sphere_material, texel(i, SPHERE_TEX_WIDTH), 0).r; }
#endif
#if HAS_SPHERE_FLAGS
int sphere_material_at(int i) { return sphere_material_word(i) & ((1 << MATERIAL_BITS) - 1); }
uint sphere_flags_at(int i) { return uint(sphere_material_word(i)) >> MATERIAL_BITS; }
#else
int sphere_material_at(int i) { return sphere_material_word(i); }
#endif

#if HAS_VISIBILITY
// The VISIBLE_* bit of the ray being traced (camera, reflection, transmission or shadow): spheres
// without it are passed through, as Blender's Ray Visibility makes Cycles pass them.
uint g_ray_visibility;
#endif

// Whether ray (o, d) meets sphere i, whose texel is `sphere`, at a t in (0, t_max): origins are offset
// off surfaces, so no epsilon.
bool sphere_hit_in_range(vec3 o, vec3 d, int i, vec4 sphere, float t_max, out float t) {
#if HAS_VISIBILITY
    if ((sphere_flags_at(i) & g_ray_visibility) == 0u) return false;
#endif
    float t0, t1;
    if (!intersect_sphere(o, d, sphere, t0, t1)) return false;
    t = t0 > 0.0 ? t0 : t1;
    return t > 0.0 && t < t_max;
}

bool hit_in_range(vec3 o, vec3 d, int i, float t_max, out float t) {
    return sphere_hit_in_range(o, d, i, sphere_at(i), t_max, t);
}
