// Push constants of maps_intensity.comp, maps_pyramid.comp and maps_normal.comp; twin of
// `stages::maps::MapsPush` in Rust.
layout(push_constant, std430) uniform MapsPush {
    vec4 intrinsics;    // fx, fy, cx, cy of the level written, in its pixels
    uint width;         // pixels of the level written
    uint height;        // pixels of the level written
    uint src_width;     // pixels of the level read (maps_pyramid: the finer level)
    uint src_height;    // pixels of the level read
    float range_cutoff; // 3 sigma_range, m: maps_pyramid averages depths this close to the top-left one
    int normal_step;    // pixels: maps_normal's central differences span +-normal_step
} pc;
