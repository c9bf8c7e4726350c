#version 460
// Stage 3, `maps`: the intensity of level 0, from the registered sRGB colour. We use the luma
// Y' = 0.299 R' + 0.587 G' + 0.114 B' of the sRGB-encoded values (Rec. 601, as OpenCV's
// cvtColor and Open3D's RGBD odometry), in 0..1: no linearisation, so that dark texture keeps
// its contrast for the photometric term. It stays at the colour's time (tracking_associate.comp
// and accumulate_merge.comp move the points to it).
//
// Each invocation converts 4 consecutive pixels, as one uvec4 load and one vec4 store when
// the image's pixel count is a multiple of 4, word by word otherwise: on lavapipe every load
// or store is a loop over the lanes (measured, 640x480: 0.6 ms against 1.2 ms a pixel per
// invocation).
#extension GL_GOOGLE_include_directive : require
#include "maps.glsl"
#include "colour.glsl"

layout(local_size_x = 64) in;

// Each buffer read or written as words and as aligned groups of 4 (descriptor aliasing).
layout(std430, set = 0, binding = 0) readonly buffer Colour { uint colour[]; };
layout(std430, set = 0, binding = 0) readonly buffer Colour4 { uvec4 colour4[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Intensity { float intensity[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Intensity4 { vec4 intensity4[]; };

float luma(uint rgb8) {
    return dot(unpack_rgb8(rgb8), vec3(0.299, 0.587, 0.114));
}

void main() {
    uint n = pc.width * pc.height;
    uint i = 4u * gl_GlobalInvocationID.x;
    if (i >= n) {
        return;
    }
    if (n % 4u == 0u) {
        uvec4 c = colour4[i / 4u];
        intensity4[i / 4u] = vec4(luma(c.x), luma(c.y), luma(c.z), luma(c.w));
    } else {
        for (uint k = i; k < min(i + 4u, n); ++k) {
            intensity[k] = luma(colour[k]);
        }
    }
}
