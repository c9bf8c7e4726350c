// Push constants of bilateral.comp; twin of `stages::bilateral::BilateralPush` in Rust.
layout(push_constant, std430) uniform BilateralPush {
    uint width;             // pixels
    uint height;            // pixels
    float space_coeff;      // -log2(e) / (2 sigma_space^2), per pixel^2 (an exp2 coefficient)
    float range_coeff;      // -log2(e) / (2 sigma_range^2), per m^2 (an exp2 coefficient)
    float range_cutoff;     // 3 sigma_range, m: a neighbour further away in depth gets no weight
} pc;
