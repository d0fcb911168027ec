// Compute entry point (GL 4.3+): one invocation per pixel of the current tile.
layout(local_size_x = 8, local_size_y = 8) in;
layout(rgba32f, binding = 0) uniform writeonly image2D u_color_out;
layout(r32ui, binding = 1) uniform writeonly uimage2D u_rays_out;
uniform ivec2 u_tile_origin;  // in region pixels
uniform ivec2 u_tile_size;

void main() {
    ivec2 local = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(local, u_tile_size))) return;
    ivec2 texel_position = u_tile_origin + local;
    uint rays;
    vec4 color = render_pixel(u_region_origin + texel_position, rays);
    imageStore(u_color_out, texel_position, color);
    imageStore(u_rays_out, texel_position, uvec4(rays));
}
