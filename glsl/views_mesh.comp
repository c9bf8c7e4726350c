#version 460
// Stage 11, `views`: what the row walk of views_raster.comp needs of each source pixel, once
// for all views, in one rgba32f texel: (z, 1 / z, its sRGB8 colour's 24 bits as an exact
// float, flags). z is the mesh vertex's depth (0 = no vertex: missing, or outside
// [MIN_DEPTH, MAX_DEPTH]). Flags: MESH_POINT when the vertex is alone on its row in a kept
// triangle, T1(x, y-1) = (x, y-1), (x+1, y-1), (x, y) or T2(x-1, y) = (x, y), (x, y+1),
// (x-1, y+1); MESH_SEGMENT when the edge (x, y)-(x+1, y) is the row's edge of a kept
// T1(x, y) = (x, y), (x+1, y), (x, y+1) or T2(x, y-1) = (x+1, y-1), (x+1, y), (x, y).
// A triangle is kept when no vertex is missing and max - min <= jump * min of its depths.
//
// Measured on lavapipe (640x480, 2 views, load ~10 on 2 cores, noisy): with the walk reading
// six depths and a colour per vertex itself, the stage took 80 to 90 ms; with this pass, 55
// to 65 ms.
#extension GL_GOOGLE_include_directive : require
#include "views.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
layout(set = 0, binding = 1, r32ui) uniform readonly uimageBuffer background;
// Written as a storage buffer (a texel store costs 3 to 5 times as much on lavapipe), read by
// views_raster.comp through texels.
layout(std430, set = 0, binding = 2) writeonly buffer Mesh { vec4 mesh[]; };

float depth_at(int x, int y) {
    if (x < 0 || y < 0 || x >= int(pc.width) || y >= int(pc.height)) {
        return 0.0;
    }
    float d = imageLoad(depth, y * int(pc.width) + x).x;
    return (d >= MIN_DEPTH && d <= MAX_DEPTH) ? d : 0.0;
}

bool kept(float a, float b, float c) {
    float lo = min(a, min(b, c));
    float hi = max(a, max(b, c));
    precise float spread = hi - lo;
    precise float limit = pc.jump * lo;
    return lo > 0.0 && spread <= limit;
}

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= int(pc.width) || p.y >= int(pc.height)) {
        return;
    }
    int x = p.x;
    int y = p.y;
    int i = y * int(pc.width) + x;
    float c0 = depth_at(x, y);
    uint flags = 0u;
    precise float iz = 0.0;
    if (c0 > 0.0) {
        iz = 1.0 / c0;
        float a0 = depth_at(x, y - 1);
        float a1 = depth_at(x + 1, y - 1);
        float c1 = depth_at(x + 1, y);
        float b0 = depth_at(x, y + 1);
        float bm = depth_at(x - 1, y + 1);
        if (kept(a0, a1, c0) || kept(c0, b0, bm)) {
            flags |= MESH_POINT;
        }
        if (c1 > 0.0 && (kept(c0, c1, b0) || kept(a1, c1, c0))) {
            flags |= MESH_SEGMENT;
        }
    }
    uint rgb = imageLoad(background, i).x & 0xffffffu;
    mesh[i] = vec4(c0, iz, float(rgb), float(flags));
}
