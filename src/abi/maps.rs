//! The Rust twin of `glsl/common/maps.glsl`.

use bytemuck::{Pod, Zeroable};

/// Twin of `MapsPush` in `glsl/common/maps.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct MapsPush {
    pub intrinsics: [f32; 4],
    pub width: u32,
    pub height: u32,
    pub src_width: u32,
    pub src_height: u32,
    pub range_cutoff: f32,
    pub normal_step: i32,
}
