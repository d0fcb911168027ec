// Traversal of the 4-wide BVH over the sphere table (tracer/bvh.py): nearest hits and shadow rays.
// BVH_COUNT_BITS, BVH_EMPTY_ITEM, BVH_RECORD_TEXELS and BVH_STACK_SIZE come from tracer/bvh.py
// through the #defines.

// BVH_RECORD_TEXELS texels per node of the 4-wide tree: its children's boxes on an 8-bit grid.
#if IMAGE_LOADS
layout(rgba32ui, binding = BVH_IMAGE_UNIT) uniform readonly uimage2D u_bvh_image;
uvec4 bvh_texel(ivec2 at) { return imageLoad(u_bvh_image, at); }
#else
uniform usampler2D u_bvh;
uvec4 bvh_texel(ivec2 at) { return texelFetch(u_bvh, at, 0); }
#endif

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

// Widening of both ends of every slab, relative to the size of the terms that make its distance:
// 2^-20, more than 3 gamma(5) (see visit_record).
const float SLAB_SLACK = 1.0 / 1048576.0;

// Entry distances into a record's four child boxes (NO_HIT: missed before t_max, or no child), and
// the children's items. Child k's planes are byte k of each plane word. A plane at grid index q lies
// at t = q * (step / d) + (min - o) / d along the ray: one multiply-add per plane, with the planes the
// ray meets first on each axis picked once per visit by the direction's signs (pbrt's dirIsNeg), so
// no min/max per slab. Rounding: a computed distance is within gamma(5) * (|offset| + 255 |scale|) of
// the exact one (Higham's bounds: at most four roundings in either term and one in the sum), and both
// ends are widened by 2^-20 of that (> 3 gamma(5)), so no box a ray meets is missed; tracer/bvh.py
// guarantees the exact planes, not their float32 roundings, enclose the spheres. A record's texels
// share a row (the width is a multiple of BVH_RECORD_TEXELS), so its texel address is computed once.
void visit_record(int record, vec3 o, vec3 inv_d, uvec3 negative, float t_max, out vec4 t, out uvec4 items) {
    ivec2 at = ivec2((record * BVH_RECORD_TEXELS) % BVH_TEX_WIDTH, record / (BVH_TEX_WIDTH / BVH_RECORD_TEXELS));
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
// one pending child per binary level (tracer/bvh.py), so the stack cannot overflow. Hits in (0, t_max);
// t_max if none, with hit_index -1.
float nearest_hit(vec3 o, vec3 d, float t_max, out int hit_index) {
    vec3 inv_d = safe_inverse(d);
    uvec3 negative = negative_axes(inv_d);
    float best = t_max;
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
// it reaches a second leaf), so that more lanes test spheres together. Nearest hits do not do this: a
// leaf put aside there culls nothing meanwhile.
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
        // Every sphere of the leaf is tested before the search ends: llvmpipe runs a loop with an early
        // exit slower (measured: 4% of the level-4 sphereflake).
        int first = item_link(leaf);
        bool blocked = false;
        for (int i = first; i < first + item_count(leaf); ++i) {
            float t;
            blocked = hit_in_range(o, d, i, t_max, t) || blocked;
        }
        if (blocked) return true;
        leaf = 0u;
    }
    return false;
}
