// Brute force: every ray tests every sphere, in blocks of BRUTE_FORCE_BLOCK written out in straight-line
// code (tracer/program.py, brute_force_steps): EACH_BLOCK_SPHERE(STEP) is STEP(0) ... STEP(7), and
// EACH_REMAINING_SPHERE(STEP) names the spheres after the blocks one by one. llvmpipe runs a loop of
// one test an iteration far slower (the Whitted scene's shadow rays: 2.7x), and every iteration spends
// one of the 65,535 llvmpipe allows a shader (see trace.glsl, loop_limit_reached).

#if BRUTE_FORCE_BLOCKS == 0 && N_SPHERES > 0
// Fewer spheres than a block: the tests read them by constant indices from a uniform copy of the
// table, which llvmpipe loads once for all lanes (an image load gathers lane by lane; measured: 5% of
// the Whitted frame). The image stays for surface_at.
uniform vec4 u_sphere_table[N_SPHERES];
#define TABLE_SPHERE(i) u_sphere_table[i]
#else
#define TABLE_SPHERE(i) sphere_at(i)
#endif

// Nearest hit of the sphere table in (0, t_max) (origins are offset off surfaces, so no epsilon);
// t_max if none, with hit_index -1.
float nearest_hit(vec3 o, vec3 d, float t_max, out int hit_index) {
    float best = t_max;
    hit_index = -1;
    float t;
#define NEAREST_TEST(i) \
    if (sphere_hit_in_range(o, d, base + (i), TABLE_SPHERE(base + (i)), best, t)) { best = t; hit_index = base + (i); }
    for (int block = 0; block < BRUTE_FORCE_BLOCKS; ++block) {
        int base = block * BRUTE_FORCE_BLOCK;
        EACH_BLOCK_SPHERE(NEAREST_TEST)
    }
    const int base = 0;
    EACH_REMAINING_SPHERE(NEAREST_TEST)
#undef NEAREST_TEST
    return best;
}

// Shadow rays against the sphere table: any hit in (0, t_max) will do. Every test runs (a return
// after one would be a loop's early exit, no saving where lanes run together).
bool occluded(vec3 o, vec3 d, float t_max) {
    bool blocked = false;
    float t;
#define SHADOW_TEST(i) blocked = sphere_hit_in_range(o, d, base + (i), TABLE_SPHERE(base + (i)), t_max, t) || blocked;
    for (int block = 0; block < BRUTE_FORCE_BLOCKS; ++block) {
        int base = block * BRUTE_FORCE_BLOCK;
        EACH_BLOCK_SPHERE(SHADOW_TEST)
        if (blocked) return true;
    }
    const int base = 0;
    EACH_REMAINING_SPHERE(SHADOW_TEST)
#undef SHADOW_TEST
    return blocked;
}
