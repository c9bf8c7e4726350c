//! Reference of `glsl/lights.comp`: per cell of every face, the observed texels, the light
//! candidates and the sums of their directions, distances and colours.

use glam::DVec3;

use crate::abi::colour::linear_to_srgb;
use crate::abi::envbox::face_direction;
use crate::abi::lights::CellSums;
use crate::config::LightsConfig;

/// The cell sums of a box with `n` x `n` faces (face-major texels and counts).
pub fn cells(texels: &[[f32; 4]], counts: &[u32], n: u32, cfg: &LightsConfig) -> Vec<CellSums> {
    let per_side = n / cfg.cell;
    let mut out = Vec::with_capacity(6 * (per_side * per_side) as usize);
    for face in 0..6usize {
        for cv in 0..per_side {
            for cu in 0..per_side {
                let mut s = CellSums::default();
                let mut dir = DVec3::ZERO;
                let mut colour = [0.0f64; 3];
                let mut distance = 0.0f64;
                let mut observed = [0.0f32; 3];
                for j in cv * cfg.cell..(cv + 1) * cfg.cell {
                    for i in cu * cfg.cell..(cu + 1) * cfg.cell {
                        let t = (face * n as usize + j as usize) * n as usize + i as usize;
                        if counts[t] == 0 {
                            continue;
                        }
                        s.observed += 1;
                        let c = texels[t];
                        // In the kernel's order and precision.
                        for k in 0..3 {
                            observed[k] += c[k];
                        }
                        let srgb = [
                            linear_to_srgb(c[0]),
                            linear_to_srgb(c[1]),
                            linear_to_srgb(c[2]),
                        ];
                        let v = srgb[0].max(srgb[1]).max(srgb[2]);
                        let sat = if v > 0.0 {
                            (v - srgb[0].min(srgb[1]).min(srgb[2])) / v
                        } else {
                            0.0
                        };
                        if v >= cfg.min_value
                            && sat <= cfg.max_saturation
                            && c[3] >= cfg.min_distance
                        {
                            s.candidates += 1;
                            distance += c[3] as f64;
                            let uv = [(i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64];
                            dir += face_direction(face, uv);
                            for k in 0..3 {
                                colour[k] += c[k] as f64;
                            }
                        }
                    }
                }
                s.distance = distance as f32;
                s.direction = [dir.x as f32, dir.y as f32, dir.z as f32, 0.0];
                s.colour = [colour[0] as f32, colour[1] as f32, colour[2] as f32, 0.0];
                s.observed_colour = [observed[0], observed[1], observed[2], 0.0];
                out.push(s);
            }
        }
    }
    out
}
