// Push constants of accumulate_warp.comp and accumulate_merge.comp; twin of
// `stages::accumulate::AccumulatePush` in Rust.
layout(push_constant, std430) uniform AccumulatePush {
    mat4 t_cm;          // model camera -> current camera
    vec4 intrinsics;    // fx, fy, cx, cy in pixels (the same camera for both)
    uint width;         // pixels
    uint height;        // pixels
    float delta;        // m: eq. 1's |D - Dprev| above which D is taken
    float blend;        // eq. 1's weight of the new D (0.2)
    vec4 colour_rot;    // with warp_colour: the depth camera -> colour camera rotation (unit quaternion x, y, z, w)
    vec3 colour_t;      // and its translation, m
    uint warp_colour;   // 1: the new intensity is at its colour's time, another than the depth's
} pc;
