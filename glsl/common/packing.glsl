// One 32-bit word per map texel for the maps the tracking kernel reads: a normal or a gradient
// in one word instead of four or two, and no vertex map (the depth is back-projected). The
// associate kernel reads 13 words per pixel instead of 29. Measured on lavapipe (2 cores,
// tum_fr3_teddy_48, medians of 3 interleaved runs): one 640x480 Gauss-Newton iteration 8.9 ->
// 8.3 ms, the maps stage 15.5 -> 12.6 ms. Twin of `cpu::maps::{pack_normal, unpack_normal,
// pack_gradient, unpack_gradient}` in Rust.

vec2 sign_not_zero(vec2 v) {
    return vec2(v.x >= 0.0 ? 1.0 : -1.0, v.y >= 0.0 ? 1.0 : -1.0);
}

// A unit normal, octahedral (Cigolle et al., JCGT 2014) in two snorm16: within 1e-4 rad.
// 0 means "no normal": it would decode to +z, away from the camera, which no valid normal
// (they face the camera) is.
uint pack_normal(vec3 n) {
    vec2 p = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    if (n.z < 0.0) {
        p = (1.0 - abs(p.yx)) * sign_not_zero(p);
    }
    return packSnorm2x16(p);
}

vec3 unpack_normal(uint bits) {
    vec2 p = unpackSnorm2x16(bits);
    vec3 n = vec3(p, 1.0 - abs(p.x) - abs(p.y));
    if (n.z < 0.0) {
        n.xy = (1.0 - abs(n.yx)) * sign_not_zero(n.xy);
    }
    return normalize(n);
}

// An intensity gradient (d/dx, d/dy of an intensity in 0..1 by central differences, so each
// within +-0.5) in two snorm16: steps of 1.5e-5.
uint pack_gradient(vec2 g) {
    return packSnorm2x16(2.0 * g);
}

vec2 unpack_gradient(uint bits) {
    return 0.5 * unpackSnorm2x16(bits);
}
