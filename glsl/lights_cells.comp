#version 460
// Stage 7, `lights` (paper §3.3): per 10x10-texel cell of every face, count the observed texels
// and the light candidates — texels whose stored colour, back in sRGB, is over-exposed (HSV
// V >= 0.95 and S <= 0.25) and whose distance from the centre is >= 1.5 m — and sum the
// candidates' directions, distances and colours. One invocation per cell walks its texels in a
// fixed order: deterministic, no barriers, and a cost independent of the frames seen. Only the
// cells that lights_mark.comp marked (their texels changed this frame) are summed again; the
// others keep their sums.
#extension GL_GOOGLE_include_directive : require
#include "lights.glsl"
#include "envbox.glsl"
#include "colour.glsl"

layout(local_size_x = 64) in;

// The box is read through storage texel buffers (on lavapipe an imageLoad is a gather).
layout(set = 0, binding = 0, rgba32f) uniform readonly imageBuffer texels;
layout(set = 0, binding = 1, r32ui) uniform readonly uimageBuffer counts;
layout(std430, set = 0, binding = 2) buffer Cells { CellSums cells[]; };
layout(std430, set = 0, binding = 3) buffer Dirty { uint dirty[]; };

void main() {
    uint cells_per_side = pc.face_size / pc.cell;
    uint id = gl_GlobalInvocationID.x;
    if (id >= 6u * cells_per_side * cells_per_side) {
        return;
    }
    if (dirty[id] == 0u) {
        return;
    }
    dirty[id] = 0u;
    uint face = id / (cells_per_side * cells_per_side);
    uint cv = (id / cells_per_side) % cells_per_side;
    uint cu = id % cells_per_side;
    CellSums s;
    s.observed = 0u;
    s.candidates = 0u;
    s.distance = 0.0;
    s.pad = 0.0;
    s.direction = vec4(0.0);
    s.colour = vec4(0.0);
    s.observed_colour = vec4(0.0);
    for (uint j = cv * pc.cell; j < (cv + 1u) * pc.cell; ++j) {
        for (uint i = cu * pc.cell; i < (cu + 1u) * pc.cell; ++i) {
            uint t = (face * pc.face_size + j) * pc.face_size + i;
            if (imageLoad(counts, int(t)).x == 0u) {
                continue;
            }
            s.observed += 1u;
            vec4 texel = imageLoad(texels, int(t));
            s.observed_colour.rgb += texel.rgb;
            // Most texels are far from over-exposed: reject them before the sRGB conversion.
            if (max(texel.r, max(texel.g, texel.b)) < pc.reject_linear) {
                continue;
            }
            vec3 srgb = linear_to_srgb(texel.rgb);
            float v = max(srgb.r, max(srgb.g, srgb.b));
            float saturation = v > 0.0 ? (v - min(srgb.r, min(srgb.g, srgb.b))) / v : 0.0;
            if (v >= pc.min_value && saturation <= pc.max_saturation && texel.a >= pc.min_distance) {
                s.candidates += 1u;
                s.distance += texel.a;
                s.direction.xyz += texel_direction(face, uvec2(i, j), pc.face_size);
                s.colour.rgb += texel.rgb;
            }
        }
    }
    cells[id] = s;
}
