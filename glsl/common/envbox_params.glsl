// Push constants of envbox_scatter.comp; twin of `stages::envbox::EnvboxPush` in Rust.
// (envbox_update.comp has its own block.)
layout(push_constant, std430) uniform EnvboxPush {
    mat4 t_wc;          // camera-to-world pose of the frame
    vec4 intrinsics;    // fx, fy, cx, cy in pixels
    vec4 centre;        // xyz: box centre (world, m); w: half-extent of the box (m)
    uint width;         // image width, pixels
    uint height;        // image height, pixels
    uint face_size;     // texels per face side (N)
    float alpha;        // eq. 2 lower bound, m
    float beta;         // eq. 2 upper bound, m
} pc;
