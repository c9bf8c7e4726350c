// Push constants of synthetic.comp; twin of `io::synthetic::SyntheticPush` in Rust.
layout(push_constant, std430) uniform SyntheticPush {
    mat4 t_wc;          // camera-to-world pose of the frame
    vec4 intrinsics;    // fx, fy, cx, cy in pixels
    uint width;         // pixels
    uint height;        // pixels
    uint frame;         // frame index (seeds the noise)
    uint seed;          // noise seed
    uint noise;         // 1: Kinect-like noise and missing pixels; 0: exact depth
    uint box_count;     // boxes in the scene buffer
} pc;

// One box of the room. kind: 0 = solid box, 1 = the room itself (seen from inside).
// colour.rgb is the linear albedo, or the linear emitted colour when colour.w = 1 (emitters
// and the over-exposed distractors render at that colour, whatever the lighting).
struct SceneBox {
    vec4 lo;        // xyz: min corner (world, m); w: kind
    vec4 hi;        // xyz: max corner (world, m); w: texture strength (0..1)
    vec4 colour;    // rgb linear; w: 1 = emissive
};
