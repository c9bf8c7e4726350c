// Push constants of composite.comp; twin of `abi::composite::CompositePush` in Rust.
layout(push_constant, std430) uniform CompositePush {
    uint width;     // image width, pixels
    uint height;    // image height, pixels
} pc;
