// Fresnel terms of materials (struct Material and load_material: tracer/layouts.py, MATERIAL).

// Exact unpolarised Fresnel reflectance; eta = n_transmitted / n_incident. 1 under total reflection.
float fresnel_dielectric(float cos_i, float eta) {
    float c = abs(cos_i);
    float g2 = eta * eta - 1.0 + c * c;
    if (g2 <= 0.0) return 1.0;
    float g = sqrt(g2);
    float a = (g - c) / (g + c);
    float b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    return 0.5 * a * a * (1.0 + b * b);
}

vec3 fresnel_schlick(vec3 f0, float cos_i) {
    float m = clamp(1.0 - cos_i, 0.0, 1.0);
    float m2 = m * m;
    return f0 + (1.0 - f0) * (m2 * m2 * m);
}

// Colour-tinted reflectance Fr for mirror reflection and the specular lobe.
vec3 reflectance(Material mat, float cos_i, float eta) {
    if (mat.fresnel_kind == FRESNEL_DIELECTRIC) return fresnel_dielectric(cos_i, eta) * mat.specular_color;
    if (mat.fresnel_kind == FRESNEL_CONDUCTOR) return fresnel_schlick(mat.specular_color, cos_i);
    return mat.specular_color;
}

// Scalar Fr that splits energy between reflection and transmission (kt * It * (1 - Fr)).
float transmission_split(Material mat, float cos_i, float eta) {
    if (mat.fresnel_kind == FRESNEL_DIELECTRIC) return fresnel_dielectric(cos_i, eta);
    if (mat.fresnel_kind == FRESNEL_CONDUCTOR) {
        vec3 f = fresnel_schlick(mat.specular_color, cos_i);
        return max(f.r, max(f.g, f.b));
    }
    return 0.0;
}

// Directional albedo of a dielectric GGX specular layer (what it reflects of uniform light from all
// directions, seen from cos_v): Karis' analytic fit to the split-sum table (Schlick Fresnel with F0 from
// the IOR, after Lazarov 2013). Blender's Principled BSDF gives its diffuse base 1 - this albedo, not
// 1 - F(cos_v): under a rough layer far less is taken from the base at grazing angles.
float specular_albedo(float cos_v, float roughness, float ior) {
    float f0 = (ior - 1.0) / (ior + 1.0);
    f0 *= f0;
    vec4 r = roughness * vec4(-1.0, -0.0275, -0.572, 0.022) + vec4(1.0, 0.0425, 1.04, -0.04);
    float a004 = min(r.x * r.x, exp2(-9.28 * cos_v)) * r.x + r.y;
    vec2 ab = vec2(-1.04, 1.04) * a004 + r.zw;
    return clamp(f0 * ab.x + ab.y, 0.0, 1.0);
}
