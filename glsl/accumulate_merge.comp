#version 460
// Stage 5, `accumulate`: eq. 1 per pixel, between the new filtered depth D (and intensity)
// and the warped accumulated map Dprev: D missing -> keep Dprev; Dprev missing or
// |D - Dprev| > delta -> take D; otherwise blend D + (1 - blend) Dprev. The intensity follows
// the same case; where both depths are missing it takes the new intensity.
#extension GL_GOOGLE_include_directive : require
#include "accumulate.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Depth { float depth[]; };
layout(std430, set = 0, binding = 1) readonly buffer Intensity { float intensity[]; };
layout(std430, set = 0, binding = 2) readonly buffer WarpDepth { uint warp_depth[]; };
layout(std430, set = 0, binding = 3) readonly buffer WarpIndex { uint warp_index[]; };
layout(std430, set = 0, binding = 4) readonly buffer OldIntensity { float old_intensity[]; };
layout(std430, set = 0, binding = 5) writeonly buffer NewDepth { float new_depth[]; };
layout(std430, set = 0, binding = 6) writeonly buffer NewIntensity { float new_intensity[]; };

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint i = p.y * pc.width + p.x;
    float d = depth[i];
    float c = intensity[i];
    uint key = warp_depth[i];
    bool has_prev = key != 0xffffffffu;
    float dp = has_prev ? uintBitsToFloat(key) : 0.0;
    float cp = has_prev ? old_intensity[warp_index[i]] : 0.0;
    float od = d;
    float oc = c;
    if (d <= 0.0) {
        if (has_prev) {
            od = dp;
            oc = cp;
        }
    } else if (has_prev && abs(d - dp) <= pc.delta) {
        od = pc.blend * d + (1.0 - pc.blend) * dp;
        oc = pc.blend * c + (1.0 - pc.blend) * cp;
    }
    new_depth[i] = od;
    new_intensity[i] = oc;
}
