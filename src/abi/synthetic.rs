//! The Rust twin of `glsl/common/synthetic.glsl`.

use bytemuck::{Pod, Zeroable};

/// Twin of `SceneBox` in `glsl/common/synthetic.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct SceneBox {
    pub lo: [f32; 4],
    pub hi: [f32; 4],
    pub colour: [f32; 4],
}

/// Twin of `SyntheticPush` in `glsl/common/synthetic.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct SyntheticPush {
    pub t_wc: [f32; 16],
    pub intrinsics: [f32; 4],
    pub width: u32,
    pub height: u32,
    pub frame: u32,
    pub seed: u32,
    pub noise: u32,
    pub box_count: u32,
}
