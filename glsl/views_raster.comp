#version 460
// Stage 11, `views`: the mesh of the accumulated depth rasterised into view i, then its holes
// filled. One invocation per pixel row of the view.
//
// Mesh: a vertex per valid pixel (x, y) at its depth, two triangles per 2x2 quad,
// T1 = (x, y), (x+1, y), (x, y+1) and T2 = (x+1, y), (x+1, y+1), (x, y+1); a triangle is
// dropped when a vertex is missing or max - min > jump * min of its depths.
// View i's camera is the camera moved by s_i along its own x, so a vertex at depth z moves to
// u' = u - fx s_i / z on its own row v. Pixel centres lie on integer coordinates, so a
// triangle meets pixel row y only along its edge on that row (or at one vertex): row y is the
// segments between horizontal neighbours (x, y)-(x+1, y) that a kept T1(x, y) or T2(x, y-1)
// holds, and the vertices that a kept T1(x, y-1) or T2(x-1, y) touches with just one vertex.
// A segment covers the pixel centres within [min u', max u'] (closed: a shared vertex is
// covered by both neighbours with the same value); depth and colour are interpolated
// perspective-correctly (1/z linear in the view), the colour in sRGB8 units as the source
// image's texture. The depth test keeps the nearest, the first on a tie: walking the row in
// order makes it exact and deterministic without atomics.
//
// Holes (pixels no triangle covers: disoccluded by the shift, missing depth, the border) take
// the colour and depth of the farther of their run's two neighbours on the row (the background
// side, never the foreground's); a run at the border takes its one neighbour; a row with no
// covered pixel at all keeps the camera's own colour with depth 0. holes[y] counts the filled
// pixels of the row.
#extension GL_GOOGLE_include_directive : require
#include "views.glsl"

layout(local_size_x = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
layout(set = 0, binding = 1, r32ui) uniform readonly uimageBuffer background;
layout(set = 0, binding = 2, r32f) uniform imageBuffer view_depth;
layout(set = 0, binding = 3, r32ui) uniform uimageBuffer view_colour;
layout(std430, set = 0, binding = 4) writeonly buffer Holes { uint holes[]; };

int W;
int row;

// The depth of pixel (x, y), 0 when missing or outside the image. Depths outside
// [MIN_DEPTH, MAX_DEPTH] count as missing (and NaN fails both tests), so that shift / z stays
// finite.
float depth_at(int x, int y) {
    if (x < 0 || y < 0 || x >= W || y >= int(pc.height)) {
        return 0.0;
    }
    float d = imageLoad(depth, y * W + x).x;
    return (d >= MIN_DEPTH && d <= MAX_DEPTH) ? d : 0.0;
}

// Whether a triangle with vertex depths a, b, c is kept (none missing, no jump).
bool kept(float a, float b, float c) {
    float lo = min(a, min(b, c));
    float hi = max(a, max(b, c));
    precise float spread = hi - lo;
    precise float limit = pc.jump * lo;
    return lo > 0.0 && spread <= limit;
}

// The depth test at pixel px of this row.
void plot(int px, float z, uint colour) {
    int i = row + px;
    float old = imageLoad(view_depth, i).x;
    if (old == 0.0 || z < old) {
        imageStore(view_depth, i, vec4(z));
        imageStore(view_colour, i, uvec4(colour));
    }
}

// Vertex x of this row at depth z, alone on the row: it covers a pixel only on its centre.
void draw_point(int x, float z, uint colour) {
    precise float u = float(x) - pc.shift / z;
    if (u == floor(u) && u >= 0.0 && u <= float(W - 1)) {
        plot(int(u), z, colour);
    }
}

// The segment between vertices x and x+1 of this row.
void draw_segment(int x, float z0, float z1, uint c0, uint c1) {
    precise float u0 = float(x) - pc.shift / z0;
    precise float u1 = float(x + 1) - pc.shift / z1;
    float lo = max(min(u0, u1), -1.0);
    float hi = min(max(u0, u1), float(W));
    if (lo > hi) {
        return;
    }
    int p0 = max(int(ceil(lo)), 0);
    int p1 = min(int(floor(hi)), W - 1);
    vec3 a = unpack_srgb8(c0);
    vec3 b = unpack_srgb8(c1);
    precise float du = u1 - u0;
    for (int px = p0; px <= p1; px++) {
        precise float l = du == 0.0 ? (z0 <= z1 ? 0.0 : 1.0) : (float(px) - u0) / du;
        l = clamp(l, 0.0, 1.0);
        float z;
        uint c;
        if (l == 0.0) {
            z = z0;
            c = c0;
        } else if (l == 1.0) {
            z = z1;
            c = c1;
        } else {
            precise float iz = (1.0 - l) / z0 + l / z1;
            precise float zi = 1.0 / iz;
            precise float t = (l / z1) / iz;
            precise vec3 m = a * (1.0 - t) + b * t;
            z = zi;
            c = pack_srgb8(m);
        }
        plot(px, z, c);
    }
}

void main() {
    int y = int(gl_GlobalInvocationID.x);
    if (y >= int(pc.height)) {
        return;
    }
    W = int(pc.width);
    row = y * W;
    for (int x = 0; x < W; x++) {
        imageStore(view_depth, row + x, vec4(0.0));
    }
    // A sliding window: a = row y-1, c = row y, b = row y+1; *0 at x, *1 at x+1, bm at x-1.
    float a0 = depth_at(0, y - 1);
    float c0 = depth_at(0, y);
    float bm = 0.0;
    float b0 = depth_at(0, y + 1);
    uint col0 = imageLoad(background, row).x;
    for (int x = 0; x < W; x++) {
        float a1 = depth_at(x + 1, y - 1);
        float c1 = depth_at(x + 1, y);
        uint col1 = x + 1 < W ? imageLoad(background, row + x + 1).x : 0u;
        if (c0 > 0.0) {
            // T1(x, y-1) = (x, y-1), (x+1, y-1), (x, y); T2(x-1, y) = (x, y), (x, y+1), (x-1, y+1).
            if (kept(a0, a1, c0) || kept(c0, b0, bm)) {
                draw_point(x, c0, col0);
            }
            // T1(x, y) = (x, y), (x+1, y), (x, y+1); T2(x, y-1) = (x+1, y-1), (x+1, y), (x, y).
            if (c1 > 0.0 && (kept(c0, c1, b0) || kept(a1, c1, c0))) {
                draw_segment(x, c0, c1, col0, col1);
            }
        }
        a0 = a1;
        c0 = c1;
        bm = b0;
        b0 = depth_at(x + 1, y + 1);
        col0 = col1;
    }
    // Holes along the row, each run from its farther neighbour.
    uint filled = 0u;
    int x = 0;
    while (x < W) {
        if (imageLoad(view_depth, row + x).x > 0.0) {
            x++;
            continue;
        }
        int first = x;
        while (x < W && imageLoad(view_depth, row + x).x == 0.0) {
            x++;
        }
        int last = x - 1;
        float dl = first > 0 ? imageLoad(view_depth, row + first - 1).x : 0.0;
        float dr = last < W - 1 ? imageLoad(view_depth, row + last + 1).x : 0.0;
        filled += uint(last - first + 1);
        if (dl > 0.0 || dr > 0.0) {
            int src = row + (dl >= dr ? first - 1 : last + 1);
            float d = imageLoad(view_depth, src).x;
            uint c = imageLoad(view_colour, src).x;
            for (int p = first; p <= last; p++) {
                imageStore(view_depth, row + p, vec4(d));
                imageStore(view_colour, row + p, uvec4(c));
            }
        } else {
            for (int p = first; p <= last; p++) {
                imageStore(view_colour, row + p, uvec4(imageLoad(background, row + p).x));
            }
        }
    }
    holes[y] = filled;
}
