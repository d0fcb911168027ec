// The world's light: a uniform radiance from every direction, occluded by the spheres, on the diffuse and
// the glossy lobe (Cycles' direct light of a uniform world). Compiled only where the world lights.
#if HAS_WORLD_LIGHT

uniform vec3 u_world_light;   // radiance, W/(m^2 sr)

// u_shadow_samples directions, cosine-weighted around the normal (Malley: the stratified Sobol' points of
// the world's own scramble on the concentric disk, lifted onto the hemisphere), each a shadow ray to
// infinity. Of density cos/pi, a sample of radiance L stands for irradiance pi L / cos on a surface facing
// it: an unblocked one gives a Lambertian surface exactly kd C L, and the glossy lobe its mean over the
// hemisphere.
vec3 world_light_response(Material mat, ShadingPoint at, uint sample_index, uint scramble) {
#if HAS_SHADOWLESS
    g_light_casts_shadow = true;
#endif
    vec3 t, b;
    orthonormal_basis(at.normal, t, b);
    vec3 sum = vec3(0.0);
    for (int k = 0; k < u_shadow_samples; ++k) {
        vec2 d = concentric_disk(sobol_2d(sample_index * uint(u_shadow_samples) + uint(k), scramble));
        vec3 l = normalize(d.x * t + d.y * b + sqrt(max(1.0 - dot(d, d), 0.0)) * at.normal);
        float cos_l = dot(at.normal, l);
        if (cos_l > 0.0) sum += shadowed_response(mat, at, l, NO_HIT, u_world_light * (PI / cos_l));
    }
    return sum / float(u_shadow_samples);
}

// The lamps' direct light and the world's. The world's samples take the ordinal after the last lamp's.
vec3 lamps_and_world(Material mat, ShadingPoint at, uint pixel_seed, uint sample_index, uint path_code) {
    return direct_light(mat, at, pixel_seed, sample_index, path_code)
           + world_light_response(mat, at, sample_index,
                                  light_scramble(pixel_seed, path_code, N_LIGHTS));
}
// trace.glsl's direct light, from here on, is the lamps' and the world's.
#define direct_light lamps_and_world
#endif
