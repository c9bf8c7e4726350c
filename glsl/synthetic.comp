#version 460
// The built-in synthetic room: ray casts axis-aligned boxes (walls, floor, furniture, ceiling
// light panels, a window, a saturated red box and a sheet of white paper) from the frame's
// camera and writes z-depth (m, 0 = missing) and sRGB colour. With noise on, depth gets the
// Kinect v1 axial noise model of Nguyen et al. 2012, sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m,
// and goes missing below 0.4 m, at grazing angles, and at random 0.5 % of pixels.
#extension GL_GOOGLE_include_directive : require
#include "synthetic.glsl"
#include "colour.glsl"
#include "depth_noise.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Scene { SceneBox boxes[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Depth { float depth[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Colour { uint colour[]; };

uint hash(uint x) {
    // PCG-style integer hash (O'Neill 2014, "RXS M XS" output).
    uint state = x * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

float uniform01(uint x) {
    return (float(hash(x) >> 8) + 0.5) / 16777216.0;
}

// Slab intersection of the ray o + t d with box [lo, hi]; returns (t_near, t_far).
vec2 slab(vec3 o, vec3 inv_d, vec3 lo, vec3 hi) {
    vec3 t0 = (lo - o) * inv_d;
    vec3 t1 = (hi - o) * inv_d;
    vec3 tmin = min(t0, t1);
    vec3 tmax = max(t0, t1);
    return vec2(max(max(tmin.x, tmin.y), tmin.z), min(min(tmax.x, tmax.y), tmax.z));
}

// Outward normal of the box face at point p.
vec3 box_normal(vec3 p, vec3 lo, vec3 hi) {
    vec3 c = 0.5 * (lo + hi);
    vec3 h = 0.5 * (hi - lo);
    vec3 q = (p - c) / h;
    vec3 a = abs(q);
    if (a.x >= a.y && a.x >= a.z) return vec3(sign(q.x), 0.0, 0.0);
    if (a.y >= a.z) return vec3(0.0, sign(q.y), 0.0);
    return vec3(0.0, 0.0, sign(q.z));
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= pc.width || px.y >= pc.height) {
        return;
    }
    uint idx = px.y * pc.width + px.x;
    vec3 dir_c = vec3((float(px.x) - pc.intrinsics.z) / pc.intrinsics.x,
                      (float(px.y) - pc.intrinsics.w) / pc.intrinsics.y, 1.0);
    vec3 o = pc.t_wc[3].xyz;
    vec3 d = mat3(pc.t_wc) * dir_c;
    vec3 inv_d = 1.0 / d;

    float best_t = 1e30;
    int best = -1;
    bool inside_hit = false;
    for (uint b = 0u; b < pc.box_count; ++b) {
        vec2 t = slab(o, inv_d, boxes[b].lo.xyz, boxes[b].hi.xyz);
        if (boxes[b].lo.w > 0.5) {
            // The room: the camera is inside, the hit is where the ray leaves it.
            if (t.y > 0.0 && t.y < best_t) { best_t = t.y; best = int(b); inside_hit = true; }
        } else if (t.x <= t.y && t.x > 0.0 && t.x < best_t) {
            best_t = t.x; best = int(b); inside_hit = false;
        }
    }
    if (best < 0) {
        depth[idx] = 0.0;
        colour[idx] = 0xff000000u;
        return;
    }
    SceneBox box = boxes[best];
    vec3 p = o + best_t * d;
    vec3 n = box_normal(p, box.lo.xyz, box.hi.xyz);
    if (inside_hit) n = -n;
    float z = best_t;  // dir_c has z = 1, so the ray parameter is the camera z-depth

    vec3 rgb;
    if (box.colour.w > 0.5) {
        rgb = box.colour.rgb;
    } else {
        // A soft top light plus ambient; the texture gives the photometric term something to
        // hold on to (a smooth pattern in world coordinates).
        float light = 0.3 + 0.45 * max(-n.y, 0.0) + 0.1 * abs(n.x) + 0.05 * abs(n.z);
        vec3 q = p * 7.0;
        float tex = 0.5 + 0.25 * sin(q.x + 1.7 * sin(q.y * 0.9)) + 0.25 * sin(q.z * 1.3 + 1.1 * sin(q.x * 0.7 + q.y));
        rgb = box.colour.rgb * light * mix(1.0, 0.6 + 0.8 * tex, box.hi.w);
    }

    if (pc.noise == 1u) {
        uint key = hash(idx ^ hash(pc.frame * 9781u + pc.seed * 6271u));
        float cosine = abs(dot(n, normalize(d)));
        if (z < 0.4 || cosine < 0.12 || uniform01(key) < 0.005) {
            z = 0.0;
        } else {
            // Box-Muller from two hashed uniforms.
            float u1 = uniform01(key ^ 0x9e3779b9u);
            float u2 = uniform01(key ^ 0x7f4a7c15u);
            float g = sqrt(-2.0 * log(u1)) * cos(6.2831853 * u2);
            z += g * depth_sigma(z);
        }
    }
    depth[idx] = z;
    colour[idx] = pack_srgb8(rgb);
}
