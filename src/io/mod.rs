//! Frame sources (synthetic, tum, oni, openni) and writers (png, csv, json, tum).

use crate::camera::{Distortion, Intrinsics};
use crate::capture::Capture;
use crate::error::Result;

/// How the source paired its depth and colour streams (for `report.json`).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct PairingStats {
    pub depth: usize,
    pub colour: usize,
    pub paired: usize,
    pub unpaired_depth: usize,
    pub unpaired_colour: usize,
}

/// A source of RGB-D frames.
#[allow(clippy::len_without_is_empty)]
pub trait FrameSource {
    /// A short description for `report.json` (`synthetic`, `tum:DIR`, ...).
    fn describe(&self) -> String;
    /// Image size in pixels (every frame has it).
    fn size(&self) -> (u32, u32);
    /// The intrinsics every frame carries.
    fn intrinsics(&self) -> Intrinsics;
    /// The colour lens distortion every frame carries (none unless the source knows one).
    fn colour_distortion(&self) -> Option<Distortion> {
        None
    }
    /// The number of frames, when known up front (for the progress bar).
    fn len(&self) -> Option<usize>;
    /// How depth and colour were paired.
    fn pairing(&self) -> PairingStats;
    /// The next frame, or `None` at the end of the sequence.
    fn next_frame(&mut self) -> Result<Option<Capture>>;
}

#[cfg(feature = "openni")]
pub mod oni;

/// An OpenNI2 sensor, as `arlight devices` lists it.
#[cfg(feature = "openni")]
pub use crate::openni::DeviceInfo as Sensor;

/// The OpenNI2 sensors plugged in (recordings and the DummyDevice left out). The CLI lists
/// them through here: only io opens OpenNI2.
#[cfg(feature = "openni")]
pub fn list_sensors() -> Result<Vec<Sensor>> {
    crate::openni::list_devices()
}
pub mod files;
pub mod pairing;
pub mod png;
pub mod record;
pub mod synthetic;
pub mod trajectory;
pub mod tum;
