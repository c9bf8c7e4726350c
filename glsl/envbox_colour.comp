#version 460
// Stage 6, `envbox`: the frame's colour at its depth's time, for the boxes. A colour image can
// be taken at another time than its depth (TUM fr1's is 12-17 ms off): each pixel with depth
// is back-projected, moved by colour_from_depth (the camera's tracked motion over that
// interval) into the colour camera and projected there, and its colour is sampled bilinearly
// at that point (in sRGB-encoded values, rounded to 8 bits). Pixels without depth, or whose
// point leaves the colour image, keep their own pixel's colour. The scatter then pairs each
// depth with the colour of the same surface point.
#extension GL_GOOGLE_include_directive : require
#include "camera.glsl"
#include "colour.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant, std430) uniform ColourPush {
    vec4 intrinsics;    // fx, fy, cx, cy in pixels
    vec4 colour_rot;    // the depth camera -> colour camera rotation (unit quaternion x, y, z, w)
    vec3 colour_t;      // and its translation, m
    uint width;         // pixels
    uint height;        // pixels
} pc;

layout(set = 0, binding = 0, r32ui) uniform readonly uimageBuffer colour;
layout(set = 0, binding = 1, r32f) uniform readonly imageBuffer depth;
layout(std430, set = 0, binding = 2) writeonly buffer Warped { uint warped[]; };

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    int i = int(p.y * pc.width + p.x);
    uint c = imageLoad(colour, i).x;
    float d = imageLoad(depth, i).x;
    if (d > 0.0) {
        vec4 k = pc.intrinsics;
        vec2 lim = vec2(float(pc.width) - 1.0, float(pc.height) - 1.0);
        vec3 q = rotate(pc.colour_rot, back_project(k, vec2(p), d)) + pc.colour_t;
        vec2 m = k.xy * q.xy / q.z + k.zw;
        if (q.z > 0.0 && all(greaterThanEqual(m, vec2(0.0))) && all(lessThanEqual(m, lim))) {
            ivec2 b = min(ivec2(floor(m)), ivec2(lim) - 1);
            vec2 f = m - vec2(b);
            int j = b.y * int(pc.width) + b.x;
            int jw = j + int(pc.width);
            vec3 top = mix(unpack_rgb8(imageLoad(colour, j).x), unpack_rgb8(imageLoad(colour, j + 1).x), f.x);
            vec3 bottom = mix(unpack_rgb8(imageLoad(colour, jw).x), unpack_rgb8(imageLoad(colour, jw + 1).x), f.x);
            uvec3 v = uvec3(round(clamp(mix(top, bottom, f.y), 0.0, 1.0) * 255.0));
            c = v.r | (v.g << 8) | (v.b << 16) | 0xff000000u;
        }
    }
    warped[i] = c;
}
