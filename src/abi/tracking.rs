//! The Rust twin of `glsl/common/tracking.glsl`.

use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DQuat};

/// Twin of `TrackingPush` in `glsl/common/tracking.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct TrackingPush {
    pub t_mc: [f32; 16],
    pub intrinsics: [f32; 4],
    /// Where the frame's intensity is sampled.
    pub colour: ColourPush,
    pub width: u32,
    pub height: u32,
    pub rows: u32,
    /// [`ColourWarp::scale`].
    pub colour_scale: f32,
}

/// Floats in one reduced system (`TERMS` in `glsl/common/tracking.glsl`).
pub const TERMS: usize = 57;

/// A colour image's depth camera -> colour camera transform as push constants (the
/// `colour_rot`, `colour_t`, `warp_colour` members of the tracking, accumulate and envbox
/// update blocks): its rotation as a unit quaternion (x, y, z, w), its translation, and
/// whether there is one (1) or the colour is taken pixel for pixel (0, the identity).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct ColourPush {
    pub rot: [f32; 4],
    pub t: [f32; 3],
    pub warp: u32,
}

impl ColourPush {
    /// The push constants of `colour_from_depth`, or of none.
    pub fn new(colour_from_depth: Option<&DMat4>) -> Self {
        match colour_from_depth {
            Some(m) => ColourPush {
                rot: DQuat::from_mat4(m).normalize().as_quat().to_array(),
                t: m.w_axis.truncate().as_vec3().to_array(),
                warp: 1,
            },
            None => ColourPush {
                rot: [0.0, 0.0, 0.0, 1.0],
                t: [0.0; 3],
                warp: 0,
            },
        }
    }
}
