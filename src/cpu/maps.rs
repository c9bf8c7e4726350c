//! References of `glsl/maps_intensity.comp`, `glsl/maps_pyramid.comp` and
//! `glsl/maps_vertex.comp`, in f32.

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

/// Vertex, normal and gradient maps of one level.
pub type VertexNormalGradient = (Vec<[f32; 4]>, Vec<[f32; 4]>, Vec<[f32; 2]>);

/// Vertex, normal and gradient maps of one level (see `glsl/maps_vertex.comp`): vertices and
/// normals as `[x, y, z, valid]` (central differences over +-`step` pixels), gradients as
/// `[d/dx, d/dy]`.
pub fn vertex_normal_gradient(
    depth: &[f32],
    intensity: &[f32],
    width: usize,
    height: usize,
    k: &Intrinsics,
    step: usize,
) -> VertexNormalGradient {
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    let bp = |x: usize, y: usize, z: f32| {
        glam::Vec3::new((x as f32 - cx) / fx * z, (y as f32 - cy) / fy * z, z)
    };
    let n = width * height;
    let mut vertex = vec![[0.0f32; 4]; n];
    let mut normal = vec![[0.0f32; 4]; n];
    let mut gradient = vec![[0.0f32; 2]; n];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let z = depth[i];
            if z > 0.0 {
                let v = bp(x, y, z);
                vertex[i] = [v.x, v.y, v.z, 1.0];
            }
            if x == 0 || y == 0 || x + 1 >= width || y + 1 >= height {
                continue;
            }
            gradient[i] = [
                0.5 * (intensity[i + 1] - intensity[i - 1]),
                0.5 * (intensity[i + width] - intensity[i - width]),
            ];
            let s = step;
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
                    normal[i] = [c.x, c.y, c.z, 1.0];
                }
            }
        }
    }
    (vertex, normal, gradient)
}
