#version 460
// Stage 4, `tracking`: projective data association of the current frame against the model
// (the accumulated depth and intensity, at the model camera) and the terms of one Gauss-Newton
// step, summed per workgroup.
//
// Each current pixel with depth in range is moved by t_mc into the model camera and projected
// (nearest pixel). The pair is rejected as invalid (no normal here, outside the model image,
// no model vertex or normal, model depth out of range), by distance (> dist_max) or by normal
// angle (> acos(cos_angle)). An inlier adds
// - the point-to-plane residual r = n_m . (p - q) (Chen & Medioni 1991; KinectFusion), with a
//   Huber weight, and J = [p x n_m, n_m] for the left update p <- p + w x p + t;
// - with photo_weight > 0, the photometric residual r = I_m(pi(p)) - I_c (Steinbruecker et
//   al. 2011; Kerl et al. 2013), bilinear in the model intensity and its gradient, with
//   J = [p x g, g], g = d pi/dp^T grad I_m, and a Huber weight times photo_weight.
//
// Reduction (deterministic): each invocation sums PIXELS_PER_THREAD pixels in order, then
// subgroupAdd per subgroup (a fixed order for a fixed subgroup size), one barrier, and TERMS
// invocations each add the subgroups' sums in subgroup order. Correct for any subgroup size:
// nothing assumes how many subgroups there are. (A shared-memory tree costs ~10x more on
// lavapipe, where a barrier is expensive: DESIGN.md's cost table.)
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "tracking.glsl"

layout(local_size_x = 64) in;
layout(constant_id = 0) const uint PIXELS_PER_THREAD = 8;

layout(std430, set = 0, binding = 0) readonly buffer FrameVertex { vec4 frame_vertex[]; };
layout(std430, set = 0, binding = 1) readonly buffer FrameNormal { vec4 frame_normal[]; };
layout(std430, set = 0, binding = 2) readonly buffer FrameIntensity { float frame_intensity[]; };
layout(std430, set = 0, binding = 3) readonly buffer ModelVertex { vec4 model_vertex[]; };
layout(std430, set = 0, binding = 4) readonly buffer ModelNormal { vec4 model_normal[]; };
layout(std430, set = 0, binding = 5) readonly buffer ModelIntensity { float model_intensity[]; };
layout(std430, set = 0, binding = 6) readonly buffer ModelGradient { vec2 model_gradient[]; };
layout(std430, set = 0, binding = 7) writeonly buffer Partials { float partials[]; };

shared float sub_sums[64 * TERMS];

float acc[TERMS];

void add_row(float J[6], float r, float w) {
    uint k = 0;
    for (int a = 0; a < 6; ++a) {
        for (int b = a; b < 6; ++b) {
            acc[k] += w * J[a] * J[b];
            ++k;
        }
    }
    for (int a = 0; a < 6; ++a) {
        acc[21 + a] += w * J[a] * r;
    }
}

float huber(float r, float k) {
    float a = abs(r);
    return a <= k ? 1.0 : k / a;
}

void pixel(uint i) {
    vec4 vc = frame_vertex[i];
    if (vc.w == 0.0 || vc.z < pc.depth_min || vc.z > pc.depth_max) {
        return;
    }
    acc[T_SOURCE] += 1.0;
    vec4 nc = frame_normal[i];
    vec3 p = (pc.t_mc * vec4(vc.xyz, 1.0)).xyz;
    if (nc.w == 0.0 || p.z <= 0.0) {
        acc[T_REJ_INVALID] += 1.0;
        return;
    }
    vec4 k = pc.intrinsics;
    vec2 uv = vec2(k.x * p.x / p.z + k.z, k.y * p.y / p.z + k.w);
    int w = int(pc.width);
    int h = int(pc.height);
    ivec2 q = ivec2(floor(uv + 0.5));
    if (q.x < 0 || q.y < 0 || q.x >= w || q.y >= h) {
        acc[T_REJ_INVALID] += 1.0;
        return;
    }
    uint j = uint(q.y * w + q.x);
    vec4 vm = model_vertex[j];
    vec4 nm = model_normal[j];
    if (vm.w == 0.0 || nm.w == 0.0 || vm.z < pc.depth_min || vm.z > pc.depth_max) {
        acc[T_REJ_INVALID] += 1.0;
        return;
    }
    vec3 d = p - vm.xyz;
    if (dot(d, d) > pc.dist_max * pc.dist_max) {
        acc[T_REJ_DIST] += 1.0;
        return;
    }
    vec3 n = mat3(pc.t_mc) * nc.xyz;
    if (dot(n, nm.xyz) < pc.cos_angle) {
        acc[T_REJ_ANGLE] += 1.0;
        return;
    }
    acc[T_INLIERS] += 1.0;
    acc[T_DEPTH_SUM] += p.z;
    float r = dot(nm.xyz, d);
    float wd = huber(r, pc.huber_k);
    vec3 pn = cross(p, nm.xyz);
    float J[6] = float[6](pn.x, pn.y, pn.z, nm.x, nm.y, nm.z);
    add_row(J, r, wd);
    acc[T_RES_DEPTH] += wd * r * r;
    if (pc.photo_weight > 0.0 && uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= float(w - 1) && uv.y <= float(h - 1)) {
        ivec2 a = min(ivec2(floor(uv)), ivec2(w - 2, h - 2));
        vec2 f = uv - vec2(a);
        uint j00 = uint(a.y * w + a.x);
        float i0 = mix(model_intensity[j00], model_intensity[j00 + 1u], f.x);
        float i1 = mix(model_intensity[j00 + uint(w)], model_intensity[j00 + uint(w) + 1u], f.x);
        vec2 g0 = mix(model_gradient[j00], model_gradient[j00 + 1u], f.x);
        vec2 g1 = mix(model_gradient[j00 + uint(w)], model_gradient[j00 + uint(w) + 1u], f.x);
        float im = mix(i0, i1, f.y);
        vec2 gi = mix(g0, g1, f.y);
        float rp = im - frame_intensity[i];
        float iz = 1.0 / p.z;
        vec3 g = vec3(gi.x * k.x * iz, gi.y * k.y * iz, -(gi.x * k.x * p.x + gi.y * k.y * p.y) * iz * iz);
        vec3 pg = cross(p, g);
        float Jp[6] = float[6](pg.x, pg.y, pg.z, g.x, g.y, g.z);
        float wp = pc.photo_weight * huber(rp, pc.photo_huber);
        add_row(Jp, rp, wp);
        acc[T_RES_PHOTO] += wp * rp * rp;
        acc[T_PHOTO_PAIRS] += 1.0;
    }
}

void main() {
    for (uint t = 0; t < TERMS; ++t) {
        acc[t] = 0.0;
    }
    uint n = pc.width * pc.height;
    uint first = gl_GlobalInvocationID.x * PIXELS_PER_THREAD;
    for (uint k = 0; k < PIXELS_PER_THREAD; ++k) {
        if (first + k < n) {
            pixel(first + k);
        }
    }
    for (uint t = 0; t < TERMS; ++t) {
        float s = subgroupAdd(acc[t]);
        if (subgroupElect()) {
            sub_sums[gl_SubgroupID * TERMS + t] = s;
        }
    }
    barrier();
    uint t = gl_LocalInvocationIndex;
    if (t < TERMS) {
        float s = 0.0;
        for (uint g = 0; g < gl_NumSubgroups; ++g) {
            s += sub_sums[g * TERMS + t];
        }
        partials[gl_WorkGroupID.x * TERMS + t] = s;
    }
}
