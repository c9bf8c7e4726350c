//! The Rust twin of `glsl/common/envbox_params.glsl`.

use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3};

use crate::camera::Intrinsics;

use crate::config::EnvboxConfig;

/// Twin of `EnvboxPush` in `glsl/common/envbox_params.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct EnvboxPush {
    pub t_wc: [f32; 16],
    pub intrinsics: [f32; 4],
    pub centre: [f32; 4],
    pub width: u32,
    pub height: u32,
    pub face_size: u32,
    pub alpha: f32,
    pub beta: f32,
}

impl EnvboxPush {
    /// The push constants of a frame seen from `t_wc` for the box at `centre` (half `half`).
    pub fn new(
        cfg: &EnvboxConfig,
        t_wc: &DMat4,
        k: &Intrinsics,
        centre: DVec3,
        half: f64,
        size: (u32, u32),
    ) -> Self {
        EnvboxPush {
            t_wc: t_wc.as_mat4().to_cols_array(),
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            centre: [
                centre.x as f32,
                centre.y as f32,
                centre.z as f32,
                half as f32,
            ],
            width: size.0,
            height: size.1,
            face_size: cfg.face_size,
            alpha: cfg.alpha,
            beta: cfg.beta,
        }
    }
}
