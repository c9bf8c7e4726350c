#version 460
// Stage 5, `accumulate`, eq. 1's Dprev: forward-warps the accumulated map (at the model
// camera) into the current camera with a depth test: atomicMin of the warped depth's bits per
// target pixel (positive floats order as their bits), an integer atomic, so the result does
// not depend on the order. The merge resamples the intensity at the winning depth.
//
// A warped point lands up to half a pixel from the centre of the pixel it is given to. Its
// depth is therefore taken where that pixel's ray meets the point's tangent plane (its model
// normal), not the point's own z: on a slanted surface the latter is off the surface by the
// slope times that offset, and through the blend the error builds up frame after frame, worst
// on surfaces seen at a grazing angle such as a floor (measured, depth-only tracking of exact
// synthetic depth at 0.37 m/s, tests/tracking.rs's moving-colour scene: 4.9 mm error after 5
// frames with the point's z, 0.85 mm with the plane's). Points without a normal, or whose
// plane the ray meets at a near-parallel angle (cos < 0.1), keep their own z.
#extension GL_GOOGLE_include_directive : require
#include "accumulate.glsl"
#include "camera.glsl"
#include "packing.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer model_depth;
layout(set = 0, binding = 1, r32ui) uniform readonly uimageBuffer model_normal;
layout(std430, set = 0, binding = 2) buffer WarpDepth { uint warp_depth[]; };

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
    float zq = c.z;
    uint nb = imageLoad(model_normal, int(i)).x;
    if (nb != 0u) {
        vec3 n = mat3(pc.t_cm) * unpack_normal(nb);
        vec3 ray = back_project(k, vec2(q), 1.0);
        float dn = dot(n, ray);
        if (abs(dn) >= 0.1 * length(ray)) {
            zq = dot(n, c) / dn;
        }
    }
    uint j = uint(q.y * w + q.x);
    atomicMin(warp_depth[j], floatBitsToUint(zq));
}
