//! The frame a source hands to the engine: one depth image, its colour, their timestamps and
//! the camera. Used by io (which makes it) and by the stages (which upload it).

use glam::DMat4;

use crate::camera::{Distortion, Intrinsics};

/// One RGB-D frame as a source yields it.
#[derive(Clone, Debug)]
pub struct Capture {
    /// Index of the frame in the run, from 0.
    pub index: usize,
    /// Timestamp of the depth image, in seconds.
    pub timestamp: f64,
    /// Timestamp of the colour image paired with it, in seconds (the depth's where the source
    /// has no separate colour time).
    pub colour_timestamp: f64,
    pub width: u32,
    pub height: u32,
    /// Depth in metres along the camera's z axis, row-major; 0 = missing.
    pub depth: Vec<f32>,
    /// sRGB 8-bit colour, RGB interleaved, row-major, on the depth's pixel grid but for
    /// `colour_distortion` (as the colour camera took it).
    pub colour: Vec<u8>,
    pub intrinsics: Intrinsics,
    /// The colour camera's lens distortion, where the source knows one: the depth is
    /// registered to the colour camera's pinhole (`intrinsics`), the colour image is not yet
    /// (the `source` stage resamples it).
    pub colour_distortion: Option<Distortion>,
    /// Ground-truth camera-to-world pose `T_wc`, where the source has one.
    pub ground_truth: Option<DMat4>,
}
