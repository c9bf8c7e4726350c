#version 460
// Stage 2, `bilateral`: the missing-aware, edge-preserving depth filter (Tomasi & Manduchi
// 1998, the paper's [18]). Taps: the disc of radius RADIUS (29 taps for 3, as OpenCV's d = 7).
// A neighbour that is missing, outside the image, or more than 3 sigma_range away in depth gets
// no weight; a missing centre stays missing.
//
// Each invocation filters 4 horizontally adjacent pixels as one vec4: a row of the window is
// read once for all four (12 loads instead of 4 x 7 for radius 3), and the spatial weight of a
// tap, a compile-time offset, folds into the exponent. Measured on lavapipe (2 cores, 640x480,
// tum_fr1 depth): 1 pixel per invocation 19.9 ms; 4 pixels with a loop over a row array
// 11.4 ms; the default radius written out with swizzled windows 9.4 ms; 8 pixels per
// invocation 10.9 ms; exp() is about 2 ms of it.
#extension GL_GOOGLE_include_directive : require
#include "bilateral.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(constant_id = 0) const int RADIUS = 3;

// Read through a storage texel buffer: on lavapipe an imageLoad is a gather, a storage-buffer
// load a loop over the lanes.
layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer raw;
// Written as words, or as one aligned vec4 when the width is a multiple of 4 (descriptor
// aliasing): on lavapipe each store is a loop over the lanes.
layout(std430, set = 0, binding = 1) writeonly buffer Filtered { float filtered[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Filtered4 { vec4 filtered4[]; };

float fetch(int x, int y) {
    bool inside = x >= 0 && x < int(pc.width) && y >= 0 && y < int(pc.height);
    return inside ? imageLoad(raw, y * int(pc.width) + x).x : 0.0;
}

// Four consecutive depths from (x, y); missing outside the image.
vec4 load4(int x, int y, bool interior) {
    if (interior) {
        int i = y * int(pc.width) + x;
        return vec4(imageLoad(raw, i).x, imageLoad(raw, i + 1).x, imageLoad(raw, i + 2).x, imageLoad(raw, i + 3).x);
    }
    return vec4(fetch(x, y), fetch(x + 1, y), fetch(x + 2, y), fetch(x + 3, y));
}

// One tap: the 4 neighbours `z` of the 4 centres, at squared distance `r2` pixels.
void tap(vec4 z, float r2, vec4 centre, inout vec4 sum_w, inout vec4 sum_wz) {
    vec4 dz = z - centre;
    // exp(r^2 ks) exp(dz^2 kr) as one exp: the spatial term is a per-tap constant.
    vec4 w = exp(dz * dz * pc.range_coeff + r2 * pc.space_coeff);
    bvec4 ok = bvec4(uvec4(greaterThan(z, vec4(0.0))) & uvec4(lessThanEqual(abs(dz), vec4(pc.range_cutoff))));
    w = mix(vec4(0.0), w, ok);
    sum_w += w;
    sum_wz += w * z;
}

// The taps of row dy (|dy| <= 3) for RADIUS 3: 12 depths read as 3 vec4s, and the windows
// shifted by dx built from them by swizzles.
void row3(int x0, int y, int dy, bool interior, vec4 centre, inout vec4 sum_w, inout vec4 sum_wz) {
    vec4 l = load4(x0 - 4, y + dy, interior);
    vec4 m = load4(x0, y + dy, interior);
    vec4 r = load4(x0 + 4, y + dy, interior);
    float dy2 = float(dy * dy);
    tap(m, dy2, centre, sum_w, sum_wz);
    if (dy * dy <= 8) {
        tap(vec4(l.w, m.xyz), dy2 + 1.0, centre, sum_w, sum_wz);
        tap(vec4(m.yzw, r.x), dy2 + 1.0, centre, sum_w, sum_wz);
        tap(vec4(l.zw, m.xy), dy2 + 4.0, centre, sum_w, sum_wz);
        tap(vec4(m.zw, r.xy), dy2 + 4.0, centre, sum_w, sum_wz);
    }
    if (dy == 0) {
        tap(vec4(l.yzw, m.x), 9.0, centre, sum_w, sum_wz);
        tap(vec4(m.w, r.xyz), 9.0, centre, sum_w, sum_wz);
    }
}

void main() {
    int x0 = int(gl_GlobalInvocationID.x) * 4;
    int y = int(gl_GlobalInvocationID.y);
    if (x0 >= int(pc.width) || y >= int(pc.height)) {
        return;
    }
    vec4 centre = vec4(fetch(x0, y), fetch(x0 + 1, y), fetch(x0 + 2, y), fetch(x0 + 3, y));
    vec4 sum_w = vec4(0.0);
    vec4 sum_wz = vec4(0.0);
    if (RADIUS == 3 && any(greaterThan(centre, vec4(0.0)))) {
        // The default (OpenCV's d = 7), written out: rows of 3 vec4s and swizzled windows.
        // Away from the borders every tap is inside the image: no bounds checks.
        bool interior = x0 >= 4 && x0 + 8 <= int(pc.width) && y >= 3 && y + 3 < int(pc.height);
        row3(x0, y, -3, interior, centre, sum_w, sum_wz);
        row3(x0, y, -2, interior, centre, sum_w, sum_wz);
        row3(x0, y, -1, interior, centre, sum_w, sum_wz);
        row3(x0, y, 0, interior, centre, sum_w, sum_wz);
        row3(x0, y, 1, interior, centre, sum_w, sum_wz);
        row3(x0, y, 2, interior, centre, sum_w, sum_wz);
        row3(x0, y, 3, interior, centre, sum_w, sum_wz);
    } else if (any(greaterThan(centre, vec4(0.0)))) {
        // Any other radius: each row of the window read once for the four pixels.
        for (int dy = -RADIUS; dy <= RADIUS; ++dy) {
            float row[4 + 2 * RADIUS];
            for (int i = 0; i < 4 + 2 * RADIUS; ++i) {
                row[i] = fetch(x0 - RADIUS + i, y + dy);
            }
            for (int dx = -RADIUS; dx <= RADIUS; ++dx) {
                if (dx * dx + dy * dy <= RADIUS * RADIUS) {
                    int i = dx + RADIUS;
                    vec4 z = vec4(row[i], row[i + 1], row[i + 2], row[i + 3]);
                    tap(z, float(dx * dx + dy * dy), centre, sum_w, sum_wz);
                }
            }
        }
    }
    // The centre always weighs 1 when present, so sum_w > 0 wherever centre > 0.
    vec4 result = mix(vec4(0.0), sum_wz / max(sum_w, vec4(1e-30)), greaterThan(centre, vec4(0.0)));
    int base = y * int(pc.width) + x0;
    if (pc.width % 4u == 0u) {
        filtered4[base / 4] = result;
    } else {
        for (int k = 0; k < 4 && x0 + k < int(pc.width); ++k) {
            filtered[base + k] = result[k];
        }
    }
}
