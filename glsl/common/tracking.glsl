// Push constants of tracking_compact.comp, tracking_associate.comp and tracking_reduce.comp;
// twin of `stages::tracking::TrackingPush` in Rust. The configuration (thresholds, weights) is
// in specialization constants below: it is fixed for a run.
layout(push_constant, std430) uniform TrackingPush {
    mat4 t_mc;          // current camera -> model camera (the pose being estimated)
    vec4 intrinsics;    // fx, fy, cx, cy of the level, in its pixels
    vec4 colour_rot;    // with warp_colour: the depth camera -> colour camera rotation (unit quaternion x, y, z, w)
    vec3 colour_t;      // and its translation, m
    uint warp_colour;   // 1: the frame's colour was taken at another time than its depth
    uint width;         // pixels of the level
    uint height;        // pixels of the level
    uint rows;          // tracking_reduce: workgroup partial rows to sum
    float colour_scale; // with warp_colour: the colour's interval over the estimated motion's (how the transform follows the pose)
} pc;

layout(constant_id = 1) const float DIST_MAX = 0.1;      // m: pairs further apart are rejected (distance)
layout(constant_id = 2) const float COS_ANGLE = 0.9397;   // cos of the largest normal angle: pairs below are rejected (angle)
layout(constant_id = 3) const float HUBER_K = 0.02;      // m: Huber threshold of the point-to-plane residual
layout(constant_id = 4) const float PHOTO_WEIGHT = 0.005; // weight of the photometric residual (per intensity^2, against m^2 at 1 m); 0 = ICP only
layout(constant_id = 5) const float PHOTO_HUBER = 0.1;   // Huber threshold of the photometric residual, in intensity (0..1)
layout(constant_id = 6) const float DEPTH_MIN = 0.3;     // m: depths outside [DEPTH_MIN, DEPTH_MAX] are not used
layout(constant_id = 7) const float DEPTH_MAX = 4.0;     // m
layout(constant_id = 8) const bool DEPTH_NOISE = true;   // weight the rows (point-to-plane and photometric) by the depth noise at their point (depth_noise_weight)

#include "depth_noise.glsl"

// The inverse variance of that noise at depth z relative to 1 m: a point-to-plane row's weight,
// so that far (noisier) depth counts less. Twin of `cpu::tracking::depth_noise_weight`.
float depth_noise_weight(float z) {
    float s = depth_sigma(1.0) / depth_sigma(z);
    return s * s;
}

// The reduced system: TERMS floats. 0..20 the upper triangle of H (row-major), 21..26 b =
// sum w J r, then the sums below, then 36..56 the upper triangle of the cross information X
// (T_CROSS).
const uint TERMS = 57;
const uint T_RES_DEPTH = 27;    // sum w r^2 of the point-to-plane residuals, m^2
const uint T_RES_PHOTO = 28;    // sum lambda w r^2 of the photometric residuals
const uint T_INLIERS = 29;      // pairs that passed both tests
const uint T_REJ_DIST = 30;     // pairs rejected by distance
const uint T_REJ_ANGLE = 31;    // pairs rejected by normal angle
const uint T_REJ_INVALID = 32;  // usable current pixels without a valid model pixel or normal
const uint T_SOURCE = 33;       // current pixels with depth in range
const uint T_DEPTH_SUM = 34;    // sum of the inliers' depths (for the condition's scale), m
const uint T_PHOTO_PAIRS = 35;  // pairs that gave a photometric residual
// X = sum w (J_m J_c^T + J_c J_m^T) / 2: each row's Jacobian J_m (from the model's normal or
// intensity gradient, as in H) against J_c, the same row's Jacobian from the frame's own normal
// or intensity gradient at the point. Noise in the model and in the frame is independent, so it
// adds to H but not, on average, to X: X holds the structure both see (stages::tracking::System).
const uint T_CROSS = 36;
