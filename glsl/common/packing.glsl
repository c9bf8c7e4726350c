// A unit normal in one 32-bit word instead of four: with no vertex map (the depth is
// back-projected) and no gradient map (the bilinear patch is differentiated), the associate
// kernel reads 9 words per pixel instead of 29 (DESIGN.md's lavapipe costs: each word read is
// a load per lane). Twin of `cpu::maps::{pack_normal, unpack_normal}` in Rust.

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
