//! Reference of `glsl/source_undistort.comp`: the colour registered to the depth's pinhole.

use glam::Vec2;

use crate::cpu::maps::bilinear;
use crate::io::{Distortion, Intrinsics};

/// Where pixel `(x, y)` of the pinhole camera `k` is in the `w` x `h` colour image that the
/// lens `d` took (pixels, in f32 as the kernel computes it), and whether it is inside it.
pub fn distorted_position(
    k: &Intrinsics,
    d: &Distortion,
    x: u32,
    y: u32,
    w: u32,
    h: u32,
) -> (Vec2, bool) {
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    let v = Vec2::new((x as f32 - cx) / fx, (y as f32 - cy) / fy);
    let (k1, k2, p1, p2, k3) = (
        d.k1 as f32,
        d.k2 as f32,
        d.p1 as f32,
        d.p2 as f32,
        d.k3 as f32,
    );
    let r2 = v.dot(v);
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    let t = Vec2::new(
        2.0 * p1 * v.x * v.y + p2 * (r2 + 2.0 * v.x * v.x),
        p1 * (r2 + 2.0 * v.y * v.y) + 2.0 * p2 * v.x * v.y,
    );
    let m = Vec2::new(fx, fy) * (v * radial + t) + Vec2::new(cx, cy);
    let inside = m.x >= 0.0 && m.y >= 0.0 && m.x <= (w - 1) as f32 && m.y <= (h - 1) as f32;
    (m, inside)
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
    let channels: Vec<Vec<f32>> = (0..3)
        .map(|c| {
            rgb.iter()
                .skip(c)
                .step_by(3)
                .map(|&v| v as f32 / 255.0)
                .collect()
        })
        .collect();
    let mut depth = depth.to_vec();
    let mut out = vec![0u8; rgb.len()];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let (m, inside) = distorted_position(k, d, x, y, w, h);
            if inside {
                for (c, channel) in channels.iter().enumerate() {
                    out[3 * i + c] = (bilinear(channel, wu, hu, m) * 255.0 + 0.5).floor() as u8;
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
