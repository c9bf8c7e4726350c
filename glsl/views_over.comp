#version 460
// Stage 11, `views`: the objects rendered from view i's camera (their layer, `objects`) over
// that view, in place, and over its pixels in a side-by-side (per-view) or top-bottom layout
// image, which views_raster.comp has already written (interleaved and anaglyph layouts are
// laid out after this, by views_layout.comp, from the views). Dispatched over the box
// [origin, end) of pixels that holds every pixel the objects may cover in the view (their
// screen bounds): the rest of the layer is empty. As composite.comp's objects over the background:
//   image = image (1 - coverage) + the layer's premultiplied colour, in linear RGB;
// where the coverage is 0 the image's byte is kept.
//
// Measured on lavapipe (640x480, 2 views, under load): a composite pass over the whole view
// and a layout pass per view took 17 ms of the stage's 73 with no object in sight.
#extension GL_GOOGLE_include_directive : require
#include "colour.glsl"
#include "views.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly imageBuffer layer;  // rgb premultiplied linear, a coverage
layout(std430, set = 0, binding = 1) buffer ViewColour { uint view_colour[]; };  // sRGB8, packed
layout(std430, set = 0, binding = 2) writeonly buffer Layout { uint layout_colour[]; };

void main() {
    ivec2 o = ivec2(pc.origin & 0xffffu, pc.origin >> 16);
    ivec2 e = ivec2(pc.end & 0xffffu, pc.end >> 16);
    ivec2 p = o + ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= e.x || p.y >= e.y) {
        return;
    }
    int i = p.y * int(pc.width) + p.x;
    vec4 obj = imageLoad(layer, i);
    if (obj.a != 0.0) {
        vec3 lin = srgb_to_linear(unpack_rgb8(view_colour[i]));
        uint c = pack_srgb8(lin * (1.0 - obj.a) + obj.rgb);
        view_colour[i] = c;
        int li = layout_index(p.x, p.y);
        if (li >= 0) {
            layout_colour[li] = c;
        }
    }
}
