// What every part of the tracer uses. The host prepends "#version", then #defines describing what the
// scene uses and the constants Python and GLSL share (tracer/program.py, Specialisation.defines);
// code for features a scene lacks is compiled out.

const float PI = 3.14159265358979;
const float NO_HIT = 3.0e38;

uint g_rays;  // every ray traced for the current pixel

// Texel of entry `index` in a texture `width` texels wide, filled row by row.
ivec2 texel(int index, int width) { return ivec2(index % width, index / width); }

// SCENE_TEXELS(reader, sampler, image, unit, width) declares `vec4 reader(int index)`, entry `index` of
// an RGBA32F scene texture (spheres, materials, lights). The compute path reads it with image loads
// (bound at `unit`): llvmpipe gathers them across a SIMD vector, where it loads a storage buffer one lane
// and one component at a time behind a bounds-check branch each, and its texel fetches were slower
// (measured). GL 3.3 (the fragment path) has only texel fetches, from `sampler`.
#if IMAGE_LOADS
#define SCENE_TEXELS(reader, sampler, image, unit, width) \
    layout(rgba32f, binding = unit) uniform readonly image2D image; \
    vec4 reader(int index) { return imageLoad(image, texel(index, width)); }
#else
#define SCENE_TEXELS(reader, sampler, image, unit, width) \
    uniform sampler2D sampler; \
    vec4 reader(int index) { return texelFetch(sampler, texel(index, width), 0); }
#endif

float max3(vec3 v) { return max(v.x, max(v.y, v.z)); }
