// Compute entry point (GL 4.3+): one invocation per pixel of the current tile.
layout(local_size_x = 8, local_size_y = 8) in;
layout(rgba32f, binding = COLOR_IMAGE_UNIT) uniform writeonly image2D u_color_out;
layout(r32ui, binding = RAYS_IMAGE_UNIT) uniform writeonly uimage2D u_rays_out;
uniform ivec2 u_tile_origin;  // in region pixels
uniform ivec2 u_tile_size;
// The refine pass of adaptive sampling dispatches only the pixels it refines, listed densely (region
// pixel x, y per texel, REFINE_LIST_WIDTH texels a row): llvmpipe runs every lane of a SIMD vector, so a
// tile-shaped dispatch would cost the whole tile. 0: the tile's pixels.
uniform int u_refine_count;
uniform isampler2D u_refine_list;

// render_pixel has one call site: llvmpipe runs both sides of a branch, so a second one would run the
// whole tracer twice (measured: 22% of the Whitted frame).
void main() {
    ivec2 region_pixel;
    bool inside;
    if (u_refine_count > 0) {
        int index = int(gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x + gl_GlobalInvocationID.x);
        inside = index < u_refine_count;
        region_pixel = texelFetch(u_refine_list, ivec2(index % REFINE_LIST_WIDTH, index / REFINE_LIST_WIDTH), 0).xy;
    } else {
        // llvmpipe runs eight consecutive invocations as one SIMD vector: give each vector a 4x2 block of
        // pixels rather than a row of 8, so that its rays stay closer together.
        // The bit shuffle below assumes the 8x8 group declared above.
        uvec2 id = gl_LocalInvocationID.xy;
        uvec2 in_group = uvec2((id.x & 3u) | ((id.y & 1u) << 2), (id.x >> 2) | ((id.y >> 1) << 1));
        ivec2 local = ivec2(gl_WorkGroupID.xy * gl_WorkGroupSize.xy + in_group);
        inside = all(lessThan(local, u_tile_size));
        region_pixel = u_tile_origin + local;
    }
    if (!inside) return;
    uint rays;
    vec4 color = render_pixel(u_region_origin + region_pixel, rays);
    imageStore(u_color_out, region_pixel - u_target_origin, color);
    imageStore(u_rays_out, region_pixel - u_target_origin, uvec4(rays));
}
