// Hashing and low-discrepancy sampling, mirrored bit for bit in tracer/sampling.py.

uniform float u_filter_table[FILTER_TABLE_SIZE];  // inverse CDF of the 1D pixel filter, pixels

uint pcg_hash(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

uint hash_pair(uint a, uint b) { return pcg_hash(a ^ pcg_hash(b)); }

uint reverse_bits(uint v) {
    v = ((v >> 1u) & 0x55555555u) | ((v & 0x55555555u) << 1u);
    v = ((v >> 2u) & 0x33333333u) | ((v & 0x33333333u) << 2u);
    v = ((v >> 4u) & 0x0F0F0F0Fu) | ((v & 0x0F0F0F0Fu) << 4u);
    v = ((v >> 8u) & 0x00FF00FFu) | ((v & 0x00FF00FFu) << 8u);
    return (v >> 16u) | (v << 16u);
}

// The second Sobol' dimension without a loop: its generator matrix is Pascal's triangle mod 2 (by
// Lucas' theorem, bit c of the input reaches bit r when c is a subset of r), applied to the reversed
// index as a subset-sum transform in five shift-xor steps. tracer/sampling.py keeps the textbook loop;
// the two agree bit for bit (tested). Loops cost here: llvmpipe caps a shader's loop iterations.
uint sobol_second_dimension(uint index) {
    uint x = reverse_bits(index);
    x ^= (x & 0x55555555u) << 1u;
    x ^= (x & 0x33333333u) << 2u;
    x ^= (x & 0x0F0F0F0Fu) << 4u;
    x ^= (x & 0x00FF00FFu) << 8u;
    x ^= (x & 0x0000FFFFu) << 16u;
    return x;
}

float unit_float(uint bits) { return float(bits >> 8u) * (1.0 / 16777216.0); }

// Point `index` of the 2D Sobol' (0,2)-sequence, randomised by XOR with `scramble` (a digit scramble:
// every power-of-two prefix stays stratified in each elementary interval).
vec2 sobol_2d(uint index, uint scramble) {
    return vec2(unit_float(reverse_bits(index) ^ scramble),
                unit_float(sobol_second_dimension(index) ^ pcg_hash(scramble)));
}

// Shirley-Chiu concentric map from the unit square to the unit disk.
vec2 concentric_disk(vec2 u) {
    vec2 p = 2.0 * u - 1.0;
    if (p.x == 0.0 && p.y == 0.0) return vec2(0.0);
    float r, phi;
    if (abs(p.x) > abs(p.y)) { r = p.x; phi = (PI / 4.0) * (p.y / p.x); }
    else { r = p.y; phi = (PI / 2.0) - (PI / 4.0) * (p.x / p.y); }
    return r * vec2(cos(phi), sin(phi));
}

// Offset from the pixel centre, in pixels, of the filter sample at u: importance sampling the filter,
// so every sample carries the same weight.
float filter_offset(float u) {
    float position = u * float(FILTER_TABLE_SIZE - 1);
    int i = min(int(position), FILTER_TABLE_SIZE - 2);
    return mix(u_filter_table[i], u_filter_table[i + 1], position - float(i));
}

void orthonormal_basis(vec3 n, out vec3 t, out vec3 b) {
    // Duff et al. 2017, branchless and continuous except at n.z = -0 / 0.
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    b = vec3(c, s + n.y * n.y * a, -n.y);
}

uint pixel_seed_of(ivec2 pixel) { return hash_pair(uint(pixel.x), uint(pixel.y)); }

// Each light's samples along each path get their own scramble: paths and lights stay uncorrelated.
uint light_scramble(uint pixel_seed, uint path_code, int light_index) {
    return hash_pair(hash_pair(pixel_seed, path_code + 2u), uint(light_index));
}
