#version 460
// Stage 2, `bilateral`: the missing-aware, edge-preserving depth filter (Tomasi & Manduchi
// 1998, the paper's [18]). Taps: the disc of radius RADIUS (29 taps for 3, as OpenCV's d = 7).
// A neighbour that is missing, outside the image, or more than 3 sigma_range away in depth gets
// no weight; a missing centre stays missing.
//
// The default radius (3). Each invocation filters a strip 8 pixels wide and ROWS rows tall,
// walking down it with the last 4 rows of the window (14 depths each: the strip and 3 on each
// side) in registers, so each depth is read once per strip instead of 21 times per pixel. The
// weight of a pair of pixels is symmetric (same |dz|, same distance), so it is computed once,
// from the upper (or left) pixel, and counted for both: the 28 neighbours of a pixel cost 14
// exponentials, plus the few pairs whose lower pixel's partner is outside the strip. Rows below
// the current one receive their share in sums that move up with the window. The sums are of
// w * dz (the result is centre + sum w dz / sum w), so a pair's two terms are one product with
// opposite signs.
//
// Measured on lavapipe (2 cores shared with other jobs, tum_fr1 depth, per dispatch, median of
// the per-frame ratios to the previous kernel, which filtered 4 pixels per invocation and read
// each row of its window as 12 texels: 1.0): the strip walk alone 0.74 to 0.85; 4-pixel strips
// with pair sharing 0.42 to 0.6; 8-pixel strips 0.85 of that. A shared-memory tile with its
// halo (one barrier per workgroup) made the previous kernel 2.6 to 3.2x slower (on lavapipe a
// shared-memory load is a loop over the lanes); depth read through a 2D storage image: 0.87 for
// the previous kernel, no change for the strips (loads are no longer what costs). A first
// hand-written exp2 without the clamp, and the cutoff tested on dz^2, were no faster then; nor
// was packing the weights of the pixels whose partner lies outside the strip (18 of the 44
// lanes those pairs compute) into 4.5 vec4s (tum_fr1, 6 runs each, quiet machine: median
// 3.03 ms before, 3.16 after): llvmpipe computes a vec4 component by component, so the unused
// lanes cost nothing.
//
// 2026-12-24, on a 2-core AMD EPYC (lavapipe 256-bit; other jobs on the cores, load 1.5 to 4),
// each kernel's SPIR-V loaded by one process and alternated with the one before, 20 dispatches
// per submit timed by the host, 60 to 100 rounds over 6 depth frames, medians: removing exp2
// made the kernel 0.58 of its time, the cutoff mask 0.86, so weight() was most of it. weight()
// now evaluates 2^x itself (degree-5 polynomial, 2^n added to the exponent bits, no clamp):
// 0.86 to 0.90 (1.02 in one short run); with the cutoff on dz^2 (the same test, bit-identical
// output) 0.865; with the spatial factor in the polynomial's coefficients instead of added to
// x, 0.94 and 0.97 of that: in all 0.86 and 0.85 of the kernel before on tum_fr1 and
// tum_fr3_teddy (3.89 -> 3.33 ms and 3.85 -> 3.28 ms at load 2.8; 0.83 to 0.99, median 0.87,
// in three more runs of each at load 2.7 to 3.5). No faster: a degree-6 polynomial (0.95 to
// 0.99 against 0.86 to 0.90), the polynomial split in even and odd terms (1.01), the walk
// unrolled by 4 rows (no rotation of the sums; 1.19), 160 or 480 rows (within 3 %); the strip
// written as float arrays with loops (bit-identical, 2.7x slower: the arrays are not kept in
// registers). Wider strips would only save part of the pairs recomputed at the strips' edges,
// which cost 5 % in all (measured by dropping them). Against OpenCV: see ci/bench/README.md.
#extension GL_GOOGLE_include_directive : require
#include "bilateral.glsl"

layout(local_size_x = 8, local_size_y = 1) in;
layout(constant_id = 0) const int RADIUS = 3;
// Rows per invocation (the host's `ROWS_PER_INVOCATION`).
layout(constant_id = 1) const int ROWS = 240;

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

// The spatial factor of the taps at squared distance r2 pixels, exp(-r2 / 2 sigma_space^2), and
// no smaller than 2^-100 (7.9e-31): weight() adds to the exponent of its product with a
// polynomial, which must stay a normal number. Beside the centre's weight of 1, a weight under
// 2^-100 moves the result far less than its f32 rounding.
float spatial(float r2) {
    return max(exp2(r2 * pc.space_coeff), 7.8886091e-31);
}

// The weight of a neighbour dz away in depth, times the spatial factor s, 0 beyond the cutoff.
// exp(dz^2 / -2 sigma_range^2) as 2^x, x = dz^2 range_coeff (log2 units): x = n + f, n an
// integer, |f| <= 1/2; 2^f from the degree-5 minimax polynomial of 2^f on [-1/2, 1/2]
// (relative error 7.5e-8; with f32 rounding at most 2.4e-7 over x in [-7, 0], about as
// lavapipe's own exp2, a degree-5 polynomial on [0, 1) after a clamp), its coefficients scaled
// by s; 2^n added to the exponent bits. Within the cutoff x >= -4.5 log2(e) = -6.5 whatever
// the sigmas, so n >= -7; beyond it (missing depths included: x down to -1e23) the value is
// garbage and dropped by the mask. The cutoff |dz| <= cutoff is tested as dz^2 <= cutoff^2
// (both rounded to f32): the same test for every f32 dz, since rounding keeps order and the
// square of the next float above the cutoff rounds above the cutoff's (checked for every f32
// cutoff from 1e-4 m to 10 m).
vec4 weight(vec4 dz, float s) {
    vec4 dz2 = dz * dz;
    vec4 x = dz2 * pc.range_coeff;
    vec4 n = roundEven(x);
    vec4 f = x - n;
    vec4 p = (((((s * 1.3276472e-3) * f + s * 9.6755410e-3) * f + s * 5.5507131e-2) * f +
               s * 2.4022120e-1) * f + s * 6.9314694e-1) * f + s * 1.0000001;
    vec4 w = intBitsToFloat(floatBitsToInt(p) + (ivec4(n) << 23));
    return mix(vec4(0.0), w, lessThanEqual(dz2, vec4(pc.range_cutoff * pc.range_cutoff)));
}

// Columns -3..10 of a strip's row (the strip is 0..7).
struct Row {
    vec4 l;   // .yzw: columns -3..-1
    vec4 m0;  // 0..3
    vec4 m1;  // 4..7
    vec4 r;   // .xyz: 8..10
};

// The sums of the weights (s) and of weight * dz (z) of a row of the strip, columns 0..3 and 4..7.
struct Sums {
    vec4 s0, s1, z0, z1;
};

Row load_row(int x0, int y, bool x_interior) {
    Row w;
    if (x_interior && y >= 0 && y < int(pc.height)) {
        int i = y * int(pc.width) + x0;
        w.l = vec4(0.0, present(imageLoad(raw, i - 3).x), present(imageLoad(raw, i - 2).x),
                   present(imageLoad(raw, i - 1).x));
        w.m0 = vec4(present(imageLoad(raw, i).x), present(imageLoad(raw, i + 1).x),
                    present(imageLoad(raw, i + 2).x), present(imageLoad(raw, i + 3).x));
        w.m1 = vec4(present(imageLoad(raw, i + 4).x), present(imageLoad(raw, i + 5).x),
                    present(imageLoad(raw, i + 6).x), present(imageLoad(raw, i + 7).x));
        w.r = vec4(present(imageLoad(raw, i + 8).x), present(imageLoad(raw, i + 9).x),
                   present(imageLoad(raw, i + 10).x), 0.0);
    } else {
        w.l = vec4(0.0, fetch(x0 - 3, y), fetch(x0 - 2, y), fetch(x0 - 1, y));
        w.m0 = vec4(fetch(x0, y), fetch(x0 + 1, y), fetch(x0 + 2, y), fetch(x0 + 3, y));
        w.m1 = vec4(fetch(x0 + 4, y), fetch(x0 + 5, y), fetch(x0 + 6, y), fetch(x0 + 7, y));
        w.r = vec4(fetch(x0 + 8, y), fetch(x0 + 9, y), fetch(x0 + 10, y), 0.0);
    }
    return w;
}

// Columns s..s+3 of a row (-3 <= s <= 7; s is a constant once inlined, as are dx below).
vec4 window(Row w, int s) {
    if (s == -3) return vec4(w.l.yzw, w.m0.x);
    if (s == -2) return vec4(w.l.zw, w.m0.xy);
    if (s == -1) return vec4(w.l.w, w.m0.xyz);
    if (s == 0) return w.m0;
    if (s == 1) return vec4(w.m0.yzw, w.m1.x);
    if (s == 2) return vec4(w.m0.zw, w.m1.xy);
    if (s == 3) return vec4(w.m0.w, w.m1.xyz);
    if (s == 4) return w.m1;
    if (s == 5) return vec4(w.m1.yzw, w.r.x);
    if (s == 6) return vec4(w.m1.zw, w.r.xy);
    return vec4(w.m1.w, w.r.xyz);
}

// Lanes s..s+3 of (lo, hi) (0 <= s <= 4).
vec4 lanes(vec4 lo, vec4 hi, int s) {
    if (s == 1) return vec4(lo.yzw, hi.x);
    if (s == 2) return vec4(lo.zw, hi.xy);
    if (s == 3) return vec4(lo.w, hi.xyz);
    if (s == 4) return hi;
    return lo;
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

// The pairs (column k of row a, column k + dx of row b), of spatial factor s: each weight
// goes to a's sums and, with -dz, to b's. b's pixels whose partner in row a is left (dx > 0) or
// right (dx < 0) of the strip get theirs from `p` (only those lanes are used; the rest is dead
// code).
void pair(Row a, Row b, int dx, float s, inout Sums sa, inout Sums sb) {
    vec4 dz0 = window(b, dx) - a.m0;
    vec4 dz1 = window(b, 4 + dx) - a.m1;
    vec4 w0 = weight(dz0, s);
    vec4 w1 = weight(dz1, s);
    vec4 wdz0 = w0 * dz0;
    vec4 wdz1 = w1 * dz1;
    sa.s0 += w0;
    sa.s1 += w1;
    sa.z0 += wdz0;
    sa.z1 += wdz1;
    if (dx > 0) {
        vec4 dn = window(a, -dx) - b.m0;
        vec4 p = weight(dn, s);
        sb.s0 += shift_in(w0, p, dx);
        sb.z0 += shift_in(-wdz0, p * dn, dx);
        sb.s1 += lanes(w0, w1, 4 - dx);
        sb.z1 -= lanes(wdz0, wdz1, 4 - dx);
    } else if (dx < 0) {
        sb.s0 += lanes(w0, w1, -dx);
        sb.z0 -= lanes(wdz0, wdz1, -dx);
        vec4 dn = window(a, 4 - dx) - b.m1;
        vec4 p = weight(dn, s);
        sb.s1 += shift_in(w1, p, dx);
        sb.z1 += shift_in(-wdz1, p * dn, dx);
    } else {
        sb.s0 += w0;
        sb.s1 += w1;
        sb.z0 -= wdz0;
        sb.z1 -= wdz1;
    }
}

// pair() within one row (GLSL copies inout arguments back one after the other, so one Sums
// cannot be passed as both).
void pair_in_row(Row a, int dx, float s, inout Sums sums) {
    Sums sb = Sums(vec4(0.0), vec4(0.0), vec4(0.0), vec4(0.0));
    pair(a, a, dx, s, sums, sb);
    sums.s0 += sb.s0;
    sums.s1 += sb.s1;
    sums.z0 += sb.z0;
    sums.z1 += sb.z1;
}

// Writes pixels x0..x0+3 of row y from their sums (the centre's weight, 1, included).
void store4(int x0, int y, vec4 centre, vec4 s, vec4 s_dz) {
    if (x0 >= int(pc.width)) return;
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

// Any other radius: each pixel's taps read one by one, 4 pixels at a time.
void any_radius(int x0, int y0, int y_end) {
    for (int y = y0; y < y_end; ++y) {
        for (int x = x0; x < x0 + 8; x += 4) {
            vec4 centre = vec4(fetch(x, y), fetch(x + 1, y), fetch(x + 2, y), fetch(x + 3, y));
            vec4 s = vec4(1.0);
            vec4 s_dz = vec4(0.0);
            for (int dy = -RADIUS; dy <= RADIUS; ++dy) {
                for (int dx = -RADIUS; dx <= RADIUS; ++dx) {
                    int r2 = dx * dx + dy * dy;
                    if (r2 > 0 && r2 <= RADIUS * RADIUS) {
                        vec4 z = vec4(fetch(x + dx, y + dy), fetch(x + dx + 1, y + dy),
                                      fetch(x + dx + 2, y + dy), fetch(x + dx + 3, y + dy));
                        vec4 dz = z - centre;
                        vec4 w = weight(dz, spatial(float(r2)));
                        s += w;
                        s_dz += w * dz;
                    }
                }
            }
            store4(x, y, centre, s, s_dz);
        }
    }
}

void main() {
    int x0 = int(gl_GlobalInvocationID.x) * 8;
    int y0 = int(gl_GlobalInvocationID.y) * ROWS;
    if (x0 >= int(pc.width) || y0 >= int(pc.height)) {
        return;
    }
    int y_end = min(y0 + ROWS, int(pc.height));
    if (RADIUS != 3) {
        any_radius(x0, y0, y_end);
        return;
    }
    // The spatial factors, by squared distance.
    float sp1 = spatial(1.0);
    float sp2 = spatial(2.0);
    float sp4 = spatial(4.0);
    float sp5 = spatial(5.0);
    float sp8 = spatial(8.0);
    float sp9 = spatial(9.0);
    bool x_interior = x0 >= 4 && x0 + 12 <= int(pc.width);
    // Rows y .. y+3 of the window, and the sums of rows y .. y+3 so far.
    Row w0 = load_row(x0, y0 - 3, x_interior);
    Row w1 = load_row(x0, y0 - 2, x_interior);
    Row w2 = load_row(x0, y0 - 1, x_interior);
    Row w3 = load_row(x0, y0, x_interior);
    Sums zero = Sums(vec4(0.0), vec4(0.0), vec4(0.0), vec4(0.0));
    Sums s0 = zero;
    Sums s1 = zero;
    Sums s2 = zero;
    Sums s3 = zero;
    // From 3 rows above the strip: their pairs with the strip's first rows.
    for (int y = y0 - 3; y < y_end; ++y) {
        // The half of the disc right of and below the centre: (1..3, 0), (-2..2, 1),
        // (-2..2, 2), (0, 3); the centre's own weight is exp(0) = 1.
        s0.s0 += 1.0;
        s0.s1 += 1.0;
        pair_in_row(w0, 1, sp1, s0);
        pair_in_row(w0, 2, sp4, s0);
        pair_in_row(w0, 3, sp9, s0);
        pair(w0, w1, -2, sp5, s0, s1);
        pair(w0, w1, -1, sp2, s0, s1);
        pair(w0, w1, 0, sp1, s0, s1);
        pair(w0, w1, 1, sp2, s0, s1);
        pair(w0, w1, 2, sp5, s0, s1);
        pair(w0, w2, -2, sp8, s0, s2);
        pair(w0, w2, -1, sp5, s0, s2);
        pair(w0, w2, 0, sp4, s0, s2);
        pair(w0, w2, 1, sp5, s0, s2);
        pair(w0, w2, 2, sp8, s0, s2);
        pair(w0, w3, 0, sp9, s0, s3);
        // Row y has all its pairs now: those with the rows above came in s1..s3 earlier.
        if (y >= y0) {
            store4(x0, y, w0.m0, s0.s0, s0.z0);
            store4(x0 + 4, y, w0.m1, s0.s1, s0.z1);
        }
        s0 = s1;
        s1 = s2;
        s2 = s3;
        s3 = zero;
        w0 = w1;
        w1 = w2;
        w2 = w3;
        w3 = load_row(x0, y + 4, x_interior);
    }
}
