#version 460
// Stage 7, `lights`, pass 1: marks the cell of every texel that envbox touched this frame, so
// that lights_cells.comp sums only those cells again (all invocations store the same value).
#extension GL_GOOGLE_include_directive : require
#include "lights.glsl"

layout(local_size_x = 64) in;

layout(std430, set = 0, binding = 0) readonly buffer Touched { uint touched[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Dirty { uint dirty[]; };

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= touched[0]) {
        return;
    }
    uint t = touched[1u + k];
    uint n = pc.face_size;
    uint face = t / (n * n);
    uint j = (t / n) % n;
    uint i = t % n;
    uint per_side = n / pc.cell;
    dirty[(face * per_side + j / pc.cell) * per_side + i / pc.cell] = 1u;
}
