//! Reference of `glsl/source_undistort.comp`: the colour registered to the depth's pinhole.

use glam::Vec2;

use crate::camera::{Distortion, Intrinsics};
use crate::cpu::colour::{bilinear_rgb, rgb_planes};

/// Where pixel `(x, y)` of the pinhole camera `k` is in the `w` x `h` colour image that the
/// lens `d` took (pixels), and by how far it is inside that image (pixels; negative outside).
pub fn distorted_position(
    k: &Intrinsics,
    d: &Distortion,
    x: u32,
    y: u32,
    w: u32,
    h: u32,
) -> (Vec2, f64) {
    let (u, v) = d.distort_pixel(k, x as f64, y as f64);
    let margin = u.min(v).min((w - 1) as f64 - u).min((h - 1) as f64 - v);
    (Vec2::new(u as f32, v as f32), margin)
}

/// The colour `rgb` (RGB8 as the lens `d` took it) resampled to the pinhole `k`, and the depth
/// with the pixels that the colour camera did not see cleared (their colour is the image's
/// nearest pixel's).
pub fn undistort(
    depth: &[f32],
    rgb: &[u8],
    w: u32,
    h: u32,
    k: &Intrinsics,
    d: &Distortion,
) -> (Vec<f32>, Vec<u8>) {
    let (wu, hu) = (w as usize, h as usize);
    let planes = rgb_planes(rgb);
    let mut depth = depth.to_vec();
    let mut out = vec![0u8; rgb.len()];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let (m, margin) = distorted_position(k, d, x, y, w, h);
            if margin >= 0.0 {
                let c = bilinear_rgb(&planes, wu, hu, m);
                for (o, v) in out[3 * i..3 * i + 3].iter_mut().zip(c) {
                    *o = (v + 0.5).floor() as u8;
                }
            } else {
                depth[i] = 0.0;
                let n = (m + Vec2::splat(0.5))
                    .floor()
                    .clamp(Vec2::ZERO, Vec2::new((w - 1) as f32, (h - 1) as f32));
                let j = n.y as usize * wu + n.x as usize;
                out[3 * i..3 * i + 3].copy_from_slice(&rgb[3 * j..3 * j + 3]);
            }
        }
    }
    (depth, out)
}
