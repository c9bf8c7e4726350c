// Push constants of source_undistort.comp; twin of `stages::source::UndistortPush` in Rust.
layout(push_constant, std430) uniform UndistortPush {
    vec4 intrinsics;   // fx, fy, cx, cy in pixels
    vec4 k1_k2_p1_p2;  // the distortion's radial k1, k2 and tangential p1, p2
    float k3;          // and its third radial term
    uint width;        // pixels
    uint height;       // pixels
} pc;
