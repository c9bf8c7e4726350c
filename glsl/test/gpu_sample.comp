#version 460
// Test kernel of tests/gpu.rs (not used by the engine): reads a uniform block, samples every
// layer of a 2D array image at each texel centre, and a cube image along the six axes.
layout(local_size_x = 8, local_size_y = 8) in;

// Twin of `FrameConstants` in tests/gpu.rs.
layout(std140, set = 0, binding = 0) uniform Frame {
    uint layers;   // layers of `layered`
    uint size;     // texels a side of `layered`
    float offset;  // added to every sample
    float unused;
} frame;
layout(set = 0, binding = 1) uniform sampler2DArray layered;
layout(set = 0, binding = 2) uniform samplerCube cube;
layout(std430, set = 0, binding = 3) writeonly buffer Samples { float samples[]; };

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    uint n = frame.size;
    if (p.x >= n || p.y >= n) {
        return;
    }
    vec2 uv = (vec2(p) + 0.5) / float(n);
    for (uint l = 0; l < frame.layers; ++l) {
        samples[(l * n + p.y) * n + p.x] = texture(layered, vec3(uv, float(l))).x + frame.offset;
    }
    if (p == uvec2(0)) {
        uint base = frame.layers * n * n;
        const vec3 axes[6] = vec3[6](vec3(1, 0, 0), vec3(-1, 0, 0), vec3(0, 1, 0),
                                     vec3(0, -1, 0), vec3(0, 0, 1), vec3(0, 0, -1));
        for (uint f = 0; f < 6; ++f) {
            samples[base + f] = texture(cube, axes[f]).x;
        }
    }
}
