// Fragment entry point (GL 3.3+, e.g. macOS): the viewport covers the current tile of the targets.
layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_rays;

void main() {
    ivec2 region_pixel = ivec2(gl_FragCoord.xy) + u_target_origin;
    uint rays;
    out_color = render_pixel(u_region_origin + region_pixel, rays);
    out_rays = rays;
}
