// Push constants of lights.comp; twin of `stages::lights::LightsPush` in Rust.
layout(push_constant, std430) uniform LightsPush {
    uint face_size;         // texels per face side (N)
    uint cell;              // texels per cell side
    float min_value;        // HSV value of a candidate, >= (sRGB)
    float max_saturation;   // HSV saturation of a candidate, <=
    float min_distance;     // distance of a candidate from the centre, >= (m)
    float reject_linear;    // a texel whose brightest linear channel is below this cannot reach
                            // min_value in sRGB (set a little below the exact bound)
} pc;

// One cell's sums, read by the host. Twin of `stages::lights::CellSums`.
struct CellSums {
    uint observed;      // texels observed at least once
    uint candidates;    // over-exposed texels far enough from the centre
    float distance;     // sum of the candidates' distances (m)
    float pad;
    vec4 direction;     // xyz: sum of the candidates' unit directions
    vec4 colour;        // rgb: sum of the candidates' linear colours
    vec4 observed_colour;  // rgb: sum of the observed texels' linear colours (L_a, stage 8)
};
