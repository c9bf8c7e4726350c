#version 460
// Stage 6, `envbox`, pass 2: each texel takes this frame's winning point and updates by eq. 2:
//   (1) alpha <= |d_in - d| <= beta: keep C and d (the far side of a small object must not
//       overwrite the side the centre sees);
//   (2) |d_in - d| < alpha: C = (C_in + C)/2, d = (d_in + d)/2;
//   (3) otherwise, and for a texel never observed: C = C_in, d = d_in.
// One invocation per texel of the touched list: the result per texel does not depend on the
// list's order. It then clears the texel's key for the next frame.
//
// C_in is the winning pixel's colour at its depth's time. A colour image can be taken at
// another time than its depth (TUM fr1's is 12-17 ms off): with warp_colour, the pixel's point
// is moved by the depth camera -> colour camera transform (the camera's tracked motion over
// that interval) and projected, and the colour is sampled bilinearly there (rounded to 8 bits,
// as an image's colour); a point that leaves the colour image keeps its own pixel's colour.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#include "camera.glsl"
#include "colour.glsl"

// Twin of `stages::envbox::UpdatePush` in Rust.
layout(push_constant, std430) uniform UpdatePush {
    vec4 intrinsics;    // fx, fy, cx, cy in pixels
    vec4 colour_rot;    // with warp_colour: the depth camera -> colour camera rotation (unit quaternion x, y, z, w)
    vec3 colour_t;      // and its translation, m
    uint warp_colour;   // 1: the colour was taken at another time than the depth
    uint width;         // image width, pixels
    uint height;        // image height, pixels
    float alpha;        // eq. 2 lower bound, m
    float beta;         // eq. 2 upper bound, m
} pc;

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, r32ui) uniform readonly uimageBuffer colour;
layout(std430, set = 0, binding = 1) buffer Keys { uint64_t keys[]; };
layout(std430, set = 0, binding = 2) readonly buffer Touched { uint touched[]; };
layout(std430, set = 0, binding = 3) buffer Texels { vec4 texels[]; };  // rgb linear, a = d (m)
layout(std430, set = 0, binding = 4) buffer Counts { uint counts[]; };  // observations
layout(set = 0, binding = 5, r32f) uniform readonly imageBuffer depth;

// The colour (sRGB-encoded, 0..1) of pixel i at its depth's time.
vec3 colour_at_depth_time(uint i) {
    vec3 c = unpack_rgb8(imageLoad(colour, int(i)).x);
    float d = pc.warp_colour != 0u ? imageLoad(depth, int(i)).x : 0.0;
    if (d > 0.0) {
        vec4 k = pc.intrinsics;
        vec2 lim = vec2(float(pc.width) - 1.0, float(pc.height) - 1.0);
        vec2 p = vec2(float(i % pc.width), float(i / pc.width));
        vec3 q = rotate(pc.colour_rot, back_project(k, p, d)) + pc.colour_t;
        vec2 m = k.xy * q.xy / q.z + k.zw;
        if (q.z > 0.0 && all(greaterThanEqual(m, vec2(0.0))) && all(lessThanEqual(m, lim))) {
            ivec2 b = min(ivec2(floor(m)), ivec2(lim) - 1);
            vec2 f = m - vec2(b);
            int j = b.y * int(pc.width) + b.x;
            int jw = j + int(pc.width);
            vec3 top = mix(unpack_rgb8(imageLoad(colour, j).x), unpack_rgb8(imageLoad(colour, j + 1).x), f.x);
            vec3 bottom = mix(unpack_rgb8(imageLoad(colour, jw).x), unpack_rgb8(imageLoad(colour, jw + 1).x), f.x);
            c = round(clamp(mix(top, bottom, f.y), 0.0, 1.0) * 255.0) / 255.0;
        }
    }
    return c;
}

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
    vec3 c_in = srgb_to_linear(colour_at_depth_time(uint(key & 0xffffffffUL)));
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
