// Compute entry point (GL 4.3+): one invocation per pixel of the current tile.
layout(local_size_x = 8, local_size_y = 8) in;
layout(rgba32f, binding = COLOR_IMAGE_UNIT) uniform writeonly image2D u_color_out;
layout(r32ui, binding = RAYS_IMAGE_UNIT) uniform writeonly uimage2D u_rays_out;
uniform ivec2 u_tile_origin;  // in region pixels
uniform ivec2 u_tile_size;

void main() {
    // llvmpipe runs eight consecutive invocations as one SIMD vector: give each vector a 4x2 block of
    // pixels rather than a row of 8, so that its rays stay closer together.
    // The bit shuffle below assumes the 8x8 group declared above.
    uvec2 id = gl_LocalInvocationID.xy;
    uvec2 in_group = uvec2((id.x & 3u) | ((id.y & 1u) << 2), (id.x >> 2) | ((id.y >> 1) << 1));
    ivec2 local = ivec2(gl_WorkGroupID.xy * gl_WorkGroupSize.xy + in_group);
    if (any(greaterThanEqual(local, u_tile_size))) return;
    ivec2 region_pixel = u_tile_origin + local;
    uint rays;
    vec4 color = render_pixel(u_region_origin + region_pixel, rays);
    imageStore(u_color_out, region_pixel - u_target_origin, color);
    imageStore(u_rays_out, region_pixel - u_target_origin, uvec4(rays));
}
