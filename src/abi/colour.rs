//! The Rust twin of `glsl/common/colour.glsl`: the sRGB transfer.

/// sRGB-encoded (0..1) to linear.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c > 0.04045 {
        ((c + 0.055) / 1.055).powf(2.4)
    } else {
        c / 12.92
    }
}

/// Linear to sRGB-encoded, clamped to 0..1.
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c > 0.003_130_8 {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    } else {
        c * 12.92
    }
}

/// Linear RGB to packed sRGB8 (r in the low byte, alpha 255), as `pack_srgb8` in colour.glsl.
pub fn pack_srgb8(linear: [f32; 3]) -> u32 {
    let b = linear.map(|c| (linear_to_srgb(c) * 255.0).round() as u32);
    b[0] | (b[1] << 8) | (b[2] << 16) | 0xff00_0000
}

/// Packed RGB8 to its three channels in 0..1 (still sRGB-encoded), as `unpack_rgb8`.
pub fn unpack_rgb8(c: u32) -> [f32; 3] {
    [c & 0xff, (c >> 8) & 0xff, (c >> 16) & 0xff].map(|b| b as f32 / 255.0)
}
