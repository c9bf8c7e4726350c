//! Reference of `glsl/accumulate_warp.comp` and `glsl/accumulate_merge.comp`: eq. 1, in f32.

use glam::{Mat3, Mat4, Vec2, Vec4Swizzles};

use crate::abi::camera::back_project;
use crate::abi::packing::unpack_normal;
use crate::camera::Intrinsics;
use crate::config::AccumulateConfig;
use crate::cpu::maps::{bilinear, intensity_at_depth_time};

/// Warps the accumulated `model_depth` (at the model camera) by `motion` = (`t_cm`, model
/// camera -> current camera; the map's packed normals) with a depth test (nearest wins), each
/// point's depth taken where its pixel's ray meets the point's tangent plane, samples
/// `model_intensity` bilinearly where each pixel's ray meets the warped depth, then merges the
/// new `depth` / `intensity` per eq. 1, the new intensity moved to the depth's time by
/// `colour_from_depth` when given (`cpu::maps::intensity_at_depth_time`). Returns the new map.
#[allow(clippy::too_many_arguments)]
pub fn accumulate(
    model_depth: &[f32],
    model_intensity: &[f32],
    depth: &[f32],
    intensity: &[f32],
    motion: Option<(&Mat4, &[u32])>,
    colour_from_depth: Option<&Mat4>,
    width: usize,
    height: usize,
    k: &Intrinsics,
    cfg: &AccumulateConfig,
) -> (Vec<f32>, Vec<f32>) {
    let n = width * height;
    let warped =
        colour_from_depth.map(|c| intensity_at_depth_time(intensity, depth, width, height, k, c));
    let intensity = warped.as_deref().unwrap_or(intensity);
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    // Depth bits of the winner per pixel.
    let mut warp: Vec<Option<u32>> = vec![None; n];
    if let Some((t, normal)) = motion {
        let rot = Mat3::from_mat4(*t);
        for y in 0..height {
            for x in 0..width {
                let i = y * width + x;
                let z = model_depth[i];
                if z <= 0.0 {
                    continue;
                }
                let v = back_project(k, x as f32, y as f32, z);
                let c = (*t * v.extend(1.0)).xyz();
                if c.z <= 0.0 {
                    continue;
                }
                let qx = (fx * c.x / c.z + cx + 0.5).floor();
                let qy = (fy * c.y / c.z + cy + 0.5).floor();
                if qx < 0.0 || qy < 0.0 || qx >= width as f32 || qy >= height as f32 {
                    continue;
                }
                let mut zq = c.z;
                if normal[i] != 0 {
                    let n = rot * unpack_normal(normal[i]);
                    let ray = back_project(k, qx, qy, 1.0);
                    let dn = n.dot(ray);
                    if dn.abs() >= 0.1 * ray.length() {
                        zq = n.dot(c) / dn;
                    }
                }
                let j = qy as usize * width + qx as usize;
                let key = zq.to_bits();
                if warp[j].is_none_or(|w| key < w) {
                    warp[j] = Some(key);
                }
            }
        }
    }
    let mut out_d = vec![0.0f32; n];
    let mut out_c = vec![0.0f32; n];
    let t_mc = motion.map(|m| m.0.inverse()).unwrap_or(Mat4::IDENTITY);
    for i in 0..n {
        let (d, c) = (depth[i], intensity[i]);
        let (x, y) = ((i % width) as f32, (i / width) as f32);
        let prev = warp[i].map(|bits| {
            let dp = f32::from_bits(bits);
            let v = back_project(k, x, y, dp);
            let m = (t_mc * v.extend(1.0)).xyz();
            let u = (fx * m.x / m.z + cx).clamp(0.0, (width - 1) as f32);
            let w = (fy * m.y / m.z + cy).clamp(0.0, (height - 1) as f32);
            (
                dp,
                bilinear(model_intensity, width, height, Vec2::new(u, w)),
            )
        });
        let (od, oc) = match prev {
            Some((dp, cp)) if d <= 0.0 => (dp, cp),
            Some((dp, cp)) if (d - dp).abs() <= cfg.delta => (
                cfg.blend * d + (1.0 - cfg.blend) * dp,
                cfg.blend * c + (1.0 - cfg.blend) * cp,
            ),
            _ => (d, c),
        };
        out_d[i] = od;
        out_c[i] = oc;
    }
    (out_d, out_c)
}
