//! References of `glsl/maps_intensity.comp`, `glsl/maps_pyramid.comp` and
//! `glsl/maps_normal.comp`, in f32, of the colour warp of `glsl/accumulate_merge.comp`, and the
//! twins of `glsl/common/packing.glsl`.

use glam::{Mat4, Vec2};

use crate::abi::camera::back_project;
use crate::abi::packing::pack_normal;
use crate::camera::Intrinsics;

/// Rec. 601 luma of sRGB-encoded RGB8 (`rgb` interleaved), 0..1, per pixel.
pub fn intensity(rgb: &[u8]) -> Vec<f32> {
    rgb.chunks_exact(3)
        .map(|c| {
            let f = |v: u8| v as f32 / 255.0;
            f(c[0]) * 0.299 + f(c[1]) * 0.587 + f(c[2]) * 0.114
        })
        .collect()
}

/// The intensity `luma` (at its colour's time) at the depth's time, as `accumulate_merge.comp`
/// takes it: `luma` sampled bilinearly at each pixel's [`colour_position`], or at its own pixel
/// where there is none.
pub fn intensity_at_depth_time(
    luma: &[f32],
    depth: &[f32],
    w: usize,
    h: usize,
    k: &Intrinsics,
    colour_from_depth: &Mat4,
) -> Vec<f32> {
    (0..w * h)
        .map(
            |i| match colour_position(i, depth, w, h, k, colour_from_depth) {
                Some(uv) => bilinear(luma, w, h, uv),
                None => luma[i],
            },
        )
        .collect()
}

/// Where pixel `i`'s point was in a colour image taken at another time (`w` x `h`, the depth's
/// intrinsics `k`): back-projected at its `depth`, moved by `colour_from_depth` (the depth
/// camera -> colour camera transform) and projected. `None` without depth, or when the point
/// leaves the image.
pub fn colour_position(
    i: usize,
    depth: &[f32],
    w: usize,
    h: usize,
    k: &Intrinsics,
    colour_from_depth: &Mat4,
) -> Option<Vec2> {
    let z = depth[i];
    if z <= 0.0 {
        return None;
    }
    let p = back_project(k, (i % w) as f32, (i / w) as f32, z);
    let q = colour_from_depth.transform_point3(p);
    let (u, v) = (
        k.fx as f32 * q.x / q.z + k.cx as f32,
        k.fy as f32 * q.y / q.z + k.cy as f32,
    );
    let inside = u >= 0.0 && v >= 0.0 && u <= (w - 1) as f32 && v <= (h - 1) as f32;
    (q.z > 0.0 && inside).then_some(Vec2::new(u, v))
}

/// `image` (`width` wide) sampled bilinearly at `uv` (pixels, within the image).
pub fn bilinear(image: &[f32], width: usize, height: usize, uv: Vec2) -> f32 {
    let ax = (uv.x.floor() as usize).min(width - 2);
    let ay = (uv.y.floor() as usize).min(height - 2);
    let f = uv - Vec2::new(ax as f32, ay as f32);
    let j = ay * width + ax;
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    lerp(
        lerp(image[j], image[j + 1], f.x),
        lerp(image[j + width], image[j + width + 1], f.x),
        f.y,
    )
}

/// One pyramid level down: `(depth, intensity, width, height)` of the coarser level
/// (`width / 2` x `height / 2`). Depth: mean of the 2x2 block's valid depths within
/// `range_cutoff` metres of the top-left depth, missing when that is missing. Intensity: the
/// 2x2 mean.
pub fn pyramid_down(
    depth: &[f32],
    intensity: &[f32],
    width: usize,
    height: usize,
    range_cutoff: f32,
) -> (Vec<f32>, Vec<f32>, usize, usize) {
    let (w, h) = ((width / 2).max(1), (height / 2).max(1));
    let mut d = vec![0.0f32; w * h];
    let mut c = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let s = 2 * y * width + 2 * x;
            let idx = [s, s + 1, s + width, s + width + 1];
            let d0 = depth[s];
            let (mut sum, mut n) = (0.0f32, 0.0f32);
            for &i in &idx {
                if depth[i] > 0.0 && (depth[i] - d0).abs() <= range_cutoff {
                    sum += depth[i];
                    n += 1.0;
                }
            }
            d[y * w + x] = if d0 > 0.0 { sum / n } else { 0.0 };
            c[y * w + x] = idx.iter().map(|&i| intensity[i]).sum::<f32>() * 0.25;
        }
    }
    (d, c, w, h)
}

/// The normal map of one level (see `glsl/maps_normal.comp`), packed as [`pack_normal`]
/// (0 = no normal: central differences over +-`step` pixels need all 5 depths).
pub fn normals(
    depth: &[f32],
    width: usize,
    height: usize,
    k: &Intrinsics,
    step: usize,
) -> Vec<u32> {
    let bp = |x: usize, y: usize, z: f32| back_project(k, x as f32, y as f32, z);
    let n = width * height;
    let mut normal = vec![0u32; n];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let (s, z) = (step, depth[i]);
            if x < s || y < s || x + s >= width || y + s >= height {
                continue;
            }
            let (zl, zr, zu, zd) = (
                depth[i - s],
                depth[i + s],
                depth[i - s * width],
                depth[i + s * width],
            );
            if z > 0.0 && zl > 0.0 && zr > 0.0 && zu > 0.0 && zd > 0.0 {
                let dx = bp(x + s, y, zr) - bp(x - s, y, zl);
                let dy = bp(x, y + s, zd) - bp(x, y - s, zu);
                let c = dy.cross(dx);
                let len = c.length();
                if len > 0.0 {
                    let mut c = c / len;
                    if c.dot(bp(x, y, z)) > 0.0 {
                        c = -c;
                    }
                    normal[i] = pack_normal(c);
                }
            }
        }
    }
    normal
}
