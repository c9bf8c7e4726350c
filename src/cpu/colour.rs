//! Reference of `glsl/common/colour.glsl`: the sRGB transfer function (IEC 61966-2-1), and
//! RGB8 images sampled between pixels.

use glam::Vec2;

use crate::cpu::maps::bilinear;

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

/// An RGB8 image (interleaved) as three planes of sRGB-encoded values in 0..1.
pub fn rgb_planes(rgb: &[u8]) -> [Vec<f32>; 3] {
    std::array::from_fn(|c| {
        rgb.iter()
            .skip(c)
            .step_by(3)
            .map(|&v| v as f32 / 255.0)
            .collect()
    })
}

/// The `w` x `h` image `planes` sampled bilinearly at `uv` (pixels, within the image), per
/// channel, in 0..255 (unrounded).
pub fn bilinear_rgb(planes: &[Vec<f32>; 3], w: usize, h: usize, uv: Vec2) -> [f32; 3] {
    std::array::from_fn(|c| bilinear(&planes[c], w, h, uv) * 255.0)
}
