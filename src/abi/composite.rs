//! The Rust twin of `glsl/common/composite.glsl`.

use bytemuck::{Pod, Zeroable};

/// Twin of `CompositePush` in `glsl/common/composite.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct CompositePush {
    pub width: u32,
    pub height: u32,
}
