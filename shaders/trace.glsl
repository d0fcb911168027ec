// The camera, the ray tree and the pixel loop: what the compute and fragment entry points run per
// pixel. Included after common, sampling, geometry, spheres, bvh or brute_force, surfaces,
// materials, shading and lights (tracer/program.py, SHADER_PARTS).

uniform ivec2 u_image_size;       // full frame, pixels
uniform ivec2 u_region_origin;    // top-left of the rendered region in the frame
uniform ivec2 u_target_origin;    // the region pixel at texel (0, 0) of the targets: 0, or the tile's origin
uniform int u_spp;                // samples in this pass, numbered from u_first_sample
uniform int u_first_sample;
uniform bool u_continue;          // add this pass's samples to the sums of the earlier ones
#if IMAGE_LOADS
layout(rgba32f, binding = PREVIOUS_IMAGE_UNIT) uniform readonly image2D u_previous_image;   // region-sized: those sums
vec4 previous_sums(ivec2 at) { return imageLoad(u_previous_image, at); }
#else
uniform sampler2D u_previous;
vec4 previous_sums(ivec2 at) { return texelFetch(u_previous, at, 0); }
#endif
#if !REFINE_BY_LIST
uniform bool u_refine_only;       // second pass of adaptive sampling: only pixels marked in the mask
uniform usampler2D u_refine_mask; // region-sized, non-zero where neighbouring pixels differed
#endif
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
uniform float u_clip_start;       // HAS_CLIPPING: camera rays start on the near plane at this depth
uniform float u_clip_length;      // and end this much deeper (no far plane: the float32 maximum)
uniform int u_sentinel_iterations;  // 2; a uniform so that the compiler cannot unroll the sentinel loop

// ---- the ray tree, without recursion --------------------------------------------------------------

// A ray of the tree. Its code is 1 for the camera ray, then a child's code is its parent's times 2,
// plus 1 for a refraction: the ray's depth is the code's bit length, so rays of the deepest level
// have codes from DEEPEST_CODE on.
struct PendingRay { vec3 origin; vec3 direction; vec3 weight; uint code; };
const uint CAMERA_CODE = 1u;
const uint DEEPEST_CODE = 1u << (MAX_DEPTH - 1);

bool worth_tracing(vec3 weight) {
    float w = max3(weight);
    return w > 0.0 && w >= u_min_contribution;
}

// The VISIBLE_* kind of a ray of the tree.
uint ray_visibility(PendingRay ray) {
    return ray.code == CAMERA_CODE ? VISIBLE_CAMERA : ((ray.code & 1u) != 0u ? VISIBLE_TRANSMISSION : VISIBLE_REFLECTION);
}

// Where a ray of the tree met a surface, seen from the ray: the normal facing it, the point offset off
// the surface on its side, eta = n_transmitted / n_incident and the cosine of incidence.
struct Hit { Surface surface; Material mat; vec3 normal; vec3 outside; float eta; float cos_i; };

Hit hit_seen_from(PendingRay ray, Surface surface) {
    Hit hit;
    hit.surface = surface;
    hit.mat = load_material(surface.material);
    bool entering = dot(ray.direction, surface.outward) < 0.0;
    hit.normal = entering ? surface.outward : -surface.outward;
    hit.outside = offset_origin(surface.position, hit.normal, surface.error_bound);
    hit.eta = entering ? hit.mat.ior : 1.0 / hit.mat.ior;
    hit.cos_i = dot(hit.normal, -ray.direction);
    return hit;
}

// What the surface sends back along the ray by itself: emission, ambient and direct light.
vec3 local_radiance(PendingRay ray, Hit hit, uint pixel_seed, uint sample_index) {
    vec3 local = vec3(0.0);
#if HAS_EMISSION
    local += hit.mat.emission;
#endif
#if HAS_AMBIENT
    local += u_ambient * hit.mat.ka * hit.mat.color;
#endif
    local += direct_light(hit.mat, ShadingPoint(hit.outside, hit.normal, -ray.direction), pixel_seed, sample_index,
                          ray.code);
    return local;
}

#if HAS_REFRACTION
// The ray's refracted child, if the material transmits and the child carries enough to be traced.
bool refracted_child(PendingRay ray, Hit hit, out PendingRay child) {
    bool traced = false;
    if (hit.mat.kt > 0.0) {
        float split = transmission_split(hit.mat, hit.cos_i, hit.eta);
        vec3 weight = ray.weight * hit.mat.kt * (1.0 - split) * hit.mat.color;
        vec3 refracted = refract(ray.direction, hit.normal, 1.0 / hit.eta);  // zero under total internal reflection
        if (worth_tracing(weight) && refracted != vec3(0.0)) {
            child = PendingRay(offset_origin(hit.surface.position, -hit.normal, hit.surface.error_bound),
                               normalize(refracted), weight, ray.code * 2u + 1u);
            traced = true;
        }
    }
    return traced;
}
#endif

#if HAS_REFLECTION
// The ray's reflected child, if the material reflects and the child carries enough to be traced.
bool reflected_child(PendingRay ray, Hit hit, out PendingRay child) {
    bool traced = false;
    if (hit.mat.kr > 0.0) {
        vec3 weight = ray.weight * hit.mat.kr * reflectance(hit.mat, hit.cos_i, hit.eta);
        if (worth_tracing(weight)) {
            child = PendingRay(hit.outside, reflect(ray.direction, hit.normal), weight, ray.code * 2u);
            traced = true;
        }
    }
    return traced;
}
#endif

// Radiance along a camera ray that ends at camera_t_max; `covered` tells whether it hit anything (a
// holdout does not count). Depth first: the ray in hand is the camera ray, then each reflection;
// refracted rays wait on a stack, the latest in stack[0], and are taken up when the ray in hand has
// ended. A push moves every entry one down and a pop one up, by constant indices (tracer/program.py
// writes the moves out: STACK_PUSH, STACK_POP), so the stack stays in registers: llvmpipe keeps an
// array indexed by a variable in memory, lane by lane. Each entry costs every iteration, waiting or not.
vec3 trace(vec3 origin, vec3 direction, float camera_t_max, uint pixel_seed, uint sample_index, out bool covered) {
    PendingRay ray = PendingRay(origin, direction, vec3(1.0), CAMERA_CODE);
    bool holding = true;
#if HAS_REFRACTION
    PendingRay stack[STACK_SIZE];
    int pending = 0;
#else
    const int pending = 0;
#endif
    vec3 radiance = vec3(0.0);
    covered = false;
    while (holding || pending > 0) {
#if HAS_REFRACTION
        if (!holding) {
            ray = stack[0];
            STACK_POP
            --pending;
        }
#endif
        holding = false;
        g_rays += 1u;
#if HAS_VISIBILITY
        g_ray_visibility = ray_visibility(ray);
#endif
        int id;
        float t = nearest_surface(ray.origin, ray.direction, ray.code == CAMERA_CODE ? camera_t_max : NO_HIT, id);
        if (id == -1) {
            radiance += ray.weight * u_background;
            continue;
        }
        Surface surface = surface_at(id, ray.origin + t * ray.direction);
        if (ray.code == CAMERA_CODE) {
            if (surface.holdout) continue;   // a camera ray's holdout: the pixel is transparent and black
            covered = true;
        }
        Hit hit = hit_seen_from(ray, surface);
        radiance += ray.weight * local_radiance(ray, hit, pixel_seed, sample_index);
#if HAS_REFLECTION || HAS_REFRACTION
        if (ray.code >= DEEPEST_CODE) continue;
        PendingRay child;
#endif
#if HAS_REFRACTION
        if (refracted_child(ray, hit, child)) {
            STACK_PUSH(child)
            ++pending;
        }
#endif
#if HAS_REFLECTION
        if (reflected_child(ray, hit, child)) {
            ray = child;
            holding = true;
        }
#endif
    }
    return radiance;
}

// ---- camera and pixel -----------------------------------------------------------------------------

// A camera ray through a film point, and where it ends (clip end).
void camera_ray(vec2 film, vec2 lens_sample, out vec3 origin, out vec3 direction, out float t_max) {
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
    t_max = NO_HIT;
#if HAS_CLIPPING
    // By depth along the view axis, as Cycles clips: the ray starts on the near plane.
    float depth_per_t = dot(direction, u_cam_forward);
    origin += (u_clip_start / depth_per_t) * direction;
    t_max = u_clip_length / depth_per_t;
#endif
}

#if AUX_PASS
// ---- render passes: what a camera ray meets first -------------------------------------------------
// AUX_PASS picks the four channels (tracer/program.py, AUX_PROGRAMS): 1 normal (facing the ray) and
// depth along the view axis, 2 position and mist, 3 albedo, 4 the object's and the material's pass
// indices. The host averages them over the samples as it averages colour (the indices: one sample).
uniform vec3 u_mist;   // start, 1 / depth, falloff exponent

vec4 first_hit_pass(vec3 origin, vec3 direction, float t_max) {
#if HAS_VISIBILITY
    g_ray_visibility = VISIBLE_CAMERA;
#endif
    g_rays += 1u;
    int id;
    float t = nearest_surface(origin, direction, t_max, id);
    if (id == -1) {
        const vec4 background[4] = vec4[4](vec4(0.0, 0.0, 0.0, 1e10), vec4(0.0, 0.0, 0.0, 1.0), vec4(0.0), vec4(0.0));
        return background[AUX_PASS - 1];
    }
    Surface surface = surface_at(id, origin + t * direction);
#if AUX_PASS == 1
    vec3 n = dot(direction, surface.outward) < 0.0 ? surface.outward : -surface.outward;
    return vec4(n, dot(surface.position - u_cam_position, u_cam_forward));
#elif AUX_PASS == 2
#if ORTHOGRAPHIC
    float distance = dot(surface.position - u_cam_position, u_cam_forward);
#else
    float distance = length(surface.position - u_cam_position);
#endif
    float mist = pow(clamp((distance - u_mist.x) * u_mist.y, 0.0, 1.0), u_mist.z);
    return vec4(surface.position, mist);
#elif AUX_PASS == 3
    Material mat = load_material(surface.material);
    vec3 albedo = mat.kd * mat.color + (mat.ks + mat.kr) * mat.specular_color + mat.kt * mat.color;
    return vec4(clamp(albedo, 0.0, 1.0), 0.0);
#else
    return vec4(object_index_of(id), load_material(surface.material).pass_index, 0.0, 0.0);
#endif
}
#endif

// llvmpipe (Mesa's software rasteriser) counts every loop iteration of an invocation against one
// budget of 65,535 and, once it is spent, leaves every loop after its current iteration: the work is
// silently cut short. A two-iteration loop at the very end runs only once if the budget is gone; the
// host sees LOOP_LIMIT_FLAG in the ray count and reports the render as incomplete.
uint loop_limit_reached() {
    int iterations = 0;
    for (int k = 0; k < u_sentinel_iterations; ++k) ++iterations;
    return iterations < u_sentinel_iterations ? LOOP_LIMIT_FLAG : 0u;
}

// Linear RGB summed over the samples so far; alpha = how many camera samples hit. The host divides by
// the sample count: continuing the sums adds each sample in the order one long pass would, so any
// split of the samples into passes gives the same image bit for bit. `rays` returns the rays traced.
vec4 render_pixel(ivec2 pixel, out uint rays) {
    g_rays = 0u;
#if !REFINE_BY_LIST
    if (u_refine_only && texelFetch(u_refine_mask, pixel - u_region_origin, 0).r == 0u) {
        rays = 0u;
        return vec4(0.0);
    }
#endif
    uint seed = pixel_seed_of(pixel);
    uint film_scramble = hash_pair(seed, 0u);
    uint lens_scramble = hash_pair(seed, 1u);
    vec4 previous = u_continue ? previous_sums(pixel - u_region_origin - u_target_origin) : vec4(0.0);
    vec3 sum = previous.rgb;
    float coverage = previous.a;
    for (int pass_sample = 0; pass_sample < u_spp; ++pass_sample) {
        uint s = uint(u_first_sample + pass_sample);
        vec2 u = sobol_2d(s, film_scramble);
        vec2 film = vec2(pixel) + 0.5 + vec2(filter_offset(u.x), filter_offset(u.y));
        vec3 origin, direction;
        float t_max;
        camera_ray(film, sobol_2d(s, lens_scramble), origin, direction, t_max);
#if AUX_PASS
        vec4 value = first_hit_pass(origin, direction, t_max);
        sum += value.rgb;
        coverage += value.a;
#else
        bool covered;
        sum += trace(origin, direction, t_max, seed, s, covered);
        coverage += covered ? 1.0 : 0.0;
#endif
    }
    rays = g_rays | loop_limit_reached();
    return vec4(sum, coverage);
}
