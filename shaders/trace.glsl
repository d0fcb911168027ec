// Whitted ray tracing over spheres, shared by the compute and the fragment entry points.
// The host prepends "#version", then #defines describing what the scene uses (see tracer/program.py);
// code for features a scene lacks is compiled out.

uniform isampler2D u_sphere_material;
uniform sampler2D u_materials;    // MATERIAL_TEXELS texels per material
uniform sampler2D u_lights;       // per light type, see tracer/program.py

uniform ivec2 u_image_size;       // full frame, pixels
uniform ivec2 u_region_origin;    // top-left of the rendered region in the frame
uniform int u_spp;                // samples in this pass, numbered from u_first_sample
uniform int u_first_sample;
uniform bool u_refine_only;       // second pass of adaptive sampling: only pixels marked in the mask
uniform usampler2D u_refine_mask; // region-sized, non-zero where neighbouring pixels differed
uniform int u_shadow_samples;
uniform float u_min_contribution;
uniform vec3 u_background;
uniform vec3 u_ambient;
uniform vec3 u_cam_position;
uniform vec3 u_cam_right;
uniform vec3 u_cam_up;
uniform vec3 u_cam_forward;
uniform vec2 u_cam_half_extent;   // image-plane half size at distance 1 (or world units if ortho)
uniform vec2 u_cam_shift;         // image-plane offset, same units
uniform float u_aperture_radius;
uniform float u_focus_distance;
uniform float u_filter_table[FILTER_TABLE_SIZE];  // inverse CDF of the 1D pixel filter, pixels
uniform int u_sentinel_iterations;  // 2; a uniform so that the compiler cannot unroll the sentinel loop

const float PI = 3.14159265358979;
const float NO_HIT = 3.0e38;
const float SINGULAR_ALPHA2 = 2e-10;  // Cycles' BSDF_ROUGHNESS_SQ_THRESH (alpha_x * alpha_y)

// ---- hashing and low-discrepancy sampling (mirrored bit for bit in tracer/sampling.py) ----------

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

// ---- geometry -----------------------------------------------------------------------------------

ivec2 texel(int index, int width) { return ivec2(index % width, index / width); }

// Per sphere: centre.xyz, radius. The compute path reads spheres and BVH nodes with image loads:
// llvmpipe gathers them across a SIMD vector, where it loads a storage buffer one lane and one
// component at a time behind a bounds-check branch each (17% of a sphereflake frame, measured).
// GL 3.3 (the fragment path) has only texel fetches.
#if IMAGE_LOADS
layout(rgba32f, binding = 2) uniform readonly image2D u_sphere_image;
vec4 sphere_at(int i) { return imageLoad(u_sphere_image, texel(i, SPHERE_TEX_WIDTH)); }
#else
uniform sampler2D u_spheres;
vec4 sphere_at(int i) { return texelFetch(u_spheres, texel(i, SPHERE_TEX_WIDTH), 0); }
#endif

bool hit_in_range(vec3 o, vec3 d, int i, float t_max, out float t) {
    float t0, t1;
    if (!intersect_sphere(o, d, sphere_at(i), t0, t1)) return false;
    t = t0 > 0.0 ? t0 : t1;
    return t > 0.0 && t < t_max;
}

#if ACCEL_BVH
// Four texels per node of the 4-wide tree: its children's boxes on an 8-bit grid; see tracer/bvh.py.
#if IMAGE_LOADS
layout(rgba32ui, binding = 3) uniform readonly uimage2D u_bvh_image;
uvec4 bvh_texel(ivec2 at) { return imageLoad(u_bvh_image, at); }
#else
uniform usampler2D u_bvh;
uvec4 bvh_texel(ivec2 at) { return texelFetch(u_bvh, at, 0); }
#endif
const int BVH_COUNT_BITS = 5;
const uint BVH_EMPTY_ITEM = 0u;

int item_link(uint item) { return int(item >> BVH_COUNT_BITS); }
int item_count(uint item) { return int(item & ((1u << BVH_COUNT_BITS) - 1u)); }

// |1/d| <= 1e20, so (min - o) / d stays finite for the scene's coordinates (at most 1e15, see
// tracer/scene.py) and visit_record's products have no infinities and no NaN from 0 * inf.
vec3 safe_inverse(vec3 d) {
    vec3 tiny = vec3(1e-20);
    return 1.0 / mix(d, sign(d + 1e-38) * tiny, lessThan(abs(d), tiny));
}

// All ones on the axes a ray travels down (1/d < 0), zero elsewhere: visit_record's plane selector.
uvec3 negative_axes(vec3 inv_d) { return uvec3(lessThan(inv_d, vec3(0.0))) * 0xFFFFFFFFu; }

// Widening of both ends of every slab, relative to the size of the terms that make its distance.
const float SLAB_SLACK = 1.0 / 1048576.0;

// Entry distances into a record's four child boxes (NO_HIT: missed before t_max, or no child), and
// the children's items. Child k's planes are byte k of each plane word. A plane at grid index q lies
// at t = q * (step / d) + (min - o) / d along the ray: one multiply-add per plane, with the planes the
// ray meets first on each axis picked once per visit by the direction's signs (pbrt's dirIsNeg), so
// no min/max per slab. Rounding: a computed distance is within gamma(5) * (|offset| + 255 |scale|) of
// the exact one (Higham's bounds: at most four roundings in either term and one in the sum), and both
// ends are widened by 2^-20 of that (> 3 gamma(5)), so no box a ray meets is missed; tracer/bvh.py
// guarantees the exact planes, not their float32 roundings, enclose the spheres. A record's four
// texels share a row (the width is a multiple of 4), so its texel address is computed once.
void visit_record(int record, vec3 o, vec3 inv_d, uvec3 negative, float t_max, out vec4 t, out uvec4 items) {
    ivec2 at = ivec2((record * 4) % BVH_TEX_WIDTH, record / (BVH_TEX_WIDTH / 4));
    uvec4 frame = bvh_texel(at), a = bvh_texel(at + ivec2(1, 0)), b = bvh_texel(at + ivec2(2, 0));
    items = uvec4(b.zw, bvh_texel(at + ivec2(3, 0)).xy);
    vec3 origin = uintBitsToFloat(frame.xyz);
    vec3 step = uintBitsToFloat((uvec3(frame.w, frame.w >> 8, frame.w >> 16) & 255u) << 23);
    uvec3 lo_planes = a.xyz, hi_planes = uvec3(a.w, b.xy);
    uvec3 near_planes = lo_planes ^ ((lo_planes ^ hi_planes) & negative);
    uvec3 far_planes = near_planes ^ lo_planes ^ hi_planes;
    vec3 scale = step * inv_d;            // exact: the step is a power of two
    vec3 offset = (origin - o) * inv_d;
    vec3 slack = (abs(offset) + 255.0 * abs(scale)) * SLAB_SLACK;
    vec3 near_offset = offset - slack, far_offset = offset + slack;
    for (int k = 0; k < 4; ++k) {
        uint shift = uint(8 * k);
        vec3 t_near = vec3((near_planes >> shift) & 255u) * scale + near_offset;
        vec3 t_far = vec3((far_planes >> shift) & 255u) * scale + far_offset;
        float t_enter = max(max(t_near.x, t_near.y), max(t_near.z, 0.0));
        float t_exit = min(min(t_far.x, t_far.y), t_far.z);
        t[k] = items[k] == BVH_EMPTY_ITEM || t_enter > t_exit || t_enter >= t_max ? NO_HIT : t_enter;
    }
}

// Compare-exchange of children i and j by entry distance: branch-free selects.
void order_pair(inout vec4 t, inout uvec4 items, int i, int j) {
    bool swap = t[j] < t[i];
    float t_i = t[i];
    uint item_i = items[i];
    t[i] = swap ? t[j] : t_i;
    items[i] = swap ? items[j] : item_i;
    t[j] = swap ? t_i : t[j];
    items[j] = swap ? item_i : items[j];
}

// Nearest hit through the BVH, in the "while-while" form (Aila & Laine 2009): descend through
// records until this ray holds a leaf, then test the leaf's spheres. On SIMD hardware that runs
// neighbouring rays in lock-step (llvmpipe, GPUs) the rays then test leaves together instead of each
// leaf test stalling the others. A visit sorts the four children by entry distance (a five-exchange
// network), takes the nearest and stacks the others with their entry distances, each skipped when
// popped if a closer hit has been found by then. A push writes the slot above the top whatever
// happens and claims it only for a hit: stores without branches around them. A path keeps at most
// one pending child per binary level (tracer/bvh.py), so the stack cannot overflow.
float nearest_hit(vec3 o, vec3 d, out int hit_index) {
    vec3 inv_d = safe_inverse(d);
    uvec3 negative = negative_axes(inv_d);
    float best = NO_HIT;
    hit_index = -1;
    uint stack_item[BVH_STACK_SIZE];   // a record or a leaf: an item word, see tracer/bvh.py
    float stack_entry[BVH_STACK_SIZE];
    int top = -1;
    uint item = 0u;     // the item in hand: record 0 (the root) to start with
    bool holding = true;
    while (holding) {
        while (holding && item_count(item) == 0) {  // descend to a leaf
            vec4 t;
            uvec4 items;
            visit_record(item_link(item), o, inv_d, negative, best, t, items);
            order_pair(t, items, 0, 1); order_pair(t, items, 2, 3);
            order_pair(t, items, 0, 2); order_pair(t, items, 1, 3);
            order_pair(t, items, 1, 2);
            for (int k = 3; k >= 1; --k) {  // push the others, farthest first: see below
                stack_item[top + 1] = items[k];
                stack_entry[top + 1] = t[k];
                top += t[k] < NO_HIT ? 1 : 0;
            }
            holding = t[0] < NO_HIT;
            item = items[0];
            while (!holding && top >= 0) {
                holding = stack_entry[top] < best;
                item = stack_item[top];
                --top;
            }
        }
        if (!holding) break;
        int first = item_link(item);
        for (int i = first; i < first + item_count(item); ++i) {
            float t;
            if (hit_in_range(o, d, i, best, t)) {
                best = t;
                hit_index = i;
            }
        }
        holding = false;
        while (!holding && top >= 0) {
            holding = stack_entry[top] < best;
            item = stack_item[top];
            --top;
        }
    }
    return best;
}

// Shadow rays: any hit below t_max will do, so the stack needs no entry distances (nothing found can
// cull a waiting box) and the first hit ends the search. The nearest child still goes first (three
// exchanges find it): blockers near the shaded point (its neighbours) are found sooner. Traversal is
// "speculative" (Aila & Laine 2009): a ray that reaches a leaf puts it aside and keeps descending until
// every lane of its SIMD vector holds one (a vote where the GL has ARB_shader_group_vote, else until
// it reaches a second leaf), so that more lanes test spheres together (3-6% less CPU on sphereflake;
// for nearest hits, where a leaf put aside culls nothing meanwhile, it gained nothing).
bool occluded(vec3 o, vec3 d, float t_max) {
    vec3 inv_d = safe_inverse(d);
    uvec3 negative = negative_axes(inv_d);
    uint stack_item[BVH_STACK_SIZE];
    int top = -1;
    uint item = 0u;
    uint leaf = 0u;  // a leaf put aside (0: none; a leaf's item holds its count, so it is never 0)
    bool holding = true;
    while (holding || leaf != 0u) {
        while (holding && item_count(item) == 0) {
            vec4 t;
            uvec4 items;
            visit_record(item_link(item), o, inv_d, negative, t_max, t, items);
            order_pair(t, items, 0, 1); order_pair(t, items, 2, 3);
            order_pair(t, items, 0, 2);
            for (int k = 3; k >= 1; --k) {
                stack_item[top + 1] = items[k];
                top += t[k] < NO_HIT ? 1 : 0;
            }
            holding = t[0] < NO_HIT;
            item = items[0];
            if (!holding && top >= 0) {
                item = stack_item[top--];
                holding = true;
            }
            if (leaf == 0u && holding && item_count(item) != 0) {
                leaf = item;
                holding = top >= 0;
                if (holding) item = stack_item[top--];
            }
#ifdef GL_ARB_shader_group_vote
            if (allInvocationsARB(leaf != 0u)) break;
#endif
        }
        // A leaf popped after the last sphere test is in hand without the descent having run: aside too.
        if (leaf == 0u && holding && item_count(item) != 0) {
            leaf = item;
            holding = top >= 0;
            if (holding) item = stack_item[top--];
        }
        int first = item_link(leaf);
        for (int i = first; i < first + item_count(leaf); ++i) {
            float t;
            if (hit_in_range(o, d, i, t_max, t)) return true;
        }
        leaf = 0u;
    }
    return false;
}
#else
// Brute force: every sphere. The loops take BRUTE_FORCE_UNROLL spheres per iteration because llvmpipe
// stops a shader's loops after 65,535 iterations in all (see LOOP_LIMIT_SENTINEL below).
#define BRUTE_FORCE_UNROLL 8
const int BRUTE_FORCE_BLOCKS = N_SPHERES / BRUTE_FORCE_UNROLL;

// Nearest hit with t > 0 (origins are offset off surfaces, so no epsilon).
float nearest_hit(vec3 o, vec3 d, out int hit_index) {
    float best = NO_HIT;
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

// Shadow rays: every object, transparent or not, blocks the light. Any hit in (0, t_max) will do.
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
#endif

// ---- materials and Fresnel ----------------------------------------------------------------------

struct Material {
    vec3 color; float ka;
    vec3 specular_color; float ks;
    vec3 emission; float kd;
    float kr; float kt; float ior; float shininess;
    float roughness; int fresnel_kind;
};

Material material_at(int m) {
    int base = m * MATERIAL_TEXELS;
    vec4 t0 = texelFetch(u_materials, texel(base, MATERIAL_TEX_WIDTH), 0);
    vec4 t1 = texelFetch(u_materials, texel(base + 1, MATERIAL_TEX_WIDTH), 0);
    vec4 t2 = texelFetch(u_materials, texel(base + 2, MATERIAL_TEX_WIDTH), 0);
    vec4 t3 = texelFetch(u_materials, texel(base + 3, MATERIAL_TEX_WIDTH), 0);
    vec4 t4 = texelFetch(u_materials, texel(base + 4, MATERIAL_TEX_WIDTH), 0);
    return Material(t0.rgb, t0.a, t1.rgb, t1.a, t2.rgb, t2.a, t3.x, t3.y, t3.z, t3.w, t4.x, int(t4.y));
}

const int FRESNEL_DIELECTRIC = 0;
const int FRESNEL_CONDUCTOR = 1;
const int FRESNEL_NONE = 2;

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

// ---- direct lighting ----------------------------------------------------------------------------

uint g_rays;  // every ray traced for the current pixel

// The seed's per-light terms for one light sample: Ii is the sample's irradiance on a surface facing
// it, divided by pi, so that kd * C * Ii * cos is the radiance of a Lambertian surface of albedo kd*C.
vec3 light_response(Material mat, vec3 n, vec3 v, vec3 l, vec3 irradiance_perp) {
    float cos_l = dot(n, l);
    vec3 ii = irradiance_perp / PI;
    vec3 diffuse = mat.kd * mat.color * ii * cos_l;
#if SPECULAR_MODEL == SPECULAR_PHONG
    vec3 r = reflect(-l, n);
    vec3 specular = mat.ks * mat.specular_color * ii * pow(max(dot(r, v), 0.0), mat.shininess);
#elif SPECULAR_MODEL == SPECULAR_GGX
    // GGX (Trowbridge-Reitz) with separable Smith masking; the diffuse keeps what the specular
    // layer's Fresnel leaves (view direction), as Blender's Principled BSDF layers them.
    // A singular lobe has no highlight from a light sample: Cycles gives a microfacet closure with
    // alpha_x * alpha_y <= 2e-10 (roughness <= 0.00376) no evaluation at all (bsdf_microfacet_eval_flag,
    // BSDF_ROUGHNESS_SQ_THRESH), so a point light never shows in it; evaluated here, alpha's clamp would
    // put the delta peak into one pixel at ~1e5 times the lobe's mean.
    float cos_v = max(dot(n, v), 1e-6);
    if (mat.fresnel_kind == FRESNEL_DIELECTRIC) diffuse *= 1.0 - mat.ks * specular_albedo(cos_v, mat.roughness, mat.ior);
    if (mat.roughness * mat.roughness * mat.roughness * mat.roughness <= SINGULAR_ALPHA2) return diffuse;
    vec3 h = normalize(l + v);
    float alpha = max(mat.roughness * mat.roughness, 1e-3);
    float a2 = alpha * alpha;
    float cos_h = max(dot(n, h), 0.0);
    float denom = cos_h * cos_h * (a2 - 1.0) + 1.0;
    float distribution = a2 / (PI * denom * denom);
    float g_l = 2.0 * cos_l / (cos_l + sqrt(a2 + (1.0 - a2) * cos_l * cos_l));
    float g_v = 2.0 * cos_v / (cos_v + sqrt(a2 + (1.0 - a2) * cos_v * cos_v));
    vec3 f = reflectance(mat, dot(h, v), mat.ior);
    vec3 specular = mat.ks * irradiance_perp * f * (distribution * g_l * g_v / (4.0 * cos_v));
#else
    vec3 specular = vec3(0.0);
#endif
    return diffuse + specular;
}

// One shadow ray toward a light sample; returns the response if the light is visible.
vec3 shadowed_response(Material mat, vec3 p, vec3 n, vec3 v, vec3 l, float dist, vec3 irradiance_perp) {
    if (dot(n, l) <= 0.0) return vec3(0.0);
    g_rays += 1u;
    if (occluded(p, l, dist)) return vec3(0.0);
    return light_response(mat, n, v, l, irradiance_perp);
}

ivec2 light_texel(int index) { return texel(index, LIGHT_TEX_WIDTH); }
vec4 light_data(int index) { return texelFetch(u_lights, light_texel(index), 0); }

int light_sample_count(float size) { return size > 0.0 ? u_shadow_samples : 1; }

// Samples per light of a kind: a constant 1 where no light of the kind has a size, so that the sample
// loop unrolls away (llvmpipe runs every loop's body at least once, and every branch, for all lanes).
#if SOFT_POINT
#define POINT_SAMPLES(size) light_sample_count(size)
#else
#define POINT_SAMPLES(size) 1
#endif
#if SOFT_SPOT
#define SPOT_SAMPLES(size) light_sample_count(size)
#else
#define SPOT_SAMPLES(size) 1
#endif
#if SOFT_SUN
#define SUN_SAMPLES(size) light_sample_count(size)
#else
#define SUN_SAMPLES(size) 1
#endif

uint light_scramble(uint pixel_seed, uint path_code, int light_index) {
    return hash_pair(hash_pair(pixel_seed, path_code + 2u), uint(light_index));
}

// Point on a disk of `radius` centred at `centre`, facing `p`.
vec3 disk_facing(vec3 centre, vec3 p, float radius, vec2 u) {
    vec3 axis = normalize(p - centre);
    vec3 t, b;
    orthonormal_basis(axis, t, b);
    vec2 d = concentric_disk(u) * radius;
    return centre + d.x * t + d.y * b;
}

vec3 direct_light(Material mat, vec3 p, vec3 n, vec3 v, uint pixel_seed, uint sample_index,
                  uint path_code) {
    vec3 total = vec3(0.0);
    int light_index = 0;
#if N_POINT > 0
    for (int i = 0; i < N_POINT; ++i, ++light_index) {
        vec4 a = light_data(OFFSET_POINT + 2 * i);      // position, radius
        vec3 intensity = light_data(OFFSET_POINT + 2 * i + 1).rgb;
        int count = POINT_SAMPLES(a.w);
        uint scramble = light_scramble(pixel_seed, path_code, light_index);
        vec3 sum = vec3(0.0);
        for (int k = 0; k < count; ++k) {
            vec3 q = a.xyz;
#if SOFT_POINT
            if (a.w > 0.0) q = disk_facing(a.xyz, p, a.w, sobol_2d(sample_index * uint(count) + uint(k), scramble));
#endif
            vec3 to_light = q - p;
            float dist = length(to_light);
            sum += shadowed_response(mat, p, n, v, to_light / dist, dist, intensity / (dist * dist));
        }
        total += sum / float(count);
    }
#endif
#if N_SPOT > 0
    for (int i = 0; i < N_SPOT; ++i, ++light_index) {
        vec4 a = light_data(OFFSET_SPOT + 3 * i);       // position, radius
        vec4 b = light_data(OFFSET_SPOT + 3 * i + 1);   // direction, cos(half angle)
        vec4 c = light_data(OFFSET_SPOT + 3 * i + 2);   // intensity, smooth width in cosine
        float cos_axis = dot(normalize(p - a.xyz), b.xyz);
        float mask = c.w > 0.0 ? smoothstep(0.0, 1.0, (cos_axis - b.w) / c.w) : float(cos_axis > b.w);
        if (mask <= 0.0) continue;
        int count = SPOT_SAMPLES(a.w);
        uint scramble = light_scramble(pixel_seed, path_code, light_index);
        vec3 sum = vec3(0.0);
        for (int k = 0; k < count; ++k) {
            vec3 q = a.xyz;
#if SOFT_SPOT
            if (a.w > 0.0) q = disk_facing(a.xyz, p, a.w, sobol_2d(sample_index * uint(count) + uint(k), scramble));
#endif
            vec3 to_light = q - p;
            float dist = length(to_light);
            sum += shadowed_response(mat, p, n, v, to_light / dist, dist, mask * c.rgb / (dist * dist));
        }
        total += sum / float(count);
    }
#endif
#if N_SUN > 0
    for (int i = 0; i < N_SUN; ++i, ++light_index) {
        vec4 a = light_data(OFFSET_SUN + 2 * i);        // direction toward the sun, tan(half angle)
        vec3 irradiance = light_data(OFFSET_SUN + 2 * i + 1).rgb;
        int count = SUN_SAMPLES(a.w);
        uint scramble = light_scramble(pixel_seed, path_code, light_index);
        vec3 sum = vec3(0.0);
        for (int k = 0; k < count; ++k) {
            vec3 l = a.xyz;
#if SOFT_SUN
            if (a.w > 0.0) {
                vec3 t, bt;
                orthonormal_basis(a.xyz, t, bt);
                vec2 d = concentric_disk(sobol_2d(sample_index * uint(count) + uint(k), scramble)) * a.w;
                l = normalize(a.xyz + d.x * t + d.y * bt);
            }
#endif
            sum += shadowed_response(mat, p, n, v, l, NO_HIT, irradiance);
        }
        total += sum / float(count);
    }
#endif
#if N_AREA > 0
    for (int i = 0; i < N_AREA; ++i, ++light_index) {
        vec4 a = light_data(OFFSET_AREA + 4 * i);       // position, shape (0 rectangle, 1 disk)
        vec4 b = light_data(OFFSET_AREA + 4 * i + 1);   // emitting direction, size along u
        vec4 c = light_data(OFFSET_AREA + 4 * i + 2);   // axis u, size along v
        vec4 e = light_data(OFFSET_AREA + 4 * i + 3);   // radiance, area
        vec3 axis_v = cross(b.xyz, c.xyz);
        uint scramble = light_scramble(pixel_seed, path_code, light_index);
        vec3 sum = vec3(0.0);
        for (int k = 0; k < u_shadow_samples; ++k) {
            vec2 u = sobol_2d(sample_index * uint(u_shadow_samples) + uint(k), scramble);
            vec2 local = a.w > 0.5 ? 0.5 * concentric_disk(u) : u - 0.5;
            vec3 q = a.xyz + local.x * b.w * c.xyz + local.y * c.w * axis_v;
            vec3 to_light = q - p;
            float dist = length(to_light);
            vec3 l = to_light / dist;
            float cos_light = -dot(b.xyz, l);
            if (cos_light <= 0.0) continue;
            sum += shadowed_response(mat, p, n, v, l, dist, e.rgb * (e.w * cos_light / (dist * dist)));
        }
        total += sum / float(u_shadow_samples);
    }
#endif
    return total;
}

// ---- the ray tree, without recursion --------------------------------------------------------------

struct PendingRay { vec3 origin; vec3 direction; vec3 weight; int depth; uint code; };

float max3(vec3 v) { return max(v.x, max(v.y, v.z)); }

bool worth_tracing(vec3 weight) {
    float w = max3(weight);
    return w > 0.0 && w >= u_min_contribution;
}

// Radiance along a camera ray; `covered` tells whether it hit anything.
vec3 trace(vec3 origin, vec3 direction, uint pixel_seed, uint sample_index, out bool covered) {
    PendingRay stack[STACK_SIZE];
    int top = 0;
    stack[0] = PendingRay(origin, direction, vec3(1.0), 1, 1u);
    vec3 radiance = vec3(0.0);
    covered = false;
    while (top >= 0) {
        PendingRay ray = stack[top];
        --top;
        g_rays += 1u;
        int id;
        float t = nearest_hit(ray.origin, ray.direction, id);
        if (id < 0) {
            radiance += ray.weight * u_background;
            continue;
        }
        if (ray.depth == 1) covered = true;
        vec4 sphere = sphere_at(id);
        Material mat = material_at(texelFetch(u_sphere_material, texel(id, SPHERE_TEX_WIDTH), 0).r);
        vec3 outward = normalize(ray.origin + t * ray.direction - sphere.xyz);
        vec3 p = sphere.xyz + sphere.w * outward;  // re-projected onto the sphere
        bool entering = dot(ray.direction, outward) < 0.0;
        vec3 n = entering ? outward : -outward;    // facing the incoming ray
        vec3 v = -ray.direction;
        float eta = entering ? mat.ior : 1.0 / mat.ior;
        float cos_i = dot(n, v);

        vec3 local = vec3(0.0);
#if HAS_EMISSION
        local += mat.emission;
#endif
#if HAS_AMBIENT
        local += u_ambient * mat.ka * mat.color;
#endif
        vec3 outside = offset_origin(p, n, sphere);
        local += direct_light(mat, outside, n, v, pixel_seed, sample_index, ray.code);
        radiance += ray.weight * local;

#if HAS_REFLECTION || HAS_REFRACTION
        if (ray.depth >= MAX_DEPTH) continue;
#endif
#if HAS_REFRACTION
        if (mat.kt > 0.0) {
            float split = transmission_split(mat, cos_i, eta);
            vec3 weight = ray.weight * mat.kt * (1.0 - split) * mat.color;
            vec3 refracted = refract(ray.direction, n, 1.0 / eta);  // zero under total internal reflection
            if (worth_tracing(weight) && refracted != vec3(0.0)) {
                ++top;
                stack[top] = PendingRay(offset_origin(p, -n, sphere), normalize(refracted), weight,
                                        ray.depth + 1, ray.code * 2u + 1u);
            }
        }
#endif
#if HAS_REFLECTION
        if (mat.kr > 0.0) {
            vec3 weight = ray.weight * mat.kr * reflectance(mat, cos_i, eta);
            if (worth_tracing(weight)) {
                ++top;
                stack[top] = PendingRay(outside, reflect(ray.direction, n), weight, ray.depth + 1,
                                        ray.code * 2u);
            }
        }
#endif
    }
    return radiance;
}

// ---- camera and pixel -----------------------------------------------------------------------------

void camera_ray(vec2 film, vec2 lens_sample, out vec3 origin, out vec3 direction) {
    vec2 ndc = vec2(2.0 * film.x / float(u_image_size.x) - 1.0, 1.0 - 2.0 * film.y / float(u_image_size.y));
    vec2 plane = ndc * u_cam_half_extent + u_cam_shift;
#if ORTHOGRAPHIC
    origin = u_cam_position + plane.x * u_cam_right + plane.y * u_cam_up;
    direction = u_cam_forward;
#else
    direction = normalize(plane.x * u_cam_right + plane.y * u_cam_up + u_cam_forward);
    origin = u_cam_position;
#if DEPTH_OF_FIELD
    vec3 focus = u_cam_position + direction * (u_focus_distance / dot(direction, u_cam_forward));
    vec2 lens = concentric_disk(lens_sample) * u_aperture_radius;
    origin = u_cam_position + lens.x * u_cam_right + lens.y * u_cam_up;
    direction = normalize(focus - origin);
#endif
#endif
}

// llvmpipe (Mesa's software rasteriser) counts every loop iteration of an invocation against one
// budget of 65,535 and, once it is spent, leaves every loop after its current iteration: the work is
// silently cut short. A two-iteration loop at the very end runs only once if the budget is gone; the
// host sees the flag in the ray count's top bit and reports the render as incomplete.
uint loop_limit_reached() {
    int iterations = 0;
    for (int k = 0; k < u_sentinel_iterations; ++k) ++iterations;
    return iterations < u_sentinel_iterations ? 0x80000000u : 0u;
}

uint pixel_seed_of(ivec2 pixel) { return hash_pair(uint(pixel.x), uint(pixel.y)); }

// Linear RGB averaged over this pass's samples; alpha = fraction of camera samples that hit.
// `rays` returns the number of rays traced.
vec4 render_pixel(ivec2 pixel, out uint rays) {
    g_rays = 0u;
    if (u_refine_only && texelFetch(u_refine_mask, pixel - u_region_origin, 0).r == 0u) {
        rays = 0u;
        return vec4(0.0);
    }
    uint seed = pixel_seed_of(pixel);
    uint film_scramble = hash_pair(seed, 0u);
    uint lens_scramble = hash_pair(seed, 1u);
    vec3 sum = vec3(0.0);
    float coverage = 0.0;
    for (int pass_sample = 0; pass_sample < u_spp; ++pass_sample) {
        uint s = uint(u_first_sample + pass_sample);
        vec2 u = sobol_2d(s, film_scramble);
        vec2 film = vec2(pixel) + 0.5 + vec2(filter_offset(u.x), filter_offset(u.y));
        vec3 origin, direction;
        camera_ray(film, sobol_2d(s, lens_scramble), origin, direction);
        bool covered;
        sum += trace(origin, direction, seed, s, covered);
        coverage += covered ? 1.0 : 0.0;
    }
    rays = g_rays | loop_limit_reached();
    return vec4(sum, coverage) / float(u_spp);
}
