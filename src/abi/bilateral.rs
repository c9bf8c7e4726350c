//! The Rust twin of `glsl/common/bilateral.glsl`.

use bytemuck::{Pod, Zeroable};

/// Twin of `BilateralPush` in `glsl/common/bilateral.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct BilateralPush {
    pub width: u32,
    pub height: u32,
    pub space_coeff: f32,
    pub range_coeff: f32,
    pub range_cutoff: f32,
}
