//! Reference of `glsl/bilateral.comp`: the missing-aware bilateral depth filter, in f32.

use crate::config::BilateralConfig;

/// Filters `depth` (metres, 0 = missing, `width` x `height`, row-major) as DESIGN.md stage 2
/// defines: taps in the disc of radius `radius`, weight exp(-r^2 / 2 sigma_space^2) *
/// exp(-dz^2 / 2 sigma_range^2) (computed as one exp), no weight for missing or outside neighbours or
/// for |dz| > 3 sigma_range; a missing centre stays missing.
pub fn bilateral(depth: &[f32], width: usize, height: usize, cfg: &BilateralConfig) -> Vec<f32> {
    let r = cfg.radius as i32;
    let space_coeff = -1.0 / (2.0 * cfg.sigma_space * cfg.sigma_space);
    let range_coeff = -1.0 / (2.0 * cfg.sigma_range * cfg.sigma_range);
    let cutoff = 3.0 * cfg.sigma_range;
    let mut out = vec![0.0f32; width * height];
    for y in 0..height as i32 {
        for x in 0..width as i32 {
            let c = depth[(y as usize) * width + x as usize];
            if c <= 0.0 {
                continue;
            }
            let (mut sw, mut swz) = (0.0f32, 0.0f32);
            for dy in -r..=r {
                for dx in -r..=r {
                    if dx * dx + dy * dy > r * r {
                        continue;
                    }
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= width as i32 || ny >= height as i32 {
                        continue;
                    }
                    let z = depth[ny as usize * width + nx as usize];
                    let dz = z - c;
                    if z <= 0.0 || dz.abs() > cutoff {
                        continue;
                    }
                    let w = ((dx * dx + dy * dy) as f32 * space_coeff).exp()
                        * (dz * dz * range_coeff).exp();
                    sw += w;
                    swz += w * z;
                }
            }
            out[y as usize * width + x as usize] = swz / sw;
        }
    }
    out
}
