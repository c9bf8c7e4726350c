#version 460
// Stage 3, `maps`: the normal map of one level and the intensity's image gradient, packed one
// word per pixel (`packing.glsl`). Normal: the cross product of the central differences of the
// back-projected depths normal_step pixels away on either side, towards the camera; none (0)
// where the centre or one of those 4 neighbours is missing or outside the image. A step of 2
// rather than 1 (ours) halves the normal's noise on Kinect-like depth: with 1, the synthetic
// room's white depth noise (Nguyen et al.) rejects most pairs by angle. Gradient: central
// differences of the intensity, per pixel; 0 on the border. No vertex map: the tracking kernel
// back-projects the depth itself (one load instead of four).
#extension GL_GOOGLE_include_directive : require
#include "maps.glsl"
#include "packing.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Depth { float depth[]; };
layout(std430, set = 0, binding = 1) readonly buffer Intensity { float intensity[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Normal { uint normal[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Gradient { uint gradient[]; };

vec3 back_project(int x, int y, float z) {
    return vec3((float(x) - pc.intrinsics.z) / pc.intrinsics.x * z, (float(y) - pc.intrinsics.w) / pc.intrinsics.y * z, z);
}

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    int w = int(pc.width);
    int h = int(pc.height);
    if (p.x >= w || p.y >= h) {
        return;
    }
    int i = p.y * w + p.x;
    bool inner = p.x > 0 && p.y > 0 && p.x < w - 1 && p.y < h - 1;
    uint n = 0u;
    uint g = 0u;
    if (inner) {
        g = pack_gradient(0.5 * vec2(intensity[i + 1] - intensity[i - 1], intensity[i + w] - intensity[i - w]));
    }
    int s = pc.normal_step;
    if (p.x >= s && p.y >= s && p.x < w - s && p.y < h - s) {
        float z = depth[i];
        float zl = depth[i - s], zr = depth[i + s], zu = depth[i - s * w], zd = depth[i + s * w];
        if (z > 0.0 && zl > 0.0 && zr > 0.0 && zu > 0.0 && zd > 0.0) {
            vec3 dx = back_project(p.x + s, p.y, zr) - back_project(p.x - s, p.y, zl);
            vec3 dy = back_project(p.x, p.y + s, zd) - back_project(p.x, p.y - s, zu);
            vec3 c = cross(dy, dx);
            float len = length(c);
            if (len > 0.0) {
                c /= len;
                // Towards the camera: the normal faces against the viewing ray.
                if (dot(c, back_project(p.x, p.y, z)) > 0.0) {
                    c = -c;
                }
                n = pack_normal(c);
            }
        }
    }
    normal[i] = n;
    gradient[i] = g;
}
