#version 460
// Stage 5, `accumulate`: eq. 1 per pixel, between the new filtered depth D (and intensity)
// and the warped accumulated map Dprev: D missing -> keep Dprev; Dprev missing or
// |D - Dprev| > delta -> take D; otherwise blend D + (1 - blend) Dprev. The intensity follows
// the same case; where both depths are missing it takes the new intensity. The old intensity
// is sampled bilinearly where this pixel's ray meets the warped surface (at depth Dprev),
// not carried with the warped point: the warp's rounding to the nearest pixel would shift the
// texture by up to half a pixel per frame.
//
// The new intensity is at its colour's time. With warp_colour (the colour was taken at another
// time than the depth), each pixel with depth is back-projected, moved by the depth -> colour
// camera transform (the camera's tracked motion over that interval) and projected, and the new
// intensity is sampled bilinearly there: the map takes the intensity at the depth's time.
// Pixels without depth, or whose point leaves the colour image, take their own pixel's.
#extension GL_GOOGLE_include_directive : require
#include "accumulate.glsl"
#include "camera.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

// Reads through storage texel buffers (on lavapipe an imageLoad is a gather).
layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer depth;
layout(set = 0, binding = 1, r32f) uniform readonly imageBuffer intensity;
layout(set = 0, binding = 2, r32ui) uniform readonly uimageBuffer warp_depth;
layout(set = 0, binding = 3, r32f) uniform readonly imageBuffer old_intensity;
layout(std430, set = 0, binding = 4) writeonly buffer NewDepth { float new_depth[]; };
layout(std430, set = 0, binding = 5) writeonly buffer NewIntensity { float new_intensity[]; };

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint i = p.y * pc.width + p.x;
    float d = imageLoad(depth, int(i)).x;
    vec4 k = pc.intrinsics;
    vec2 lim = vec2(float(pc.width) - 1.0, float(pc.height) - 1.0);
    // The new intensity: its own pixel's, or where this pixel's point was at the colour's time.
    float c = imageLoad(intensity, int(i)).x;
    if (pc.warp_colour != 0u && d > 0.0) {
        vec3 q = rotate(pc.colour_rot, back_project(k, vec2(p), d)) + pc.colour_t;
        vec2 m = k.xy * q.xy / q.z + k.zw;
        if (q.z > 0.0 && all(greaterThanEqual(m, vec2(0.0))) && all(lessThanEqual(m, lim))) {
            ivec2 b = min(ivec2(floor(m)), ivec2(lim) - 1);
            vec2 fb = m - vec2(b);
            int jb = b.y * int(pc.width) + b.x;
            int jbw = jb + int(pc.width);
            c = mix(mix(imageLoad(intensity, jb).x, imageLoad(intensity, jb + 1).x, fb.x),
                    mix(imageLoad(intensity, jbw).x, imageLoad(intensity, jbw + 1).x, fb.x), fb.y);
        }
    }
    uint key = imageLoad(warp_depth, int(i)).x;
    bool has_prev = key != 0xffffffffu;
    float dp = has_prev ? uintBitsToFloat(key) : 0.0;
    float cp = 0.0;
    if (has_prev) {
        vec3 x = back_project(k, vec2(p), dp);
        mat3 r = mat3(pc.t_cm);
        vec3 y = transpose(r) * (x - pc.t_cm[3].xyz);
        vec2 uv = vec2(k.x * y.x / y.z + k.z, k.y * y.y / y.z + k.w);
        uv = clamp(uv, vec2(0.0), lim);
        ivec2 a = min(ivec2(floor(uv)), ivec2(lim) - 1);
        vec2 f = uv - vec2(a);
        uint j = uint(a.y) * pc.width + uint(a.x);
        int jw = int(j + pc.width);
        float i0 = mix(imageLoad(old_intensity, int(j)).x, imageLoad(old_intensity, int(j) + 1).x, f.x);
        float i1 = mix(imageLoad(old_intensity, jw).x, imageLoad(old_intensity, jw + 1).x, f.x);
        cp = mix(i0, i1, f.y);
    }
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
