//! The Rust twin of `glsl/common/accumulate.glsl`.

use super::tracking::ColourPush;
use bytemuck::{Pod, Zeroable};

/// Twin of `AccumulatePush` in `glsl/common/accumulate.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct AccumulatePush {
    pub t_cm: [f32; 16],
    pub intrinsics: [f32; 4],
    pub width: u32,
    pub height: u32,
    pub delta: f32,
    pub blend: f32,
    /// Where the new intensity is sampled.
    pub colour: ColourPush,
}

/// An empty slot of the warp's depth test (no point landed there).
pub const EMPTY: u32 = u32::MAX;
