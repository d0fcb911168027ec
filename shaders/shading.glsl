// The seed's per-light terms for one light sample, and the shadow ray that gates them. The GGX pieces
// are named as in pbrt-v4 and in tracer/reference.py.

const float SINGULAR_ALPHA2 = 2e-10;  // Cycles' BSDF_ROUGHNESS_SQ_THRESH (alpha_x * alpha_y)

// Where direct light is gathered: a point offset off the surface, the normal facing the incoming ray,
// and the direction back along that ray.
struct ShadingPoint { vec3 position; vec3 normal; vec3 view; };

// A lobe Cycles treats as a delta (alpha_x * alpha_y <= 2e-10, roughness <= 0.00376): it evaluates no
// highlight for it at all (bsdf_microfacet_eval_flag), so a point light never shows in it; evaluated
// here, alpha's clamp would put the delta peak into one pixel at ~1e5 times the lobe's mean.
bool is_singular(float roughness) {
    return roughness * roughness * roughness * roughness <= SINGULAR_ALPHA2;
}

// Trowbridge-Reitz (GGX) distribution of normals at cos(n, h), alpha squared a2.
float ggx_d(float cos_h, float a2) {
    float denom = cos_h * cos_h * (a2 - 1.0) + 1.0;
    return a2 / (PI * denom * denom);
}

// Smith's masking of one direction at cos(n, w), separable: G = G1(l) G1(v).
float smith_g1(float cos_w, float a2) {
    return 2.0 * cos_w / (cos_w + sqrt(a2 + (1.0 - a2) * cos_w * cos_w));
}

// Ii is the sample's irradiance on a surface facing it, divided by pi, so that kd * C * Ii * cos is
// the radiance of a Lambertian surface of albedo kd * C.
vec3 light_response(Material mat, vec3 n, vec3 v, vec3 l, vec3 irradiance_perp) {
    float cos_l = dot(n, l);
    vec3 ii = irradiance_perp / PI;
    vec3 diffuse = mat.kd * mat.color * ii * cos_l;
#if SPECULAR_MODEL == SPECULAR_PHONG
    vec3 r = reflect(-l, n);
    vec3 specular = mat.ks * mat.specular_color * ii * pow(max(dot(r, v), 0.0), mat.shininess);
#elif SPECULAR_MODEL == SPECULAR_GGX
    // The diffuse keeps what the specular layer's Fresnel leaves (view direction), as Blender's
    // Principled BSDF layers them.
    float cos_v = max(dot(n, v), 1e-6);
    if (mat.fresnel_kind == FRESNEL_DIELECTRIC) diffuse *= 1.0 - mat.ks * specular_albedo(cos_v, mat.roughness, mat.ior);
    if (is_singular(mat.roughness)) return diffuse;
    vec3 h = normalize(l + v);
    float alpha = max(mat.roughness * mat.roughness, 1e-3);
    float a2 = alpha * alpha;
    float distribution = ggx_d(max(dot(n, h), 0.0), a2);
    float g_l = smith_g1(cos_l, a2), g_v = smith_g1(cos_v, a2);
    vec3 f = reflectance(mat, dot(h, v), mat.ior);
    vec3 specular = mat.ks * irradiance_perp * f * (distribution * g_l * g_v / (4.0 * cos_v));
#else
    vec3 specular = vec3(0.0);
#endif
    return diffuse + specular;
}

#if HAS_SHADOWLESS
bool g_light_casts_shadow;   // of the light being sampled: set by lights.glsl's select_light
#endif

// One shadow ray toward a light sample in direction l at distance dist (none for a light that casts
// no shadow); the response if it is visible.
vec3 shadowed_response(Material mat, ShadingPoint at, vec3 l, float dist, vec3 irradiance_perp) {
    if (dot(at.normal, l) <= 0.0) return vec3(0.0);
#if HAS_SHADOWLESS
    if (g_light_casts_shadow) {
#endif
    g_rays += 1u;
#if HAS_VISIBILITY
    g_ray_visibility = VISIBLE_SHADOW;
#endif
    if (light_blocked(at.position, l, dist)) return vec3(0.0);
#if HAS_SHADOWLESS
    }
#endif
    return light_response(mat, at.normal, at.view, l, irradiance_perp);
}
