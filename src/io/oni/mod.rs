//! OpenNI2 frame sources: `.oni` recordings (`--input oni:FILE`) and live sensors
//! (`--input openni[:URI]`).
//!
//! - **Depth** is converted to metres from the stream's pixel format (`DEPTH_1_MM`,
//!   `DEPTH_100_UM`); the raw disparity formats (`SHIFT_9_2`, `SHIFT_9_3`) are refused.
//! - **Colour** is RGB888, or converted from YUV422, YUYV, GRAY8 or JPEG, and resampled
//!   (nearest pixel) to the depth image's size if the two differ. A recording or sensor without
//!   colour gives mid-grey (128) frames: grey derived from depth could pass the light test.
//! - **Mirroring.** Images are delivered un-mirrored: a stream that mirrors and cannot be told
//!   not to is flipped horizontally here. Quirk (measured on `kinect_window.oni`): a file's
//!   streams read mirroring on and refuse to turn it off, so both are flipped.
//! - **Recordings** play at speed -1 (manual: no frame is dropped) with repeat on, and are read
//!   up to the frame counts they announce; `OpenStreams` says why repeat is on.
//! - **Pairing** is TUM's `associate.py`: one-to-one, greedy on the smallest |dt|, |dt| < 20 ms.
//!   A recording is scanned once for its timestamps and paired up front; if fewer than half the
//!   frames pair, its streams are taken to be offset by a constant, which is estimated (the
//!   median of the in-sequence differences) and removed before pairing again (logged); the
//!   frames' colour timestamps are then given on the depth's clock, with that offset removed. A live
//!   sensor is paired on the fly: each depth frame takes the nearest colour frame within 20 ms
//!   once a colour frame at or after it has arrived.
//! - **Records** of a recording are checked before OpenNI2 sees the file (`check.rs`): its
//!   file player trusts them, and one changed byte crashed the process.
//! - **Files**: this file holds the source and the intrinsics; `check.rs` the record checker,
//!   `streams.rs` the opened streams and their conversion, `file.rs` the recording reader
//!   (scan, pairing plan, second read), `live.rs` live capture.
//! - **Intrinsics** (DESIGN.md, Interface): `--intrinsics`; for a live sensor, the colour
//!   stream's field of view (the depth stream's only when depth is not registered to colour);
//!   otherwise the Kinect v1 default with a warning. A recording always warns without
//!   `--intrinsics`.

use std::collections::VecDeque;
use std::path::Path;

use super::{FrameSource, PairingStats};

use crate::camera::Intrinsics;

use crate::capture::Capture;

use crate::error::{Error, Result};
use crate::openni::Device;

mod check;
mod file;
mod live;
mod streams;

pub use check::check_recording;
use file::{open_file_capture, plan_pairs, scan_file, FileLease, FilePlayback};
use live::LiveCapture;
use streams::OpenStreams;

/// The largest depth-colour timestamp difference of a pair, in seconds (TUM's associate.py).
pub const MAX_PAIR_DT: f64 = 0.020;

/// The grey of a frame without colour (sRGB 8-bit).
pub(super) const MID_GREY: u8 = 128;

/// How long to wait for a recording's next frame before it is taken to have stopped, in
/// milliseconds. At playback speed -1 the next frame is decoded as soon as the last one was
/// read, so any wait this long means it will not come.
pub(super) const FILE_WAIT_MS: i32 = 2000;

/// How long a live sensor may go without a frame before it is an error, in milliseconds.
pub(super) const LIVE_WAIT_MS: i32 = 5000;

/// Live pairing: depth frames waiting for colour beyond this many are given up (unpaired).
pub(super) const LIVE_MAX_PENDING: usize = 30;

/// A frame source reading an OpenNI2 device: an `.oni` recording or a live sensor.
pub struct OniSource {
    describe: String,
    width: u32,
    height: u32,
    intrinsics: Intrinsics,
    pairing: PairingStats,
    len: Option<usize>,
    next_index: usize,
    mode: Mode,
}

/// A paired frame before it becomes a [`Capture`]: depth and colour timestamps in microseconds
/// (the colour's is the depth's where there is no colour; on the depth's clock it can be
/// before 0), depth in metres, RGB8 colour.
pub(super) type RawPair = (u64, i64, Vec<f32>, Vec<u8>);

enum Mode {
    File(Box<FilePlayback>),
    Live(Box<LiveCapture>),
}

impl OniSource {
    /// Opens an `.oni` recording at playback speed -1 (manual), so that every frame of each
    /// stream arrives, reads it once for its timestamps and pairs its streams (the frames are
    /// then read a second time, as [`FrameSource::next_frame`] asks for them).
    /// One reader per path at a time in a process. `intrinsics` is the
    /// user's `--intrinsics`; without it the colour stream's field of view is used where the
    /// recording reports one, else the Kinect v1 default, with a warning either way.
    ///
    /// Errors: [`Error::File`] naming `path` when it does not exist, cannot be played (corrupt
    /// or truncated), has no depth stream, or has a format that cannot be converted.
    pub fn open_file(path: &Path, intrinsics: Option<Intrinsics>) -> Result<OniSource> {
        if !path.exists() {
            return Err(Error::file(path, "no such .oni recording"));
        }
        if path.is_dir() {
            return Err(Error::file(path, "is a folder, expected an .oni recording"));
        }
        // OpenNI2's player trusts the records: a corrupted one can crash the process.
        check_recording(path)?;
        let lease = FileLease::take(path)?;
        let scan = scan_file(path)?;
        let (plan, mut pairing, offset_us) = plan_pairs(&scan.depth_us, scan.colour_us.as_deref());
        pairing.depth = scan.depth_us.len();
        let capture = open_file_capture(path)?;
        let (width, height) = (capture.depth_mode.width, capture.depth_mode.height);
        let intrinsics = match intrinsics {
            Some(k) => k,
            None => {
                let from_fov = capture.colour.as_ref().and_then(|c| c.field_of_view());
                match from_fov {
                    Some((h, v)) => {
                        let k = intrinsics_from_fov(width, height, h, v);
                        log::warn!(
                            "{}: no --intrinsics; using the colour stream's field of view: fx {:.1} fy {:.1} cx {:.1} cy {:.1}",
                            path.display(), k.fx, k.fy, k.cx, k.cy
                        );
                        k
                    }
                    None => {
                        // Quirk (measured on kinect_window.oni): the colour stream's field-of-view
                        // query fails, and the depth stream's is the IR camera's (fx 575.8),
                        // wrong for depth registered to colour.
                        let k = kinect_default(width, height);
                        log::warn!(
                            "{}: no --intrinsics and the recording reports no colour field of view; \
                             using the Kinect v1 default fx {} fy {} cx {} cy {}",
                            path.display(), k.fx, k.fy, k.cx, k.cy
                        );
                        k
                    }
                }
            }
        };
        log::info!(
            "{}: {} depth and {} colour frames, {} pairs",
            path.display(),
            pairing.depth,
            pairing.colour,
            plan.len()
        );
        Ok(OniSource {
            describe: format!("oni:{}", path.display()),
            width,
            height,
            intrinsics,
            pairing,
            len: Some(plan.len()),
            next_index: 0,
            mode: Mode::File(Box::new(FilePlayback::new(
                path, capture, lease, scan, plan, offset_us,
            ))),
        })
    }

    /// Opens a live sensor: the device at `uri`, or the first one (never the DummyDevice).
    /// Streams run at 640x480@30 or the nearest mode, depth registered to colour where the
    /// device supports it, mirroring off (or flipped here). `intrinsics` is the user's
    /// `--intrinsics`; without it, the colour stream's field of view.
    ///
    /// Errors: [`Error::NoDevice`] with a one-line hint when no sensor is found; an OpenNI2
    /// error (with its extended message) when the device cannot be opened or configured.
    pub fn open_live(uri: Option<&str>, intrinsics: Option<Intrinsics>) -> Result<OniSource> {
        let device = match uri {
            Some(uri) if uri.to_ascii_lowercase().ends_with(".oni") || Path::new(uri).is_file() => {
                return Err(Error::input(format!(
                    "'{uri}' is a recording, not a sensor: use --input oni:{uri}"
                )));
            }
            Some(uri) => Device::open(uri)?,
            None => Device::open_first()?,
        };
        let uri = device.info().uri.clone();
        let capture = OpenStreams::open(device, true)?;
        if let Err(e) = capture.device.set_depth_colour_sync(true) {
            log::info!("OpenNI2 depth-colour sync not available: {e}");
        }
        let (width, height) = (capture.depth_mode.width, capture.depth_mode.height);
        let intrinsics = match intrinsics {
            Some(k) => k,
            None => live_intrinsics(&capture, width, height),
        };
        let colour = capture.colour.is_some();
        Ok(OniSource {
            describe: format!("openni:{uri}"),
            width,
            height,
            intrinsics,
            pairing: PairingStats::default(),
            len: None,
            next_index: 0,
            mode: Mode::Live(Box::new(LiveCapture {
                capture,
                depth_q: VecDeque::new(),
                colour_q: VecDeque::new(),
                colour,
            })),
        })
    }
}

impl FrameSource for OniSource {
    fn describe(&self) -> String {
        self.describe.clone()
    }

    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn len(&self) -> Option<usize> {
        self.len
    }

    fn pairing(&self) -> PairingStats {
        self.pairing
    }

    fn next_frame(&mut self) -> Result<Option<Capture>> {
        let next = match &mut self.mode {
            Mode::File(p) => p.next_pair()?,
            Mode::Live(l) => l.next_pair(&mut self.pairing)?,
        };
        Ok(next.map(|(timestamp_us, colour_us, depth, colour)| {
            let frame = Capture {
                index: self.next_index,
                timestamp: timestamp_us as f64 * 1e-6,
                colour_timestamp: colour_us as f64 * 1e-6,
                width: self.width,
                height: self.height,
                depth,
                colour,
                intrinsics: self.intrinsics,
                colour_distortion: None,
                ground_truth: None,
            };
            self.next_index += 1;
            frame
        }))
    }
}

/// The pinhole intrinsics of a `width` x `height` image with these fields of view (radians):
/// fx = w / 2 / tan(hfov / 2), fy likewise, principal point at the image centre.
fn intrinsics_from_fov(width: u32, height: u32, hfov: f32, vfov: f32) -> Intrinsics {
    let (w, h) = (width as f64, height as f64);
    Intrinsics {
        fx: w / 2.0 / (hfov as f64 / 2.0).tan(),
        fy: h / 2.0 / (vfov as f64 / 2.0).tan(),
        cx: (w - 1.0) / 2.0,
        cy: (h - 1.0) / 2.0,
    }
}

/// The Kinect v1 default, scaled from 640x480 to the image size.
fn kinect_default(width: u32, height: u32) -> Intrinsics {
    let k = Intrinsics::KINECT_V1;
    if (width, height) == (640, 480) {
        return k;
    }
    let (sx, sy) = (width as f64 / 640.0, height as f64 / 480.0);
    Intrinsics {
        fx: k.fx * sx,
        fy: k.fy * sy,
        cx: (k.cx + 0.5) * sx - 0.5,
        cy: (k.cy + 0.5) * sy - 0.5,
    }
}

/// DESIGN.md intrinsics rules 4-5 for a live sensor.
fn live_intrinsics(capture: &OpenStreams, width: u32, height: u32) -> Intrinsics {
    let (fov, which) = match &capture.colour {
        Some(c) if capture.registered => (c.field_of_view(), "colour"),
        // Unregistered depth lies on the depth camera's own pixel grid.
        _ => (capture.depth.field_of_view(), "depth"),
    };
    match fov {
        Some((h, v)) => {
            let k = intrinsics_from_fov(width, height, h, v);
            log::info!(
                "intrinsics from the {which} stream's field of view ({:.2} x {:.2} deg): fx {:.1} fy {:.1} cx {:.1} cy {:.1}",
                h.to_degrees(), v.to_degrees(), k.fx, k.fy, k.cx, k.cy
            );
            k
        }
        None => {
            let k = kinect_default(width, height);
            log::warn!(
                "the sensor reports no {which} field of view; using the Kinect v1 default fx {} fy {} cx {} cy {}",
                k.fx, k.fy, k.cx, k.cy
            );
            k
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fov_gives_pinhole_intrinsics() {
        // The depth stream's FOV of kinect_window.oni (IR camera): fx 575.8.
        let k = intrinsics_from_fov(640, 480, 1.014469, 0.789809);
        assert!((k.fx - 575.8).abs() < 0.1, "{k:?}");
        assert!((k.fy - 575.8).abs() < 0.2, "{k:?}");
        assert_eq!((k.cx, k.cy), (319.5, 239.5));
        assert_eq!(kinect_default(640, 480), Intrinsics::KINECT_V1);
        let half = kinect_default(320, 240);
        assert_eq!((half.fx, half.cx), (262.5, 159.5));
    }
}
