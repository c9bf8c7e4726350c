#version 460
// Stage 6, `envbox`, pass 2: each texel takes this frame's winning point and updates by eq. 2:
//   (1) alpha <= |d_in - d| <= beta: keep C and d (the far side of a small object must not
//       overwrite the side the centre sees);
//   (2) |d_in - d| < alpha: C = (C_in + C)/2, d = (d_in + d)/2;
//   (3) otherwise, and for a texel never observed: C = C_in, d = d_in.
// One invocation per texel of the touched list: the result per texel does not depend on the
// list's order. It then clears the texel's key for the next frame.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#include "envbox_params.glsl"
#include "colour.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, r32ui) uniform readonly uimageBuffer colour;
layout(std430, set = 0, binding = 1) buffer Keys { uint64_t keys[]; };
layout(std430, set = 0, binding = 2) readonly buffer Touched { uint touched[]; };
layout(std430, set = 0, binding = 3) buffer Texels { vec4 texels[]; };  // rgb linear, a = d (m)
layout(std430, set = 0, binding = 4) buffer Counts { uint counts[]; };  // observations

const uint64_t EMPTY = 0xffffffffffffffffUL;

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= touched[0]) {
        return;
    }
    uint t = touched[1u + k];
    uint64_t key = keys[t];
    keys[t] = EMPTY;
    float d_in = uintBitsToFloat(uint(key >> 32));
    vec3 c_in = srgb_to_linear(unpack_rgb8(imageLoad(colour, int(key & 0xffffffffUL)).x));
    vec4 texel = texels[t];
    uint count = counts[t];
    float diff = abs(d_in - texel.a);
    if (count == 0u || diff > pc.beta) {
        texel = vec4(c_in, d_in);                            // case (3)
    } else if (diff < pc.alpha) {
        texel = vec4((c_in + texel.rgb) * 0.5, (d_in + texel.a) * 0.5);  // case (2)
    }                                                        // else case (1): keep
    texels[t] = texel;
    counts[t] = count + 1u;
}
