#version 460
// Stage 2, `bilateral`: the missing-aware, edge-preserving depth filter (Tomasi & Manduchi
// 1998, the paper's [18]). Taps: the disc of radius RADIUS (29 taps for 3, as OpenCV's d = 7).
// A neighbour that is missing, outside the image, or more than 3 sigma_range away in depth gets
// no weight; a missing centre stays missing.
//
// Each invocation filters 4 horizontally adjacent pixels as one vec4: a row of the window is
// read once for all four (4 + 2 RADIUS loads instead of 4 (2 RADIUS + 1)), and the spatial
// weight of a tap, a compile-time offset, is computed once. On lavapipe a vec4 op is a few
// 8-wide SIMD ops with no per-lane overhead, and the loop is unrolled (RADIUS is a
// specialization constant).
#extension GL_GOOGLE_include_directive : require
#include "bilateral.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(constant_id = 0) const int RADIUS = 3;

layout(std430, set = 0, binding = 0) readonly buffer Raw { float raw[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Filtered { float filtered[]; };

float fetch(int x, int y) {
    bool inside = x >= 0 && x < int(pc.width) && y >= 0 && y < int(pc.height);
    return inside ? raw[y * int(pc.width) + x] : 0.0;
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
    // Away from the borders every tap is inside the image: no bounds checks.
    bool interior = x0 >= RADIUS && x0 + 3 + RADIUS < int(pc.width) && y >= RADIUS && y + RADIUS < int(pc.height);
    if (any(greaterThan(centre, vec4(0.0)))) {
        for (int dy = -RADIUS; dy <= RADIUS; ++dy) {
            float row[4 + 2 * RADIUS];
            if (interior) {
                int base = (y + dy) * int(pc.width) + x0 - RADIUS;
                for (int i = 0; i < 4 + 2 * RADIUS; ++i) {
                    row[i] = raw[base + i];
                }
            } else {
                for (int i = 0; i < 4 + 2 * RADIUS; ++i) {
                    row[i] = fetch(x0 - RADIUS + i, y + dy);
                }
            }
            for (int dx = -RADIUS; dx <= RADIUS; ++dx) {
                if (dx * dx + dy * dy > RADIUS * RADIUS) {
                    continue;
                }
                // exp(r^2 ks) exp(dz^2 kr) as one exp: the spatial term is a per-tap constant.
                float space = float(dx * dx + dy * dy) * pc.space_coeff;
                int i = dx + RADIUS;
                vec4 z = vec4(row[i], row[i + 1], row[i + 2], row[i + 3]);
                vec4 dz = z - centre;
                vec4 w = exp(dz * dz * pc.range_coeff + space);
                bvec4 ok = bvec4(uvec4(greaterThan(z, vec4(0.0))) & uvec4(lessThanEqual(abs(dz), vec4(pc.range_cutoff))));
                w = mix(vec4(0.0), w, ok);
                sum_w += w;
                sum_wz += w * z;
            }
        }
    }
    // The centre always weighs 1 when present, so sum_w > 0 wherever centre > 0.
    vec4 result = mix(vec4(0.0), sum_wz / max(sum_w, vec4(1e-30)), greaterThan(centre, vec4(0.0)));
    int base = y * int(pc.width) + x0;
    for (int k = 0; k < 4; ++k) {
        if (x0 + k < int(pc.width)) {
            filtered[base + k] = result[k];
        }
    }
}
