#version 460
// Stage 3, `maps`: the intensity of level 0, from the registered sRGB colour. We use the luma
// Y' = 0.299 R' + 0.587 G' + 0.114 B' of the sRGB-encoded values (Rec. 601, as OpenCV's
// cvtColor and Open3D's RGBD odometry), in 0..1: no linearisation, so that dark texture keeps
// its contrast for the photometric term. It stays at the colour's time (tracking_associate.comp
// and accumulate_merge.comp move the points to it).
#extension GL_GOOGLE_include_directive : require
#include "maps.glsl"
#include "colour.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32ui) uniform readonly uimageBuffer colour;
layout(std430, set = 0, binding = 1) writeonly buffer Intensity { float intensity[]; };

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint i = p.y * pc.width + p.x;
    intensity[i] = dot(unpack_rgb8(imageLoad(colour, int(i)).x), vec3(0.299, 0.587, 0.114));
}
