#version 460
// Stage 3, `maps`: level 0's intensity at the depth's time, for the model. The colour image can
// be taken at another time than the depth (a Kinect's streams are not synchronised: TUM fr1's
// colour is 12-17 ms off). Each pixel with depth is back-projected, moved by colour_from_depth
// (the camera's motion over that interval) into the colour camera and projected there, and its
// intensity is the colour-time intensity sampled bilinearly at that point. Pixels without
// depth, or whose point leaves the colour image, keep the intensity of their own pixel.
#extension GL_GOOGLE_include_directive : require
#include "maps.glsl"
#include "camera.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer luma; // at the colour's time
layout(set = 0, binding = 1, r32f) uniform readonly imageBuffer depth;
layout(std430, set = 0, binding = 2) writeonly buffer Intensity { float intensity[]; };

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    int w = int(pc.width);
    int i = int(p.y * pc.width + p.x);
    // Where the pixel's point was at the colour's time (the pixel itself without a depth); one
    // store at the end (on lavapipe both sides of a branch run anyway).
    vec2 uv = vec2(p);
    float z = imageLoad(depth, i).x;
    if (z > 0.0) {
        vec4 k = pc.intrinsics;
        vec3 q = (pc.colour_from_depth * vec4(back_project(k, vec2(p), z), 1.0)).xyz;
        vec2 m = k.xy * q.xy / q.z + k.zw;
        if (q.z > 0.0 && m.x >= 0.0 && m.y >= 0.0 && m.x <= float(w - 1) && m.y <= float(pc.height - 1u)) {
            uv = m;
        }
    }
    ivec2 a = min(ivec2(floor(uv)), ivec2(w - 2, int(pc.height) - 2));
    vec2 f = uv - vec2(a);
    int j = a.y * w + a.x;
    float l00 = imageLoad(luma, j).x;
    float l01 = imageLoad(luma, j + 1).x;
    float l10 = imageLoad(luma, j + w).x;
    float l11 = imageLoad(luma, j + w + 1).x;
    intensity[i] = mix(mix(l00, l01, f.x), mix(l10, l11, f.x), f.y);
}
