//! The Rust twin of `glsl/common/envbox_params.glsl`.

use bytemuck::{Pod, Zeroable};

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
