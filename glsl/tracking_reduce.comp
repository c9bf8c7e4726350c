#version 460
// Stage 4, `tracking`: sums tracking_associate's per-workgroup rows into the one system, in a
// fixed order (deterministic): invocation i adds rows i, i + 64, ... in order, then subgroupAdd,
// one barrier, and TERMS invocations add the subgroups' sums in subgroup order.
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "tracking.glsl"

layout(local_size_x = 64) in;

layout(std430, set = 0, binding = 0) readonly buffer Partials { float partials[]; };
layout(std430, set = 0, binding = 1) writeonly buffer System { float system_terms[]; };

shared float sub_sums[64 * TERMS];

void main() {
    uint i = gl_LocalInvocationIndex;
    for (uint t = 0; t < TERMS; ++t) {
        float s = 0.0;
        for (uint r = i; r < pc.rows; r += 64u) {
            s += partials[r * TERMS + t];
        }
        s = subgroupAdd(s);
        if (subgroupElect()) {
            sub_sums[gl_SubgroupID * TERMS + t] = s;
        }
    }
    barrier();
    if (i < TERMS) {
        float s = 0.0;
        for (uint g = 0; g < gl_NumSubgroups; ++g) {
            s += sub_sums[g * TERMS + i];
        }
        system_terms[i] = s;
    }
}
