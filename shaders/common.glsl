// What every part of the tracer uses. The host prepends "#version", then #defines describing what the
// scene uses and the constants Python and GLSL share (tracer/program.py, Specialisation.defines);
// code for features a scene lacks is compiled out.

const float PI = 3.14159265358979;
const float NO_HIT = 3.0e38;

uint g_rays;  // every ray traced for the current pixel

// Texel of entry `index` in a texture `width` texels wide, filled row by row.
ivec2 texel(int index, int width) { return ivec2(index % width, index / width); }

float max3(vec3 v) { return max(v.x, max(v.y, v.z)); }
