#version 460
// Stage 6, `envbox`, pass 1 (paper §3.2): every valid world point outside the box is cast along
// its segment to the box centre onto the face texel it crosses. Per texel, the point nearest the
// centre wins (DESIGN.md, ours): a 64-bit atomicMin on (distance bits << 32 | pixel index),
// which is deterministic whatever the order of the invocations (positive floats order like
// their bits). The first point to reach a texel this frame appends the texel to the touched
// list, so that the update visits only the texels that changed.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_shader_atomic_int64 : require
#include "envbox_params.glsl"
#include "envbox.glsl"
#include "camera.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
layout(std430, set = 0, binding = 1) buffer Keys { uint64_t keys[]; };
// [0]: how many texels were touched; [1 + k]: the k-th touched texel (in no fixed order).
layout(std430, set = 0, binding = 2) buffer Touched { uint touched[]; };

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= pc.width || px.y >= pc.height) {
        return;
    }
    uint idx = px.y * pc.width + px.x;
    float z = imageLoad(depth, int(idx)).x;
    if (z <= 0.0) {
        return;
    }
    vec3 p_c = back_project(pc.intrinsics, vec2(px), z);
    vec3 r = (pc.t_wc * vec4(p_c, 1.0)).xyz - pc.centre.xyz;
    vec3 a = abs(r);
    if (max(a.x, max(a.y, a.z)) <= pc.centre.w) {
        return;  // inside the box: ignored
    }
    vec2 uv;
    uint face = cube_face(r, uv);
    uvec2 ij = cube_texel(uv, pc.face_size);
    uint texel = (face * pc.face_size + ij.y) * pc.face_size + ij.x;
    uint64_t key = (uint64_t(floatBitsToUint(length(r))) << 32) | uint64_t(idx);
    if (atomicMin(keys[texel], key) == 0xffffffffffffffffUL) {
        touched[1u + atomicAdd(touched[0], 1u)] = texel;
    }
}
