//! Reference of `glsl/envbox_scatter.comp` + `glsl/envbox_update.comp`: one frame's update of
//! an environment box by eq. 2, with the nearest point per texel as the input.

use glam::{DMat4, Mat4, Vec3};

use super::colour::{bilinear_rgb, rgb_planes};
use crate::abi::camera::back_project;
use crate::abi::colour::srgb_to_linear;
use crate::abi::envbox::{cube_face, cube_texel};
use crate::camera::Intrinsics;
use crate::config::EnvboxConfig;
use crate::cpu::maps::colour_position;

/// The colour `rgb` (RGB8, at its own time) at the depth's time, as `envbox_update.comp` takes
/// it: each channel sampled bilinearly at each pixel's `cpu::maps::colour_position` and
/// rounded to 8 bits, or the pixel's own colour where there is none.
pub fn colour_at_depth_time(
    rgb: &[u8],
    depth: &[f32],
    w: usize,
    h: usize,
    k: &Intrinsics,
    colour_from_depth: &Mat4,
) -> Vec<u8> {
    let planes = rgb_planes(rgb);
    let mut out = rgb.to_vec();
    for i in 0..w * h {
        if let Some(uv) = colour_position(i, depth, w, h, k, colour_from_depth) {
            let c = bilinear_rgb(&planes, w, h, uv);
            for (o, v) in out[3 * i..3 * i + 3].iter_mut().zip(c) {
                *o = v.clamp(0.0, 255.0).round() as u8;
            }
        }
    }
    out
}

/// A box's texels: rgb linear colour + distance (m), and observation counts (face-major).
#[derive(Clone, Debug, PartialEq)]
pub struct BoxState {
    pub texels: Vec<[f32; 4]>,
    pub counts: Vec<u32>,
}

impl BoxState {
    /// A never-observed box with `n` x `n` faces.
    pub fn new(n: u32) -> Self {
        let t = 6 * (n as usize).pow(2);
        BoxState {
            texels: vec![[0.0; 4]; t],
            counts: vec![0; t],
        }
    }
}

/// Updates `state` by one frame: `depth` (m, 0 = missing) and `colour` (RGB8 sRGB), `w` x
/// `h`, seen from `t_wc`, for the box at `centre` with half-extent `half`.
#[allow(clippy::too_many_arguments)]
pub fn update(
    state: &mut BoxState,
    depth: &[f32],
    colour: &[u8],
    (w, h): (u32, u32),
    k: &Intrinsics,
    t_wc: &DMat4,
    centre: Vec3,
    half: f32,
    cfg: &EnvboxConfig,
) {
    let n = cfg.face_size;
    let m = t_wc.as_mat4();
    let mut keys = vec![u64::MAX; state.counts.len()];
    for y in 0..h {
        for x in 0..w {
            let idx = (y * w + x) as usize;
            let z = depth[idx];
            if z <= 0.0 {
                continue;
            }
            let p = back_project(k, x as f32, y as f32, z).extend(1.0);
            let r = (m * p).truncate() - centre;
            if r.abs().max_element() <= half {
                continue;
            }
            let (face, uv) = cube_face(r);
            let (i, j) = cube_texel(uv, n);
            let t = (face * n as usize + j as usize) * n as usize + i as usize;
            let key = ((r.length().to_bits() as u64) << 32) | idx as u64;
            keys[t] = keys[t].min(key);
        }
    }
    for (t, key) in keys.into_iter().enumerate() {
        if key == u64::MAX {
            continue;
        }
        let d_in = f32::from_bits((key >> 32) as u32);
        let p = (key & 0xffff_ffff) as usize;
        let c_in = [0, 1, 2].map(|c| srgb_to_linear(colour[3 * p + c] as f32 / 255.0));
        let texel = &mut state.texels[t];
        let diff = (d_in - texel[3]).abs();
        if state.counts[t] == 0 || diff > cfg.beta {
            // Eq. 2, case (3): new data, or something moved.
            *texel = [c_in[0], c_in[1], c_in[2], d_in];
        } else if diff < cfg.alpha {
            // Case (2): the same surface, averaged in.
            *texel = [
                (c_in[0] + texel[0]) * 0.5,
                (c_in[1] + texel[1]) * 0.5,
                (c_in[2] + texel[2]) * 0.5,
                (d_in + texel[3]) * 0.5,
            ];
        } // Case (1): alpha <= diff <= beta, keep.
        state.counts[t] += 1;
    }
}
