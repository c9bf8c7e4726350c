#version 460
// Stage 4, `tracking`: projective data association of the current frame against the model
// (the accumulated depth and intensity, at the model camera) and the terms of one Gauss-Newton
// step, summed per workgroup, over the usable pixels that tracking_compact listed.
//
// Each current pixel with depth in range is back-projected, moved by t_mc into the model camera
// and projected (nearest pixel). The pair is rejected as invalid (no normal here, outside the
// model image, no model depth or normal, model depth out of range), by distance (> DIST_MAX)
// or by normal angle (> acos(COS_ANGLE)). An inlier adds
// - the point-to-plane residual r = n_m . (p - q) (Chen & Medioni 1991; KinectFusion), with a
//   Huber weight, and J = [p x n_m, n_m] for the left update p <- p + w x p + t; with
//   DEPTH_NOISE its row is also weighted by the inverse variance of the depth noise at the
//   point's depth, relative to 1 m (depth_noise_weight);
// - with PHOTO_WEIGHT > 0, the photometric residual r = I_m(pi(p)) - I_c (Steinbruecker et
//   al. 2011; Kerl et al. 2013), bilinear in the model intensity, with J = [p x g, g],
//   g = d pi/dp^T grad I_m where grad I_m is the bilinear patch's own gradient (the exact
//   derivative of the sampled residual, from the same 4 loads), and a Huber weight times
//   PHOTO_WEIGHT, times the point-to-plane row's depth-noise factor with DEPTH_NOISE (the
//   ratio of the two terms is PHOTO_WEIGHT at every depth, not only at 1 m: without it, at
//   2.5 m the point-to-plane rows weigh 1/25 of theirs at 1 m and the photometric term
//   decides alone; measured, two laps of the synthetic room: ATE 6.3 mm without, 5.4 mm
//   with; tum_fr1_xyz_every3 13.6 / 13.2 mm, tum_fr1_xyz_37 5.5 / 5.3, tum_fr3_teddy_48 2.4 /
//   2.5). The model patch's 4 pixels must all have depth within DIST_MAX of the point's:
//   across an occluding edge the patch mixes two surfaces' intensities, which no pose
//   explains (two laps of the synthetic room: ATE 5.4 mm without the test, 2.5 mm with it;
//   the TUM sequences' ATE the same to 0.1 mm). I_c is the frame's intensity where the
//   current point was when the colour was taken: with warp_colour, the point moved by the
//   depth -> colour camera transform C (the camera's motion over the depth-colour interval
//   at this iteration's estimate, set by the host) to q = C p_c and projected, sampled
//   bilinearly; a point that leaves the colour image gives no photometric residual. C is the
//   estimated motion scaled by s = colour_scale, inverted, so an update x of the pose moves q
//   by -s (w x q + t) to first order, and J gains s [q x g_c, g_c], g_c = d pi/dq^T grad I_c
//   (the frame patch's gradient).
// Each row also adds to the cross information X (T_CROSS in tracking.glsl) its model-side
// Jacobian against the frame-side twin: [p x n, n] with the frame's own normal n (rotated into
// the model camera), and [p x g_f, g_f] with g_f the frame's intensity gradient at the point
// (forward differences at its pixel, or its colour patch's gradient rotated back), in space in
// the model camera. The tracker's health test weighs the structure both see by it.
//
// Reduction (deterministic): each invocation sums its (at most PIXELS_PER_THREAD) pixels of
// the workgroup's block of tracking_compact's list in order, then
// subgroupAdd per subgroup (a fixed order for a fixed subgroup size), one barrier, and TERMS
// invocations each add the subgroups' sums in subgroup order. Correct for any subgroup size:
// nothing assumes how many subgroups there are. (A shared-memory tree costs ~10x more on
// lavapipe, where a barrier is expensive: DESIGN.md's cost table.)
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "tracking.glsl"
#include "packing.glsl"
#include "camera.glsl"

layout(local_size_x = 64) in;
layout(constant_id = 0) const uint PIXELS_PER_THREAD = 8;
// Whether this variant sums the cross information X (T_CROSS); without it those terms are 0.
// The host runs it for the iterations at full size where the half-size system's condition
// asks for it (stages::tracking::Solve, tracking.check_signal_above; the health test reads X of
// the last), the one without it elsewhere.
layout(constant_id = 9) const bool CROSS = true;

// Every map is one 32-bit word per pixel (packing.glsl): at most 12 words read per pixel (9
// without a colour warp).
// The per-pixel reads go through storage texel buffers: on lavapipe an imageLoad is a gather,
// a storage buffer's load a loop over the lanes.
layout(set = 0, binding = 0, r32f) uniform readonly imageBuffer frame_depth;
layout(set = 0, binding = 1, r32ui) uniform readonly uimageBuffer frame_normal;
layout(set = 0, binding = 2, r32f) uniform readonly imageBuffer frame_intensity;
layout(set = 0, binding = 3, r32f) uniform readonly imageBuffer model_depth;
layout(set = 0, binding = 4, r32ui) uniform readonly uimageBuffer model_normal;
layout(set = 0, binding = 5, r32f) uniform readonly imageBuffer model_intensity;
layout(set = 0, binding = 6, r32ui) uniform readonly uimageBuffer list;
layout(std430, set = 0, binding = 7) readonly buffer Counts { uvec2 counts[]; };
layout(std430, set = 0, binding = 8) writeonly buffer Partials { float partials[]; };

shared float sub_sums[64 * TERMS];

// The invocation's sums, as named matrices and vectors rather than an array: lavapipe keeps
// them in registers (an array indexed in a loop went to scratch memory, 10x slower). For
// J = [jr, jt] (rotation, translation): H = [[rr, rt], [rt^T, tt]], b = [br, bt].
mat3 rr = mat3(0.0);
mat3 rt = mat3(0.0);
mat3 tt = mat3(0.0);
vec3 br = vec3(0.0);
vec3 bt = vec3(0.0);
// The cross information as summed, A = sum w J_m J_c^T (not symmetric): [[xrr, xrt], [xtr,
// xtt]]; X = (A + A^T) / 2 is taken once per invocation, in subgroup_sums.
mat3 xrr = mat3(0.0);
mat3 xrt = mat3(0.0);
mat3 xtr = mat3(0.0);
mat3 xtt = mat3(0.0);
// Residual sums and counts: T_RES_DEPTH .. T_PHOTO_PAIRS in order.
float res_depth = 0.0, res_photo = 0.0, inliers = 0.0, rej_dist = 0.0, rej_angle = 0.0;
float rej_invalid = 0.0, source = 0.0, depth_sum = 0.0, photo_pairs = 0.0;

// Adds w J^T J and w J^T r (outerProduct(a, b)[col][row] = a[row] b[col]).
void add_row(vec3 jr, vec3 jt, float r, float w) {
    vec3 wr = w * jr;
    vec3 wt = w * jt;
    rr += outerProduct(wr, jr);
    rt += outerProduct(wr, jt);
    tt += outerProduct(wt, jt);
    br += wr * r;
    bt += wt * r;
}

// Whether the point uv (pixels) can be sampled bilinearly in a w x h image.
bool inside(vec2 uv, int w, int h) {
    return uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= float(w - 1) && uv.y <= float(h - 1);
}

// The image gradient gi (per pixel) of the intensity seen at the point p (iz = 1 / p.z) as a
// gradient in space: d pi/dp^T gi for the pinhole pi with intrinsics k.
vec3 projected_gradient(vec2 gi, vec4 k, vec3 p, float iz) {
    vec2 s = gi * k.xy * iz;
    return vec3(s, -(s.x * p.x + s.y * p.y) * iz);
}

// Adds w J_m J_c^T to A for the row J_m = [jr, jt] and its twin J_c = [cr, ct] (4 outer
// products; the symmetric form would take 6).
void add_cross(vec3 jr, vec3 jt, vec3 cr, vec3 ct, float w) {
    vec3 wr = w * jr;
    vec3 wt = w * jt;
    xrr += outerProduct(wr, cr);
    xrt += outerProduct(wr, ct);
    xtr += outerProduct(wt, cr);
    xtt += outerProduct(wt, ct);
}

float huber(float r, float k) {
    float a = abs(r);
    return a <= k ? 1.0 : k / a;
}

// Pixel i of tracking_compact's list: its depth is in range and it has a normal.
void pixel(uint i) {
    float zc = imageLoad(frame_depth, int(i)).x;
    source += 1.0;
    uint nc_bits = imageLoad(frame_normal, int(i)).x;
    int w = int(pc.width);
    int h = int(pc.height);
    // Row and column without an integer division: (i + 0.5) / w is at least 0.5 / w from an
    // integer, far more than its rounding error for any image that fits in memory.
    float row = floor((float(i) + 0.5) / float(w));
    vec3 pcur = back_project(pc.intrinsics, vec2(float(i) - row * float(w), row), zc);
    vec3 p = (pc.t_mc * vec4(pcur, 1.0)).xyz;
    if (p.z <= 0.0) {
        rej_invalid += 1.0;
        return;
    }
    vec4 k = pc.intrinsics;
    vec2 uv = vec2(k.x * p.x / p.z + k.z, k.y * p.y / p.z + k.w);
    ivec2 q = ivec2(floor(uv + 0.5));
    if (q.x < 0 || q.y < 0 || q.x >= w || q.y >= h) {
        rej_invalid += 1.0;
        return;
    }
    uint j = uint(q.y * w + q.x);
    float zm = imageLoad(model_depth, int(j)).x;
    uint nm_bits = imageLoad(model_normal, int(j)).x;
    if (zm <= 0.0 || nm_bits == 0u || zm < DEPTH_MIN || zm > DEPTH_MAX) {
        rej_invalid += 1.0;
        return;
    }
    vec3 d = p - back_project(pc.intrinsics, vec2(q), zm);
    if (dot(d, d) > DIST_MAX * DIST_MAX) {
        rej_dist += 1.0;
        return;
    }
    vec3 nm = unpack_normal(nm_bits);
    vec3 n = mat3(pc.t_mc) * unpack_normal(nc_bits);
    if (dot(n, nm) < COS_ANGLE) {
        rej_angle += 1.0;
        return;
    }
    inliers += 1.0;
    depth_sum += p.z;
    float r = dot(nm, d);
    float wd = huber(r, HUBER_K);
    vec3 pn = cross(p, nm);
    float wn = DEPTH_NOISE ? wd * depth_noise_weight(p.z) : wd;
    add_row(pn, nm, r, wn);
    if (CROSS) {
        add_cross(pn, nm, cross(p, n), n, wn);
    }
    res_depth += wd * r * r;
    if (PHOTO_WEIGHT > 0.0 && inside(uv, w, h)) {
        // The frame's intensity: its own pixel, or where the point was at the colour's time
        // (with its part of the Jacobian).
        float ic;
        vec3 jr_c = vec3(0.0);
        vec3 jt_c = vec3(0.0);
        // The frame's own intensity gradient at the point, as a gradient in space in the model
        // camera (for X; zero where the frame's patch leaves the image).
        vec3 gf = vec3(0.0);
        if (pc.warp_colour != 0u) {
            vec3 qc = rotate(pc.colour_rot, pcur) + pc.colour_t;
            vec2 m = k.xy * qc.xy / qc.z + k.zw;
            if (qc.z <= 0.0 || !inside(m, w, h)) {
                return;
            }
            ivec2 b = min(ivec2(floor(m)), ivec2(w - 2, h - 2));
            vec2 fb = m - vec2(b);
            int c00 = b.y * w + b.x;
            float b00 = imageLoad(frame_intensity, c00).x;
            float b01 = imageLoad(frame_intensity, c00 + 1).x;
            float b10 = imageLoad(frame_intensity, c00 + w).x;
            float b11 = imageLoad(frame_intensity, c00 + w + 1).x;
            ic = mix(mix(b00, b01, fb.x), mix(b10, b11, fb.x), fb.y);
            vec2 gb = vec2(mix(b01 - b00, b11 - b10, fb.y), mix(b10 - b00, b11 - b01, fb.x));
            float izc = 1.0 / qc.z;
            vec3 gq = projected_gradient(gb, k, qc, izc);
            jt_c = pc.colour_scale * gq;
            jr_c = cross(qc, jt_c);
            if (CROSS) {
                vec4 inv = vec4(-pc.colour_rot.xyz, pc.colour_rot.w);
                gf = mat3(pc.t_mc) * rotate(inv, gq);
            }
        } else {
            ic = imageLoad(frame_intensity, int(i)).x;
            int col = int(i) - int(row) * w;
            if (CROSS && col + 1 < w && int(row) + 1 < h) {
                float ix = imageLoad(frame_intensity, int(i) + 1).x;
                float iy = imageLoad(frame_intensity, int(i) + w).x;
                gf = mat3(pc.t_mc) * projected_gradient(vec2(ix - ic, iy - ic), k, pcur, 1.0 / zc);
            }
        }
        ivec2 a = min(ivec2(floor(uv)), ivec2(w - 2, h - 2));
        vec2 f = uv - vec2(a);
        uint j00 = uint(a.y * w + a.x);
        // The patch's 4 model pixels must hold the point's surface: one without depth, or
        // more than DIST_MAX (the pairs' rejection distance) from the point's depth, lies
        // across an occluding edge, and its intensity would be mixed into the residual.
        vec4 tz = vec4(imageLoad(model_depth, int(j00)).x, imageLoad(model_depth, int(j00) + 1).x,
                       imageLoad(model_depth, int(j00) + w).x,
                       imageLoad(model_depth, int(j00) + w + 1).x);
        if (any(lessThanEqual(tz, vec4(0.0))) ||
            any(greaterThan(abs(tz - vec4(p.z)), vec4(DIST_MAX)))) {
            return;
        }
        float a00 = imageLoad(model_intensity, int(j00)).x;
        float a01 = imageLoad(model_intensity, int(j00) + 1).x;
        float a10 = imageLoad(model_intensity, int(j00) + w).x;
        float a11 = imageLoad(model_intensity, int(j00) + w + 1).x;
        float im = mix(mix(a00, a01, f.x), mix(a10, a11, f.x), f.y);
        // The gradient of that bilinear patch: the exact derivative of the residual as sampled.
        vec2 gi = vec2(mix(a01 - a00, a11 - a10, f.y), mix(a10 - a00, a11 - a01, f.x));
        float rp = im - ic;
        vec3 g = projected_gradient(gi, k, p, 1.0 / p.z);
        float wp = PHOTO_WEIGHT * huber(rp, PHOTO_HUBER);
        // With DEPTH_NOISE the row takes the point-to-plane row's depth-noise factor too, so
        // that the two terms keep PHOTO_WEIGHT's ratio at every depth (see the header).
        float wpn = DEPTH_NOISE ? wp * depth_noise_weight(p.z) : wp;
        add_row(cross(p, g) + jr_c, g + jt_c, rp, wpn);
        if (CROSS) {
            add_cross(cross(p, g), g, cross(p, gf), gf, wpn);
        }
        res_photo += wp * rp * rp;
        photo_pairs += 1.0;
    }
}

// Subgroup sums of 4 terms at once, into slots T..T+3 of this subgroup's row of sub_sums.
// Measured on lavapipe, one 640x480 iteration (before the packed maps and the pixel list): 9.2
// ms with these 9 vec4 sums, 9.5 ms with 36 scalar ones. Now (tum_fr3_teddy_48): 4.9 ms, of
// which 0.5 ms with no pixel work at all (the list, the sums and the reduction).
#define SUBGROUP_SUM4(T, V) { vec4 s_ = subgroupAdd(V); if (subgroupElect()) { uint o_ = gl_SubgroupID * TERMS + (T); sub_sums[o_] = s_.x; sub_sums[o_ + 1u] = s_.y; sub_sums[o_ + 2u] = s_.z; sub_sums[o_ + 3u] = s_.w; } }

// The subgroup sum of one term, into slot T of this subgroup's row of sub_sums.
#define SUBGROUP_SUM1(T, V) { float s_ = subgroupAdd(V); if (subgroupElect()) { sub_sums[gl_SubgroupID * TERMS + (T)] = s_; } }

// The terms in the host's layout: the upper triangle of H row by row, b, then the sums.
void subgroup_sums() {
    SUBGROUP_SUM4(0u, vec4(rr[0][0], rr[1][0], rr[2][0], rt[0][0]))
    SUBGROUP_SUM4(4u, vec4(rt[1][0], rt[2][0], rr[1][1], rr[2][1]))
    SUBGROUP_SUM4(8u, vec4(rt[0][1], rt[1][1], rt[2][1], rr[2][2]))
    SUBGROUP_SUM4(12u, vec4(rt[0][2], rt[1][2], rt[2][2], tt[0][0]))
    SUBGROUP_SUM4(16u, vec4(tt[1][0], tt[2][0], tt[1][1], tt[2][1]))
    SUBGROUP_SUM4(20u, vec4(tt[2][2], br.x, br.y, br.z))
    SUBGROUP_SUM4(24u, vec4(bt.x, bt.y, bt.z, res_depth))
    SUBGROUP_SUM4(28u, vec4(res_photo, inliers, rej_dist, rej_angle))
    SUBGROUP_SUM4(32u, vec4(rej_invalid, source, depth_sum, photo_pairs))
    if (CROSS) {
        // X = (A + A^T) / 2 ([col][row]: A's rotation-translation entry (i, j) is xrt[j][i],
        // its translation-rotation entry (j, i) is xtr[i][j]).
        mat3 srr = 0.5 * (xrr + transpose(xrr));
        mat3 srt = 0.5 * (xrt + transpose(xtr));
        mat3 stt = 0.5 * (xtt + transpose(xtt));
        SUBGROUP_SUM4(36u, vec4(srr[0][0], srr[1][0], srr[2][0], srt[0][0]))
        SUBGROUP_SUM4(40u, vec4(srt[1][0], srt[2][0], srr[1][1], srr[2][1]))
        SUBGROUP_SUM4(44u, vec4(srt[0][1], srt[1][1], srt[2][1], srr[2][2]))
        SUBGROUP_SUM4(48u, vec4(srt[0][2], srt[1][2], srt[2][2], stt[0][0]))
        SUBGROUP_SUM4(52u, vec4(stt[1][0], stt[2][0], stt[1][1], stt[2][1]))
        SUBGROUP_SUM1(56u, stt[2][2])
    }
}

void main() {
    // This workgroup's block of tracking_compact's list: a uniform number of rounds, each of
    // 64 neighbouring entries.
    uvec2 c = counts[gl_WorkGroupID.x];
    uint block = gl_WorkGroupID.x * gl_WorkGroupSize.x * PIXELS_PER_THREAD;
    uint rounds = (c.x + gl_WorkGroupSize.x - 1u) / gl_WorkGroupSize.x;
    for (uint k = 0; k < rounds; ++k) {
        uint e = k * gl_WorkGroupSize.x + gl_LocalInvocationIndex;
        if (e < c.x) {
            pixel(imageLoad(list, int(block + e)).x);
        }
    }
    if (gl_LocalInvocationIndex == 0u) {
        source += float(c.y);
        rej_invalid += float(c.y);
    }
    subgroup_sums();
    barrier();
    uint t = gl_LocalInvocationIndex;
    if (t < TERMS) {
        float s = 0.0;
        for (uint g = 0; (CROSS || t < T_CROSS) && g < gl_NumSubgroups; ++g) {
            s += sub_sums[g * TERMS + t];
        }
        partials[gl_WorkGroupID.x * TERMS + t] = s;
    }
}
