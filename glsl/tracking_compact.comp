#version 460
// Stage 4, `tracking`: the list of the current frame's usable pixels (depth within
// [depth_min, depth_max] and a normal), per block of 64 * PIXELS_PER_THREAD pixels, once per
// pyramid level and frame. tracking_associate then runs over the list rather than the image:
// on lavapipe a lane costs the whole kernel whether its pixel is usable or not, and a Kinect
// frame has depth in range at only half to three quarters of its pixels (measured: 55 % on a
// tum_fr3_teddy_48 frame, 75 % on a tum_fr1_xyz_37 one).
//
// Block b's list starts at b * 64 * PIXELS_PER_THREAD and keeps the pixels in ascending order
// (invocation t looks at the block's pixels t * PIXELS_PER_THREAD + k), so the associate's sums
// have a fixed order: the same input gives the same bits. counts[b] = (usable pixels, pixels
// with depth in range but no normal); the associate counts the latter as rejected.
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "tracking.glsl"

layout(local_size_x = 64) in;
layout(constant_id = 0) const uint PIXELS_PER_THREAD = 16; // at most 32: the bit mask below

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer frame_depth;
layout(set = 0, binding = 1, r32ui) uniform readonly uimageBuffer frame_normal;
layout(std430, set = 0, binding = 2) writeonly buffer List { uint list[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Counts { uvec2 counts[]; };

shared uint sub_usable[64];
shared uint sub_no_normal[64];

void main() {
    uint n = pc.width * pc.height;
    uint block = gl_WorkGroupID.x * gl_WorkGroupSize.x * PIXELS_PER_THREAD;
    uint first = block + gl_LocalInvocationIndex * PIXELS_PER_THREAD;
    uint usable = 0u;
    uint no_normal = 0u;
    for (uint k = 0; k < PIXELS_PER_THREAD; ++k) {
        uint i = first + k;
        if (i < n) {
            float z = imageLoad(frame_depth, int(i)).x;
            if (z > 0.0 && z >= DEPTH_MIN && z <= DEPTH_MAX) {
                if (imageLoad(frame_normal, int(i)).x != 0u) {
                    usable |= 1u << k;
                } else {
                    no_normal += 1u;
                }
            }
        }
    }
    uint count = bitCount(usable);
    uint before = subgroupExclusiveAdd(count);
    uint sub_count = subgroupAdd(count);
    uint sub_missing = subgroupAdd(no_normal);
    if (subgroupElect()) {
        sub_usable[gl_SubgroupID] = sub_count;
        sub_no_normal[gl_SubgroupID] = sub_missing;
    }
    barrier();
    for (uint g = 0; g < gl_SubgroupID; ++g) {
        before += sub_usable[g];
    }
    uint o = block + before;
    for (uint k = 0; k < PIXELS_PER_THREAD; ++k) {
        if ((usable & (1u << k)) != 0u) {
            list[o] = first + k;
            o += 1u;
        }
    }
    if (gl_LocalInvocationIndex == 0u) {
        uvec2 total = uvec2(0u);
        for (uint g = 0; g < gl_NumSubgroups; ++g) {
            total += uvec2(sub_usable[g], sub_no_normal[g]);
        }
        counts[gl_WorkGroupID.x] = total;
    }
}
