// Fragment entry point (GL 3.3+, e.g. macOS): the viewport covers the current tile.
layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_rays;

void main() {
    ivec2 texel_position = ivec2(gl_FragCoord.xy);
    uint rays;
    out_color = render_pixel(u_region_origin + texel_position, rays);
    out_rays = rays;
}
