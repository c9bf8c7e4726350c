#version 460
// Stage 3, `maps`: the normal map of one level, one word per pixel (`packing.glsl`): the cross
// product of the central differences of the back-projected depths normal_step pixels away on
// either side, towards the camera; none (0) where the centre or one of those 4 neighbours is
// missing or outside the image. A step of 2 rather than 1 (ours) halves the normal's noise on
// Kinect-like depth: with 1, the synthetic room's white depth noise (Nguyen et al.) rejects
// most pairs by angle. No vertex map and no intensity gradient: the tracking kernel
// back-projects the depth itself and differentiates its bilinear intensity patch.
//
// Each invocation writes 4 neighbouring pixels of a row, as one uvec4 store when the width is
// a multiple of 4 (the store is aligned), word by word otherwise: on lavapipe a store is a
// loop over the lanes, and a pixel per invocation cost 1.6 ms per 640x480 map against 1.1 ms
// (tum_fr3_teddy_48, interleaved runs). The depth stays a texel buffer: its loads are gathers,
// cheaper there than aligned vec4 loads of a storage buffer (measured, interleaved: 4.3-5.5 ms
// for the frame's and the model's full-size maps together, against 2.6-3.7 ms).
#extension GL_GOOGLE_include_directive : require
#include "maps.glsl"
#include "packing.glsl"
#include "camera.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
// One buffer, written as words and as aligned groups of 4 (descriptor aliasing).
layout(std430, set = 0, binding = 1) writeonly buffer Normal { uint normal[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Normal4 { uvec4 normal4[]; };

vec3 back_project(int x, int y, float z) {
    return back_project(pc.intrinsics, vec2(x, y), z);
}

// The packed normal at pixel p of the w x h level; 0 for none. (One return at the end: on
// lavapipe, early returns from this function in main's loop cost a third more.)
uint normal_at(ivec2 p, int w, int h) {
    int i = p.y * w + p.x;
    uint n = 0u;
    int s = pc.normal_step;
    if (p.x >= s && p.y >= s && p.x < w - s && p.y < h - s) {
        float z = imageLoad(depth, i).x;
        float zl = imageLoad(depth, i - s).x, zr = imageLoad(depth, i + s).x;
        float zu = imageLoad(depth, i - s * w).x, zd = imageLoad(depth, i + s * w).x;
        if (z > 0.0 && zl > 0.0 && zr > 0.0 && zu > 0.0 && zd > 0.0) {
            vec3 dx = back_project(p.x + s, p.y, zr) - back_project(p.x - s, p.y, zl);
            vec3 dy = back_project(p.x, p.y + s, zd) - back_project(p.x, p.y - s, zu);
            vec3 c = cross(dy, dx);
            float len = length(c);
            if (len > 0.0) {
                c /= len;
                // Towards the camera: the normal faces against the viewing ray.
                if (dot(c, back_project(p.x, p.y, z)) > 0.0) {
                    c = -c;
                }
                n = pack_normal(c);
            }
        }
    }
    return n;
}

void main() {
    int w = int(pc.width);
    int h = int(pc.height);
    ivec2 p = ivec2(4 * int(gl_GlobalInvocationID.x), int(gl_GlobalInvocationID.y));
    if (p.x >= w || p.y >= h) {
        return;
    }
    uvec4 n = uvec4(0u);
    for (int k = 0; k < 4; ++k) {
        if (p.x + k < w) {
            n[k] = normal_at(p + ivec2(k, 0), w, h);
        }
    }
    int i = p.y * w + p.x;
    if (w % 4 == 0) {
        normal4[i / 4] = n;
    } else {
        for (int k = 0; k < 4 && p.x + k < w; ++k) {
            normal[i + k] = n[k];
        }
    }
}
