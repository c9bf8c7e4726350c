//! References of `glsl/maps_intensity.comp`, `glsl/maps_pyramid.comp` and
//! `glsl/maps_normal.comp`, in f32, of the colour warp of `glsl/accumulate_merge.comp`, and the
//! twins of `glsl/common/packing.glsl`.

use glam::{Mat4, Vec2, Vec3};

use crate::io::Intrinsics;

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

/// The camera-frame point of pixel (`x`, `y`) at depth `z` (metres) with intrinsics `k`.
pub fn back_project(k: &Intrinsics, x: f32, y: f32, z: f32) -> Vec3 {
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    Vec3::new((x - cx) / fx * z, (y - cy) / fy * z, z)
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

/// GLSL's `packSnorm2x16`: each of `v` clamped to [-1, 1], times 32767, rounded; x in the low
/// half.
pub fn pack_snorm2x16(v: [f32; 2]) -> u32 {
    let q = |c: f32| ((c.clamp(-1.0, 1.0) * 32767.0).round() as i16) as u16 as u32;
    q(v[0]) | q(v[1]) << 16
}

/// GLSL's `unpackSnorm2x16`.
pub fn unpack_snorm2x16(bits: u32) -> [f32; 2] {
    let u = |h: u32| ((h as u16 as i16) as f32 / 32767.0).clamp(-1.0, 1.0);
    [u(bits & 0xffff), u(bits >> 16)]
}

fn sign_not_zero(v: f32) -> f32 {
    if v >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Twin of `pack_normal` in `glsl/common/packing.glsl`: a unit normal, octahedral, in two
/// snorm16; 0 = no normal.
pub fn pack_normal(n: Vec3) -> u32 {
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    let (mut px, mut py) = (n.x / l1, n.y / l1);
    if n.z < 0.0 {
        (px, py) = (
            (1.0 - py.abs()) * sign_not_zero(px),
            (1.0 - px.abs()) * sign_not_zero(py),
        );
    }
    pack_snorm2x16([px, py])
}

/// Twin of `unpack_normal` in `glsl/common/packing.glsl`.
pub fn unpack_normal(bits: u32) -> Vec3 {
    let [px, py] = unpack_snorm2x16(bits);
    let mut n = Vec3::new(px, py, 1.0 - px.abs() - py.abs());
    if n.z < 0.0 {
        (n.x, n.y) = (
            (1.0 - py.abs()) * sign_not_zero(px),
            (1.0 - px.abs()) * sign_not_zero(py),
        );
    }
    n.normalize()
}
