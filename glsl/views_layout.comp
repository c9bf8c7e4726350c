#version 460
// Stage 11, `views`: view i's pixels into the layout image, one dispatch per view, one
// invocation per pixel of the view. side-by-side: view i at x offset i W (view 0 leftmost);
// top-bottom: at y offset i H (view 0 on top); interleaved (W x H): pixel (x, y) from view
// (x + floor(slant y)) mod n, or with subpixel its channel c from view
// (3 x + c + floor(slant y)) mod n; anaglyph (W x H): red from view 0, green and blue from
// view 1. Where a layout pixel takes channels from several views, each view's dispatch
// replaces its own channels (the dispatches run in view order, one after the other).
#extension GL_GOOGLE_include_directive : require
#include "views.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32ui) uniform readonly uimageBuffer view_colour;
// Written as a storage buffer: measured on lavapipe, a texel store costs 3 to 5 times a
// storage-buffer store (a texel load is the cheaper read).
layout(std430, set = 0, binding = 1) buffer Layout { uint layout_colour[]; };

// floor(slant y) mod n, in 0..n-1.
uint row_offset(uint y, uint n) {
    float b = floor(pc.slant * float(y));
    float m = b - float(n) * floor(b / float(n));
    return uint(clamp(m, 0.0, float(n - 1u)));
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    uint w = pc.width;
    uint h = pc.height;
    if (p.x >= w || p.y >= h) {
        return;
    }
    uint c = imageLoad(view_colour, int(p.y * w + p.x)).x;
    uint i = pc.view;
    uint n = pc.count;
    if (pc.arrangement == LAYOUT_SIDE_BY_SIDE) {
        layout_colour[p.y * n * w + i * w + p.x] = c;
        return;
    }
    if (pc.arrangement == LAYOUT_TOP_BOTTOM) {
        layout_colour[(i * h + p.y) * w + p.x] = c;
        return;
    }
    // The channels (byte mask) this view gives the layout pixel.
    uint mask = 0u;
    if (pc.arrangement == LAYOUT_INTERLEAVED) {
        uint r = row_offset(p.y, n);
        if (pc.subpixel != 0u) {
            for (uint ch = 0u; ch < 3u; ch++) {
                if ((3u * (p.x % n) + ch + r) % n == i) {
                    mask |= 0xffu << (8u * ch);
                }
            }
        } else if ((p.x % n + r) % n == i) {
            mask = 0xffffffu;
        }
    } else {
        mask = i == 0u ? 0xffu : 0xffff00u;
    }
    uint o = p.y * w + p.x;
    if (mask == 0xffffffu) {
        layout_colour[o] = c | 0xff000000u;
    } else if (mask != 0u) {
        layout_colour[o] = (layout_colour[o] & ~mask & 0xffffffu) | (c & mask) | 0xff000000u;
    }
}
