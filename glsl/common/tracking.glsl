// Push constants of tracking_associate.comp and tracking_reduce.comp; twin of
// `stages::tracking::TrackingPush` in Rust.
layout(push_constant, std430) uniform TrackingPush {
    mat4 t_mc;          // current camera -> model camera (the pose being estimated)
    vec4 intrinsics;    // fx, fy, cx, cy of the level, in its pixels
    uint width;         // pixels of the level
    uint height;        // pixels of the level
    float dist_max;     // m: pairs further apart are rejected (distance)
    float cos_angle;    // cos of the largest normal angle: pairs below are rejected (angle)
    float huber_k;      // m: Huber threshold of the point-to-plane residual
    float photo_weight; // weight of the photometric residual (per intensity^2, against m^2); 0 = ICP only
    float photo_huber;  // Huber threshold of the photometric residual, in intensity (0..1)
    float depth_min;    // m: depths outside [depth_min, depth_max] are not used
    float depth_max;    // m
    uint rows;          // tracking_reduce: workgroup partial rows to sum
} pc;

// The reduced system: TERMS floats. 0..20 the upper triangle of H (row-major), 21..26 b =
// sum w J r, then the sums below.
const uint TERMS = 36;
const uint T_RES_DEPTH = 27;    // sum w r^2 of the point-to-plane residuals, m^2
const uint T_RES_PHOTO = 28;    // sum lambda w r^2 of the photometric residuals
const uint T_INLIERS = 29;      // pairs that passed both tests
const uint T_REJ_DIST = 30;     // pairs rejected by distance
const uint T_REJ_ANGLE = 31;    // pairs rejected by normal angle
const uint T_REJ_INVALID = 32;  // usable current pixels without a valid model pixel or normal
const uint T_SOURCE = 33;       // current pixels with depth in range
const uint T_DEPTH_SUM = 34;    // sum of the inliers' depths (for the condition's scale), m
const uint T_PHOTO_PAIRS = 35;  // pairs that gave a photometric residual
