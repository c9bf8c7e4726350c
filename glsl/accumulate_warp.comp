#version 460
// Stage 5, `accumulate`, eq. 1's Dprev: forward-warps the accumulated map (at the model
// camera) into the current camera with a depth test: atomicMin of the warped depth's bits per
// target pixel (positive floats order as their bits), an integer atomic, so the result does
// not depend on the order. The merge resamples the intensity at the winning depth.
#extension GL_GOOGLE_include_directive : require
#include "accumulate.glsl"
#include "camera.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer model_depth;
layout(std430, set = 0, binding = 1) buffer WarpDepth { uint warp_depth[]; };

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    int w = int(pc.width);
    int h = int(pc.height);
    if (p.x >= w || p.y >= h) {
        return;
    }
    uint i = uint(p.y * w + p.x);
    float z = imageLoad(model_depth, int(i)).x;
    if (z <= 0.0) {
        return;
    }
    vec4 k = pc.intrinsics;
    vec3 v = back_project(k, vec2(p), z);
    vec3 c = (pc.t_cm * vec4(v, 1.0)).xyz;
    if (c.z <= 0.0) {
        return;
    }
    ivec2 q = ivec2(floor(vec2(k.x * c.x / c.z + k.z, k.y * c.y / c.z + k.w) + 0.5));
    if (q.x < 0 || q.y < 0 || q.x >= w || q.y >= h) {
        return;
    }
    uint j = uint(q.y * w + q.x);
    atomicMin(warp_depth[j], floatBitsToUint(c.z));
}
