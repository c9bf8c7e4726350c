#version 460
// Stage 3, `maps`: one level of the pyramid from the finer one. Depth: the mean of the 2x2
// block's valid depths within 3 sigma_range of its top-left depth (KinectFusion's rule, with
// the top-left pixel as the block's centre); missing when the top-left depth is missing.
// Intensity: the plain 2x2 mean (intensity is never missing).
//
// Each invocation writes 4 neighbouring pixels of a row, as one vec4 store per map when the
// level's width is a multiple of 4 (aligned), word by word otherwise: on lavapipe a store is
// a loop over the lanes (see maps_normal.comp).
#extension GL_GOOGLE_include_directive : require
#include "maps.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer src_depth;
layout(set = 0, binding = 1, r32f) uniform readonly imageBuffer src_intensity;
// Each buffer written as words and as aligned groups of 4 (descriptor aliasing).
layout(std430, set = 0, binding = 2) writeonly buffer Depth { float depth[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Depth4 { vec4 depth4[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Intensity { float intensity[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Intensity4 { vec4 intensity4[]; };

// The depth and intensity of pixel p of the level written.
vec2 down(uvec2 p) {
    int s = int(2u * p.y * pc.src_width + 2u * p.x);
    int sw = int(pc.src_width);
    vec4 d = vec4(imageLoad(src_depth, s).x, imageLoad(src_depth, s + 1).x,
                  imageLoad(src_depth, s + sw).x, imageLoad(src_depth, s + sw + 1).x);
    vec4 c = vec4(imageLoad(src_intensity, s).x, imageLoad(src_intensity, s + 1).x,
                  imageLoad(src_intensity, s + sw).x, imageLoad(src_intensity, s + sw + 1).x);
    vec4 ok = vec4(greaterThan(d, vec4(0.0))) * vec4(lessThanEqual(abs(d - d.x), vec4(pc.range_cutoff)));
    float n = dot(ok, vec4(1.0));
    return vec2(d.x > 0.0 ? dot(ok, d) / n : 0.0, dot(c, vec4(0.25)));
}

void main() {
    uvec2 p = uvec2(4u * gl_GlobalInvocationID.x, gl_GlobalInvocationID.y);
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    vec4 d = vec4(0.0);
    vec4 c = vec4(0.0);
    for (uint k = 0u; k < 4u; ++k) {
        if (p.x + k < pc.width) {
            vec2 v = down(p + uvec2(k, 0u));
            d[k] = v.x;
            c[k] = v.y;
        }
    }
    uint i = p.y * pc.width + p.x;
    if (pc.width % 4u == 0u) {
        depth4[i / 4u] = d;
        intensity4[i / 4u] = c;
    } else {
        for (uint k = 0u; k < 4u && p.x + k < pc.width; ++k) {
            depth[i + k] = d[k];
            intensity[i + k] = c[k];
        }
    }
}
