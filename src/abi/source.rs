//! The Rust twin of `glsl/common/source.glsl`.

use bytemuck::{Pod, Zeroable};

/// Twin of `UndistortPush` in `glsl/common/source.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct UndistortPush {
    pub intrinsics: [f32; 4],
    pub k1_k2_p1_p2: [f32; 4],
    pub k3: f32,
    pub width: u32,
    pub height: u32,
}
