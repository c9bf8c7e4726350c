#version 460
// Stage 2, `bilateral`: the missing-aware, edge-preserving depth filter (Tomasi & Manduchi
// 1998, the paper's [18]). Taps: the disc of radius RADIUS (29 taps for 3, as OpenCV's d = 7).
// A neighbour that is missing, outside the image, or more than 3 sigma_range away in depth gets
// no weight; a missing centre stays missing.
//
// The default radius (3). Each invocation filters a strip 4 pixels wide and ROWS rows tall,
// walking down it with the last 4 rows of the window (10 depths each: the strip and 3 on each
// side) in registers, so each depth is read once per strip instead of 21 times per pixel. The
// weight of a pair of pixels is symmetric (same |dz|, same distance), so it is computed once,
// from the upper (or left) pixel, and counted for both: the 28 neighbours of a pixel cost 14
// exponentials, plus the few pairs whose lower pixel's partner is outside the strip. Rows below
// the current one receive their share in accumulators that move up with the window. The sums
// are of w * dz (the result is centre + sum w dz / sum w), so a pair's two terms are one
// product with opposite signs.
//
// Measured on lavapipe (2 cores, tum_fr1 depth, per dispatch, medians, relative to the
// previous kernel of 4 pixels per invocation, each row of the window read as 12 texels:
// 1.0): the strip walk without pair sharing 0.85; with pair sharing 0.60 to 0.66; with a
// shared-memory tile and its halo (one barrier per workgroup) the previous kernel is 2.4x
// slower (on lavapipe a shared-memory load is a loop over the lanes); reading depth through a
// 2D storage image: 0.87 for the previous kernel, no change (1.00) for this one. See
// ci/bench/README.md for the comparison with OpenCV.
#extension GL_GOOGLE_include_directive : require
#include "bilateral.glsl"

layout(local_size_x = 8, local_size_y = 1) in;
layout(constant_id = 0) const int RADIUS = 3;
// Rows per invocation (the host's `ROWS_PER_INVOCATION`).
layout(constant_id = 1) const int ROWS = 32;

// Read through a storage texel buffer: on lavapipe an imageLoad is a gather, a storage-buffer
// load a loop over the lanes.
layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer raw;
// Written as words, or as one aligned vec4 when the width is a multiple of 4 (descriptor
// aliasing): on lavapipe each store is a loop over the lanes.
layout(std430, set = 0, binding = 1) writeonly buffer Filtered { float filtered[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Filtered4 { vec4 filtered4[]; };

// A missing or outside depth is read as this: further than the cutoff from any depth, so the
// cutoff test alone gives it no weight (its weight is exactly 0, so 0 * dz adds nothing).
const float MISSING = -1e10;

float present(float z) {
    return z > 0.0 ? z : MISSING;
}

float fetch(int x, int y) {
    bool inside = x >= 0 && x < int(pc.width) && y >= 0 && y < int(pc.height);
    return present(inside ? imageLoad(raw, y * int(pc.width) + x).x : 0.0);
}

// The weight of a neighbour dz away in depth and at squared distance r2 pixels:
// exp(r2 ks + dz^2 kr) as one exp2 (the coefficients are in log2 units), 0 beyond the cutoff.
vec4 weight(vec4 dz, float r2) {
    vec4 w = exp2(dz * dz * pc.range_coeff + r2 * pc.space_coeff);
    return mix(vec4(0.0), w, lessThanEqual(abs(dz), vec4(pc.range_cutoff)));
}

// Columns -3..6 of a strip's row: l.yzw = -3..-1, m = 0..3, r.xyz = 4..6.
struct Row {
    vec4 l;
    vec4 m;
    vec4 r;
};

Row load_row(int x0, int y, bool x_interior) {
    Row w;
    if (x_interior && y >= 0 && y < int(pc.height)) {
        int i = y * int(pc.width) + x0;
        w.l = vec4(0.0, present(imageLoad(raw, i - 3).x), present(imageLoad(raw, i - 2).x),
                   present(imageLoad(raw, i - 1).x));
        w.m = vec4(present(imageLoad(raw, i).x), present(imageLoad(raw, i + 1).x),
                   present(imageLoad(raw, i + 2).x), present(imageLoad(raw, i + 3).x));
        w.r = vec4(present(imageLoad(raw, i + 4).x), present(imageLoad(raw, i + 5).x),
                   present(imageLoad(raw, i + 6).x), 0.0);
    } else {
        w.l = vec4(0.0, fetch(x0 - 3, y), fetch(x0 - 2, y), fetch(x0 - 1, y));
        w.m = vec4(fetch(x0, y), fetch(x0 + 1, y), fetch(x0 + 2, y), fetch(x0 + 3, y));
        w.r = vec4(fetch(x0 + 4, y), fetch(x0 + 5, y), fetch(x0 + 6, y), 0.0);
    }
    return w;
}

// Columns dx..dx+3 of a row (|dx| <= 3; dx is a constant once inlined).
vec4 window(Row w, int dx) {
    if (dx == -3) return vec4(w.l.yzw, w.m.x);
    if (dx == -2) return vec4(w.l.zw, w.m.xy);
    if (dx == -1) return vec4(w.l.w, w.m.xyz);
    if (dx == 1) return vec4(w.m.yzw, w.r.x);
    if (dx == 2) return vec4(w.m.zw, w.r.xy);
    if (dx == 3) return vec4(w.m.w, w.r.xyz);
    return w.m;
}

// Lane k: a[k - dx] where 0 <= k - dx < 4, else p[k] (|dx| <= 3).
vec4 shift_in(vec4 a, vec4 p, int dx) {
    if (dx == 1) return vec4(p.x, a.xyz);
    if (dx == 2) return vec4(p.xy, a.xy);
    if (dx == 3) return vec4(p.xyz, a.x);
    if (dx == -1) return vec4(a.yzw, p.w);
    if (dx == -2) return vec4(a.zw, p.zw);
    if (dx == -3) return vec4(a.w, p.yzw);
    return a;
}

// The pairs (column k of row a, column k + dx of row b), at squared distance r2: each weight
// goes to a's sums (sa, sa_dz) and to b's (sb, sb_dz). b's pixels whose partner in row a is
// outside the strip get theirs from `p` (only those lanes are used; the rest is dead code).
void pair(Row a, Row b, int dx, float r2, inout vec4 sa, inout vec4 sa_dz, inout vec4 sb,
          inout vec4 sb_dz) {
    vec4 dz = window(b, dx) - a.m;
    vec4 w = weight(dz, r2);
    vec4 wdz = w * dz;
    sa += w;
    sa_dz += wdz;
    vec4 dn = window(a, -dx) - b.m;
    vec4 p = weight(dn, r2);
    sb += shift_in(w, p, dx);
    sb_dz += shift_in(-wdz, p * dn, dx);
}

// pair() within one row.
void pair_in_row(Row a, int dx, float r2, inout vec4 s, inout vec4 s_dz) {
    vec4 sb = vec4(0.0);
    vec4 sb_dz = vec4(0.0);
    pair(a, a, dx, r2, s, s_dz, sb, sb_dz);
    s += sb;
    s_dz += sb_dz;
}

// The filtered row y of the strip from its sums (the centre's weight, 1, included).
void store(int x0, int y, vec4 centre, vec4 s, vec4 s_dz) {
    vec4 result = mix(vec4(0.0), centre + s_dz / s, greaterThan(centre, vec4(0.0)));
    int base = y * int(pc.width) + x0;
    if (pc.width % 4u == 0u) {
        filtered4[base / 4] = result;
    } else {
        for (int k = 0; k < 4 && x0 + k < int(pc.width); ++k) {
            filtered[base + k] = result[k];
        }
    }
}

// Any other radius: each pixel's taps read one by one.
void any_radius(int x0, int y0, int y_end) {
    for (int y = y0; y < y_end; ++y) {
        vec4 centre = vec4(fetch(x0, y), fetch(x0 + 1, y), fetch(x0 + 2, y), fetch(x0 + 3, y));
        vec4 s = vec4(1.0);
        vec4 s_dz = vec4(0.0);
        for (int dy = -RADIUS; dy <= RADIUS; ++dy) {
            for (int dx = -RADIUS; dx <= RADIUS; ++dx) {
                int r2 = dx * dx + dy * dy;
                if (r2 > 0 && r2 <= RADIUS * RADIUS) {
                    vec4 z = vec4(fetch(x0 + dx, y + dy), fetch(x0 + dx + 1, y + dy),
                                  fetch(x0 + dx + 2, y + dy), fetch(x0 + dx + 3, y + dy));
                    vec4 dz = z - centre;
                    vec4 w = weight(dz, float(r2));
                    s += w;
                    s_dz += w * dz;
                }
            }
        }
        store(x0, y, centre, s, s_dz);
    }
}

void main() {
    int x0 = int(gl_GlobalInvocationID.x) * 4;
    int y0 = int(gl_GlobalInvocationID.y) * ROWS;
    if (x0 >= int(pc.width) || y0 >= int(pc.height)) {
        return;
    }
    int y_end = min(y0 + ROWS, int(pc.height));
    if (RADIUS != 3) {
        any_radius(x0, y0, y_end);
        return;
    }
    bool x_interior = x0 >= 4 && x0 + 8 <= int(pc.width);
    // Rows y .. y+3 of the window, and the sums of rows y .. y+3 so far.
    Row w0 = load_row(x0, y0 - 3, x_interior);
    Row w1 = load_row(x0, y0 - 2, x_interior);
    Row w2 = load_row(x0, y0 - 1, x_interior);
    Row w3 = load_row(x0, y0, x_interior);
    vec4 s0 = vec4(0.0), s0_dz = vec4(0.0), s1 = vec4(0.0), s1_dz = vec4(0.0);
    vec4 s2 = vec4(0.0), s2_dz = vec4(0.0), s3 = vec4(0.0), s3_dz = vec4(0.0);
    // From 3 rows above the strip: their pairs with the strip's first rows.
    for (int y = y0 - 3; y < y_end; ++y) {
        // The half of the disc below and right of the centre: (1..3, 0), (-2..2, 1),
        // (-2..2, 2), (0, 3); the centre's own weight is exp(0) = 1.
        s0 += 1.0;
        pair_in_row(w0, 1, 1.0, s0, s0_dz);
        pair_in_row(w0, 2, 4.0, s0, s0_dz);
        pair_in_row(w0, 3, 9.0, s0, s0_dz);
        pair(w0, w1, -2, 5.0, s0, s0_dz, s1, s1_dz);
        pair(w0, w1, -1, 2.0, s0, s0_dz, s1, s1_dz);
        pair(w0, w1, 0, 1.0, s0, s0_dz, s1, s1_dz);
        pair(w0, w1, 1, 2.0, s0, s0_dz, s1, s1_dz);
        pair(w0, w1, 2, 5.0, s0, s0_dz, s1, s1_dz);
        pair(w0, w2, -2, 8.0, s0, s0_dz, s2, s2_dz);
        pair(w0, w2, -1, 5.0, s0, s0_dz, s2, s2_dz);
        pair(w0, w2, 0, 4.0, s0, s0_dz, s2, s2_dz);
        pair(w0, w2, 1, 5.0, s0, s0_dz, s2, s2_dz);
        pair(w0, w2, 2, 8.0, s0, s0_dz, s2, s2_dz);
        pair(w0, w3, 0, 9.0, s0, s0_dz, s3, s3_dz);
        // Row y has all its pairs now: those with the rows above came in s1..s3 earlier.
        if (y >= y0) {
            store(x0, y, w0.m, s0, s0_dz);
        }
        s0 = s1;
        s0_dz = s1_dz;
        s1 = s2;
        s1_dz = s2_dz;
        s2 = s3;
        s2_dz = s3_dz;
        s3 = vec4(0.0);
        s3_dz = vec4(0.0);
        w0 = w1;
        w1 = w2;
        w2 = w3;
        w3 = load_row(x0, y + 4, x_interior);
    }
}
