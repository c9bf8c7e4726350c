//! Reference of `glsl/common/colour.glsl`: the sRGB transfer function (IEC 61966-2-1), and
//! RGB8 images sampled between pixels.

use glam::Vec2;

use crate::cpu::maps::bilinear;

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
