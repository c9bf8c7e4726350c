//! The Rust twin of `glsl/common/lights.glsl`.

use bytemuck::{Pod, Zeroable};

/// Twin of `LightsPush` in `glsl/common/lights.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct LightsPush {
    pub face_size: u32,
    pub cell: u32,
    pub min_value: f32,
    pub max_saturation: f32,
    pub min_distance: f32,
    pub reject_linear: f32,
}

/// Twin of `CellSums` in `glsl/common/lights.glsl`: one cell's sums.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable, PartialEq)]
pub struct CellSums {
    /// Texels observed at least once.
    pub observed: u32,
    /// Over-exposed texels at least `min_distance` from the centre.
    pub candidates: u32,
    /// Sum of the candidates' distances, metres.
    pub distance: f32,
    pub pad: f32,
    /// xyz: sum of the candidates' unit directions (world axes).
    pub direction: [f32; 4],
    /// rgb: sum of the candidates' linear colours.
    pub colour: [f32; 4],
    /// rgb: sum of the observed texels' linear colours (for L_a, stage 8).
    pub observed_colour: [f32; 4],
}
