#version 460
// Stage 10, `composite`: the shadowed camera image, then the object layer over it.
//   background = camera x factor (in linear RGB; where the factor is exactly 1 the camera's
//                byte itself, so that an unshadowed pixel is untouched);
//   composite  = background (1 - coverage) + the layer's premultiplied colour; where the
//                coverage is 0 the background's byte.
// The layer is depth-tested and anti-aliased already (`objects`). One invocation per pixel,
// one pass. The background is kept in its own buffer: `views` meshes it.
#extension GL_GOOGLE_include_directive : require
#include "colour.glsl"
#include "composite.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, r32ui) uniform readonly uimageBuffer camera;  // sRGB8, packed
layout(set = 0, binding = 1, r32f) uniform readonly imageBuffer factor;    // shadow factor
layout(set = 0, binding = 2, rgba32f) uniform readonly imageBuffer layer;  // rgb premultiplied linear, a coverage
layout(std430, set = 0, binding = 3) writeonly buffer Background { uint background[]; };
layout(std430, set = 0, binding = 4) writeonly buffer Composite { uint composite[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.width * pc.height) {
        return;
    }
    uint cam = imageLoad(camera, int(i)).x;
    float f = imageLoad(factor, int(i)).x;
    vec4 obj = imageLoad(layer, int(i));
    if (f == 1.0 && obj.a == 0.0) {
        // Most pixels: neither shadowed nor covered (no transfer function to evaluate).
        background[i] = cam;
        composite[i] = cam;
        return;
    }
    vec3 lin = srgb_to_linear(unpack_rgb8(cam)) * f;
    uint bg = f == 1.0 ? cam : pack_srgb8(lin);
    background[i] = bg;
    composite[i] = obj.a == 0.0 ? bg : pack_srgb8(lin * (1.0 - obj.a) + obj.rgb);
}
