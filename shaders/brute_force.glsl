// Brute force: every ray tests every sphere. The loops take BRUTE_FORCE_UNROLL spheres per iteration
// because llvmpipe stops a shader's loops after 65,535 iterations in all (see trace.glsl,
// loop_limit_reached).
#define BRUTE_FORCE_UNROLL 8
const int BRUTE_FORCE_BLOCKS = N_SPHERES / BRUTE_FORCE_UNROLL;

// Nearest hit of the sphere table in (0, t_max) (origins are offset off surfaces, so no epsilon);
// t_max if none, with hit_index -1.
float nearest_hit(vec3 o, vec3 d, float t_max, out int hit_index) {
    float best = t_max;
    hit_index = -1;
    for (int block = 0; block < BRUTE_FORCE_BLOCKS; ++block) {
        for (int k = 0; k < BRUTE_FORCE_UNROLL; ++k) {  // a constant count: unrolled by the compiler
            int i = block * BRUTE_FORCE_UNROLL + k;
            float t;
            if (hit_in_range(o, d, i, best, t)) { best = t; hit_index = i; }
        }
    }
    for (int i = BRUTE_FORCE_BLOCKS * BRUTE_FORCE_UNROLL; i < N_SPHERES; ++i) {
        float t;
        if (hit_in_range(o, d, i, best, t)) { best = t; hit_index = i; }
    }
    return best;
}

// Shadow rays against the sphere table: any hit in (0, t_max) will do.
bool occluded(vec3 o, vec3 d, float t_max) {
    for (int block = 0; block < BRUTE_FORCE_BLOCKS; ++block) {
        bool blocked = false;
        for (int k = 0; k < BRUTE_FORCE_UNROLL; ++k) {
            float t;
            blocked = blocked || hit_in_range(o, d, block * BRUTE_FORCE_UNROLL + k, t_max, t);
        }
        if (blocked) return true;
    }
    for (int i = BRUTE_FORCE_BLOCKS * BRUTE_FORCE_UNROLL; i < N_SPHERES; ++i) {
        float t;
        if (hit_in_range(o, d, i, t_max, t)) return true;
    }
    return false;
}
