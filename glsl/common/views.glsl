// Stage 11, `views`: push constants of the views_*.comp kernels, and the helpers they use; twin of `abi::views` in Rust (src/abi/views.rs).
layout(push_constant, std430) uniform ViewsPush {
    uint width;     // pixels of one view (the camera's)
    uint height;    // pixels
    float shift;    // fx * s_i, pixel metres: a point at depth z moves by -shift / z pixels along x
    float jump;     // a triangle is dropped when max - min > jump * min of its depths
    uint view;      // this dispatch's view i
    uint count;     // n views
    uint arrangement; // LAYOUT_* below (per-view lays out as side-by-side)
    uint subpixel;  // interleaved: 1 = the view is chosen per colour sub-pixel
    float slant;    // interleaved: view offset per row
    uint origin;    // views_over.comp: the first pixel of its box, x | y << 16
    uint end;       // views_over.comp: one past its last pixel, x | y << 16
} pc;

const uint LAYOUT_SIDE_BY_SIDE = 0u;
const uint LAYOUT_TOP_BOTTOM = 1u;
const uint LAYOUT_INTERLEAVED = 2u;
const uint LAYOUT_ANAGLYPH = 3u;

// The depths (m) a mesh vertex may have; others count as missing. The host clamps |shift| to
// MAX_SHIFT, so that shift / z is finite for every vertex.
const float MIN_DEPTH = 1e-6;
const float MAX_DEPTH = 1e6;
const float MAX_SHIFT = 1e30;

// views_mesh.comp's flags of a vertex.
const uint MESH_POINT = 1u;
const uint MESH_SEGMENT = 2u;

// A packed sRGB8 colour (RGBA8, r in the low byte) as 0..255 floats.
vec3 unpack_srgb8_bytes(uint c) {
    return vec3(float(c & 0xffu), float((c >> 8) & 0xffu), float((c >> 16) & 0xffu));
}

// 0..255 floats to a packed sRGB8 colour, rounded half up, alpha 255.
uint pack_srgb8_bytes(vec3 c) {
    uvec3 q = uvec3(clamp(floor(c + 0.5), vec3(0.0), vec3(255.0)));
    return q.r | (q.g << 8) | (q.b << 16) | 0xff000000u;
}

// Where pixel (x, y) of view pc.view goes in a side-by-side (also per-view's) or top-bottom
// layout image; -1 for the others (interleaved, anaglyph: views_layout.comp lays them out).
int layout_index(int x, int y) {
    int w = int(pc.width);
    if (pc.arrangement == LAYOUT_SIDE_BY_SIDE) {
        return (y * int(pc.count) + int(pc.view)) * w + x;
    }
    if (pc.arrangement == LAYOUT_TOP_BOTTOM) {
        return (int(pc.view) * int(pc.height) + y) * w + x;
    }
    return -1;
}
