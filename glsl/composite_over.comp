#version 460
// Stage 10, `composite`, over a view (`views` calls it per view): the object layer over an
// image already shadowed (a view's mesh of the shadowed background), in place:
//   image = image (1 - coverage) + the layer's premultiplied colour, in linear RGB;
// where the coverage is 0 the image's byte is kept.
#extension GL_GOOGLE_include_directive : require
#include "colour.glsl"
#include "composite.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly imageBuffer layer;  // rgb premultiplied linear, a coverage
layout(std430, set = 0, binding = 1) buffer Image { uint image[]; };       // sRGB8, packed

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.width * pc.height) {
        return;
    }
    vec4 obj = imageLoad(layer, int(i));
    if (obj.a != 0.0) {
        vec3 lin = srgb_to_linear(unpack_rgb8(image[i]));
        image[i] = pack_srgb8(lin * (1.0 - obj.a) + obj.rgb);
    }
}
