#version 460
// Stage 11, `views`: the mesh of the accumulated depth rasterised into view i, then its holes
// filled, and the row written into the layout image where it has its own place there
// (side-by-side, per-view, top-bottom). One invocation per pixel row of the view.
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
// side, never the foreground's; the left one on a tie); a run at the border takes its one
// neighbour; a row with no covered pixel at all keeps the camera's own colour with depth 0.
// holes[y] counts the filled pixels of the row.
//
// Measured on lavapipe (640x480, 2 views, load ~10 on 2 cores; the figures are that noisy):
// the hole filling as nested loops over each run took 40-50 ms of 104; two straight passes
// over the row take less, as lavapipe runs every lane through the longest loop. What costs is
// each load and store of a lane (a gather or scatter of 8 rows): the walk reads one texel per
// vertex (views_mesh.comp) and the depth test reads and writes depth and colour as one texel.
#extension GL_GOOGLE_include_directive : require
#include "views.glsl"

layout(local_size_x = 8) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly imageBuffer mesh;
// The view as it is drawn: (depth, colour's 24 bits as an exact float, -, -) per pixel, one
// load and one store per depth test; the host clears it to 0 (no surface). Each pixel of it
// is read three times and written about once, so through texels (measured on lavapipe: a
// texel load is the cheaper read, a storage-buffer store the cheaper write, 3 to 5 times a
// texel store); the outputs, written once, are storage buffers.
layout(set = 0, binding = 1, rgba32f) uniform imageBuffer drawn;
layout(std430, set = 0, binding = 2) writeonly buffer ViewDepth { float view_depth[]; };
layout(std430, set = 0, binding = 3) writeonly buffer ViewColour { uint view_colour[]; };
layout(std430, set = 0, binding = 4) writeonly buffer Holes { uint holes[]; };
// The layout image, for side-by-side (and per-view) and top-bottom: the row goes straight to
// its place there (measured on lavapipe, 640x480, 2 views under load: a layout pass of its
// own took 7 to 10 ms a view); views_over.comp puts the objects over it.
layout(std430, set = 0, binding = 5) writeonly buffer Layout { uint layout_colour[]; };

int W;
int row;

// The depth test at pixel px of this row; `colour` is the 24 bits of a packed sRGB8 colour.
void plot(int px, float z, uint colour) {
    int i = row + px;
    float old = imageLoad(drawn, i).x;
    if (old == 0.0 || z < old) {
        imageStore(drawn, i, vec4(z, float(colour & 0xffffffu), 0.0, 0.0));
    }
}

// The segment between vertices x and x+1 of this row: at depths z0, z1 (inverses iz0, iz1),
// projected to u0, u1.
void draw_segment(float u0, float u1, float z0, float z1, float iz0, float iz1, uint c0, uint c1) {
    float lo = max(min(u0, u1), -1.0);
    float hi = min(max(u0, u1), float(W));
    if (lo > hi) {
        return;
    }
    int p0 = max(int(ceil(lo)), 0);
    int p1 = min(int(floor(hi)), W - 1);
    vec3 a = unpack_srgb8_bytes(c0);
    vec3 b = unpack_srgb8_bytes(c1);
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
            precise float iz = (1.0 - l) * iz0 + l * iz1;
            precise float zi = 1.0 / iz;
            precise float t = (l * iz1) * zi;
            precise vec3 m = a * (1.0 - t) + b * t;
            z = zi;
            c = pack_srgb8_bytes(m);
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
    // *0 is vertex x, *1 vertex x+1; the column beyond the image is no vertex.
    vec4 m0 = imageLoad(mesh, row);
    float c0 = m0.x;
    precise float iz0 = m0.y;
    uint col0 = uint(m0.z);
    uint flags0 = uint(m0.w);
    // A vertex at depth z projects to u' = x - shift / z, computed as x - shift * (1 / z).
    precise float u0 = 0.0 - pc.shift * iz0;
    for (int x = 0; x < W; x++) {
        vec4 m1 = x + 1 < W ? imageLoad(mesh, row + x + 1) : vec4(0.0);
        float c1 = m1.x;
        precise float iz1 = m1.y;
        uint col1 = uint(m1.z);
        precise float u1 = float(x + 1) - pc.shift * iz1;
        if ((flags0 & MESH_POINT) != 0u && u0 == floor(u0) && u0 >= 0.0 && u0 <= float(W - 1)) {
            plot(int(u0), c0, col0);
        }
        if ((flags0 & MESH_SEGMENT) != 0u) {
            draw_segment(u0, u1, c0, c1, iz0, iz1, col0, col1);
        }
        c0 = c1;
        iz0 = iz1;
        col0 = col1;
        flags0 = uint(m1.w);
        u0 = u1;
    }
    // Holes along the row, in two straight passes. Right to left: a hole takes its nearest
    // drawn pixel on the right (its colour, and its depth negated: a hole's mark), -inf when
    // there is none. Left to right: a hole whose nearest drawn pixel on the left is at least
    // as far (or that has none on the right) takes the left one instead; every pixel goes out.
    float rd = -1.0 / 0.0;
    float rc = 0.0;
    for (int x = W - 1; x >= 0; x--) {
        vec4 v = imageLoad(drawn, row + x);
        if (v.x > 0.0) {
            rd = -v.x;
            rc = v.y;
        } else {
            imageStore(drawn, row + x, vec4(rd, rc, 0.0, 0.0));
        }
    }
    int li = layout_index(0, y);
    if (isinf(rd)) {
        // Nothing drawn on the row: the camera's own colour, no surface.
        for (int x = 0; x < W; x++) {
            uint c = uint(imageLoad(mesh, row + x).z) | 0xff000000u;
            view_depth[row + x] = 0.0;
            view_colour[row + x] = c;
            if (li >= 0) {
                layout_colour[li + x] = c;
            }
        }
        holes[y] = uint(W);
        return;
    }
    float ld = 0.0;
    float lc = 0.0;
    uint filled = 0u;
    for (int x = 0; x < W; x++) {
        vec4 v = imageLoad(drawn, row + x);
        vec2 o = v.xy;
        if (v.x > 0.0) {
            ld = v.x;
            lc = v.y;
        } else {
            filled++;
            float r = -v.x;
            o = (ld > 0.0 && (isinf(r) || ld >= r)) ? vec2(ld, lc) : vec2(r, v.y);
        }
        uint c = uint(o.y) | 0xff000000u;
        view_depth[row + x] = o.x;
        view_colour[row + x] = c;
        if (li >= 0) {
            layout_colour[li + x] = c;
        }
    }
    holes[y] = filled;
}
