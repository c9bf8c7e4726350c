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
//! - **Intrinsics** (DESIGN.md, Interface): `--intrinsics`; for a live sensor, the colour
//!   stream's field of view (the depth stream's only when depth is not registered to colour);
//!   otherwise the Kinect v1 default with a warning. A recording always warns without
//!   `--intrinsics`.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};

use super::{FrameSource, PairingStats};
use crate::camera::Intrinsics;
use crate::capture::Capture;
use crate::error::{Error, Result};
use crate::openni::convert::{
    check_colour_format, check_depth_format, colour_to_rgb, depth_to_metres, COLOUR_FORMATS,
    DEPTH_FORMATS,
};
use crate::openni::{wait_for_any, Device, SensorType, Stream, VideoFrame, VideoMode};

/// The largest depth-colour timestamp difference of a pair, in seconds (TUM's associate.py).
pub const MAX_PAIR_DT: f64 = 0.020;

/// The grey of a frame without colour (sRGB 8-bit).
const MID_GREY: u8 = 128;

/// How long to wait for a recording's next frame before it is taken to have stopped, in
/// milliseconds. At playback speed -1 the next frame is decoded as soon as the last one was
/// read, so any wait this long means it will not come.
const FILE_WAIT_MS: i32 = 2000;

/// How long a live sensor may go without a frame before it is an error, in milliseconds.
const LIVE_WAIT_MS: i32 = 5000;

/// Live pairing: depth frames waiting for colour beyond this many are given up (unpaired).
const LIVE_MAX_PENDING: usize = 30;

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

/// A paired frame before it becomes a [`Frame`]: depth and colour timestamps in microseconds
/// (the colour's is the depth's where there is no colour; on the depth's clock it can be
/// before 0), depth in metres, RGB8 colour.
type RawPair = (u64, i64, Vec<f32>, Vec<u8>);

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

/// A device with its depth stream and, where it has one, its colour stream, started.
///
/// Quirk (measured with OpenNI2 2.2.0.33's libOniFile, 100-300 open-read-close cycles of
/// `kinect_window.oni` in one process): the file player's thread walks its stream list without
/// a lock whenever it is not waiting for a read. With repeat off it spins like that from the end
/// of the file on, and destroying the streams then crashed the process (SIGSEGV in
/// libOniFile) within 100 cycles. With repeat on, at speed -1 the player always waits inside a
/// locked loop for the next read once it has delivered a frame, so a recording is played with
/// repeat on, read up to its announced frame count, and closed only after the player has
/// delivered its next frame and settled ([`FILE_SETTLE`]): no crash in 940 cycles.
struct OpenStreams {
    depth: Stream,
    colour: Option<Stream>,
    device: Device,
    depth_mode: VideoMode,
    flip_depth: bool,
    flip_colour: bool,
    /// Whether depth is registered to colour (assumed for a recording, which cannot say).
    registered: bool,
    /// A recording's player, which must settle before its streams are destroyed.
    file: bool,
}

/// How long a recording's player is given, after delivering its next frame, to block in its
/// wait for the next read before the streams are destroyed (see [`OpenStreams`]).
const FILE_SETTLE: std::time::Duration = std::time::Duration::from_millis(10);

/// How long to wait for a recording's player to deliver its next frame before closing, in
/// milliseconds (it takes well under 1 ms at speed -1).
const FILE_CLOSE_WAIT_MS: i32 = 500;

impl Drop for OpenStreams {
    fn drop(&mut self) {
        if self.file {
            let streams: Vec<&Stream> = self
                .streams(true, true)
                .into_iter()
                .map(|(s, _)| s)
                .collect();
            let _ = wait_for_any(&streams, FILE_CLOSE_WAIT_MS);
            std::thread::sleep(FILE_SETTLE);
        }
        // The fields drop next: both streams (stopped and destroyed), then the device.
    }
}

impl OpenStreams {
    /// Creates and starts the streams. `live` selects 640x480@30 (or the nearest) modes and
    /// turns registration on; a recording keeps its recorded modes.
    ///
    /// The order (depth created and started, then colour) is the one measured to deliver every
    /// frame of `kinect_window.oni` at playback speed -1.
    fn open(device: Device, live: bool) -> Result<OpenStreams> {
        if !device.has_sensor(SensorType::Depth) {
            return Err(Error::input(format!(
                "OpenNI2 device '{}' has no depth stream",
                device.info().uri
            )));
        }
        let mut depth = device.create_stream(SensorType::Depth)?;
        let depth_mode = if live {
            depth.select_mode(640, 480, 30, &DEPTH_FORMATS)?
        } else {
            depth.video_mode()?
        };
        check_depth_format(depth_mode.format)?;
        let flip_depth = unmirror(&mut depth, !live);
        depth.start()?;

        let (colour, flip_colour) = if device.has_sensor(SensorType::Colour) {
            let mut colour = device.create_stream(SensorType::Colour)?;
            let mode = if live {
                colour.select_mode(
                    depth_mode.width,
                    depth_mode.height,
                    depth_mode.fps,
                    &COLOUR_FORMATS,
                )?
            } else {
                colour.video_mode()?
            };
            check_colour_format(mode.format)?;
            let flip = unmirror(&mut colour, !live);
            colour.start()?;
            if (mode.width, mode.height) != (depth_mode.width, depth_mode.height) {
                log::info!(
                    "OpenNI2 colour is {}x{}, depth {}x{}: colour is resampled to the depth image",
                    mode.width,
                    mode.height,
                    depth_mode.width,
                    depth_mode.height
                );
            }
            (Some(colour), flip)
        } else {
            log::warn!(
                "OpenNI2 device '{}' has no colour stream: frames are mid-grey",
                device.info().uri
            );
            (None, false)
        };

        let registered = if colour.is_none() {
            false
        } else if live {
            if device.registration_supported() {
                match device.set_registration(true) {
                    Ok(()) => {
                        log::info!("OpenNI2: depth registered to colour");
                        true
                    }
                    Err(e) => {
                        log::warn!("OpenNI2: cannot register depth to colour: {e}");
                        false
                    }
                }
            } else {
                log::warn!(
                    "OpenNI2 device '{}' cannot register depth to colour",
                    device.info().uri
                );
                false
            }
        } else {
            // Quirk (measured on kinect_window.oni): a file cannot report registration, but
            // the recorded depth is registered to colour.
            device.registration().unwrap_or(true)
        };
        Ok(OpenStreams {
            depth,
            colour,
            device,
            depth_mode,
            flip_depth,
            flip_colour,
            registered,
            file: !live,
        })
    }

    /// The streams still to read, as `wait_for_any` takes them, with their sensor.
    fn streams(&self, want_depth: bool, want_colour: bool) -> Vec<(&Stream, SensorType)> {
        let mut s = Vec::with_capacity(2);
        if want_depth {
            s.push((&self.depth, SensorType::Depth));
        }
        if want_colour {
            if let Some(c) = &self.colour {
                s.push((c, SensorType::Colour));
            }
        }
        s
    }

    fn depth_metres(&self, frame: &VideoFrame<'_>) -> Result<Vec<f32>> {
        depth_to_metres(
            frame,
            self.depth_mode.width,
            self.depth_mode.height,
            self.flip_depth,
        )
    }

    fn colour_rgb(&self, frame: &VideoFrame<'_>) -> Result<Vec<u8>> {
        colour_to_rgb(
            frame,
            self.depth_mode.width,
            self.depth_mode.height,
            self.flip_colour,
        )
    }
}

/// Turns the stream's mirroring off, and says whether the images must still be flipped here.
/// `assume` is what to believe when the stream cannot report its mirroring.
fn unmirror(stream: &mut Stream, assume: bool) -> bool {
    let name = stream.sensor().name();
    let mirrored = stream.mirroring();
    if mirrored == Some(false) {
        return false;
    }
    match stream.set_mirroring(false) {
        Ok(()) if stream.mirroring() != Some(true) => {
            log::info!("OpenNI2 {name} stream: mirroring turned off");
            false
        }
        _ => {
            let flip = mirrored.unwrap_or(assume);
            if flip {
                log::info!("OpenNI2 {name} stream mirrors and cannot be told not to: flipping it horizontally");
            }
            flip
        }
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

// ---------------------------------------------------------------------------------------------
// Recordings

/// The timestamps of every frame of a recording, in microseconds, in stream order.
struct Scan {
    depth_us: Vec<u64>,
    colour_us: Option<Vec<u64>>,
}

/// Opens a recording for playback: speed -1 (manual), repeat on (see [`OpenStreams`]), streams
/// started.
fn open_file_capture(path: &Path) -> Result<OpenStreams> {
    let in_file = |e: Error| Error::file(path, e.to_string());
    let uri = path
        .to_str()
        .ok_or_else(|| Error::file(path, "the path is not valid UTF-8, which OpenNI2 needs"))?;
    let device = Device::open(uri).map_err(|e| {
        Error::file(
            path,
            format!("cannot be played as an OpenNI recording (corrupt or truncated?): {e}"),
        )
    })?;
    // Quirk (measured on kinect_window.oni): only at speed -1 do all 12 frames of each stream
    // arrive; at 0 the first colour frame is lost, at 1 a slow reader drops some. Repeat is on
    // so that the player never spins at the end of the file (see `OpenStreams`); the readers stop
    // at the announced frame counts.
    device.set_playback_speed(-1.0).map_err(in_file)?;
    device.set_playback_repeat(true).map_err(in_file)?;
    OpenStreams::open(device, false).map_err(in_file)
}

/// The right to play a recording in this process. Quirk (OpenNI2 2.2.0.33, measured and read
/// in its `Context::deviceOpen`): devices are kept by URI, so a second open of the same path
/// while the first is open shares its player; frames then go to whichever reader triggers the
/// next one (a second reader of a recording at its end got no frame at all). One
/// [`OniSource`] per path at a time is therefore enforced here.
struct FileLease(String);

fn open_files() -> &'static std::sync::Mutex<std::collections::HashSet<String>> {
    static OPEN: std::sync::OnceLock<std::sync::Mutex<std::collections::HashSet<String>>> =
        std::sync::OnceLock::new();
    OPEN.get_or_init(Default::default)
}

impl FileLease {
    fn take(path: &Path) -> Result<FileLease> {
        let key = path.to_string_lossy().into_owned();
        let mut open = open_files().lock().unwrap_or_else(|e| e.into_inner());
        if !open.insert(key.clone()) {
            return Err(Error::file(
                path,
                "is already being played in this process (OpenNI2 would share one player between the two readers)",
            ));
        }
        Ok(FileLease(key))
    }
}

impl Drop for FileLease {
    fn drop(&mut self) {
        open_files()
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&self.0);
    }
}

/// Reads a recording once, for its frame timestamps (pixels are not converted).
fn scan_file(path: &Path) -> Result<Scan> {
    let capture = open_file_capture(path)?;
    let in_file = |e: Error| Error::file(path, e.to_string());
    // Playback repeats (see `open_file_capture`), so the announced counts are where it ends.
    let count = |stream: &Stream| {
        stream.frame_count().ok_or_else(|| {
            Error::file(
                path,
                format!(
                    "the recording does not say how many {} frames it holds",
                    stream.sensor().name()
                ),
            )
        })
    };
    let mut depth_total = count(&capture.depth)?;
    let mut colour_total = match &capture.colour {
        Some(c) => count(c)?,
        None => 0,
    };
    let announced = (depth_total, colour_total);
    let mut depth_us: Vec<u64> = Vec::new();
    let mut colour_us: Vec<u64> = Vec::new();
    loop {
        let want_depth = depth_us.len() < depth_total;
        let want_colour = colour_us.len() < colour_total;
        let streams = capture.streams(want_depth, want_colour);
        if streams.is_empty() {
            break;
        }
        let handles: Vec<&Stream> = streams.iter().map(|(s, _)| *s).collect();
        let Some(i) = wait_for_any(&handles, FILE_WAIT_MS).map_err(in_file)? else {
            break;
        };
        let frame = handles[i].read_frame().map_err(in_file)?;
        let t = frame.timestamp_us();
        let (stamps, total) = match streams[i].1 {
            SensorType::Depth => (&mut depth_us, &mut depth_total),
            _ => (&mut colour_us, &mut colour_total),
        };
        if stamps.last().is_some_and(|&last| t <= last) {
            // A frame was lost and playback has wrapped around to the start: end here.
            *total = stamps.len();
        } else {
            stamps.push(t);
        }
    }
    for (name, got, n) in [
        ("depth", depth_us.len(), announced.0),
        ("colour", colour_us.len(), announced.1),
    ] {
        if got < n {
            log::warn!(
                "{}: the {name} stream announces {n} frames but delivered {got}",
                path.display()
            );
        }
    }
    if depth_us.is_empty() {
        return Err(Error::file(path, "the recording delivered no depth frame"));
    }
    let colour_us = if capture.colour.is_some() {
        if colour_us.is_empty() {
            log::warn!(
                "{}: the colour stream delivered no frame: frames are mid-grey",
                path.display()
            );
        }
        Some(colour_us)
    } else {
        None
    };
    Ok(Scan {
        depth_us,
        colour_us,
    })
}

/// Pairs depth and colour frames (stream sequence numbers): see the module comment. Returns
/// the pairs in depth order, the counts (`depth` left for the caller) and the offset removed
/// from the colour timestamps to pair them (microseconds, 0 when none was).
fn plan_pairs(
    depth_us: &[u64],
    colour_us: Option<&[u64]>,
) -> (Vec<(usize, Option<usize>)>, PairingStats, i64) {
    let d: Vec<f64> = depth_us.iter().map(|&t| t as f64 * 1e-6).collect();
    let colour = match colour_us {
        Some(c) if !c.is_empty() => c,
        _ => {
            // Depth only: every depth frame is delivered, with mid-grey colour.
            let stats = PairingStats {
                depth: d.len(),
                colour: 0,
                paired: 0,
                unpaired_depth: d.len(),
                unpaired_colour: 0,
            };
            return ((0..d.len()).map(|i| (i, None)).collect(), stats, 0);
        }
    };
    let c: Vec<f64> = colour.iter().map(|&t| t as f64 * 1e-6).collect();
    let mut pairs = associate(&d, &c, 0.0, MAX_PAIR_DT);
    let mut offset_us = 0;
    let n = d.len().min(c.len());
    if pairs.len() * 2 < n {
        let mut offsets: Vec<f64> = (0..n).map(|i| d[i] - c[i]).collect();
        offsets.sort_by(f64::total_cmp);
        let offset = offsets[n / 2];
        let shifted = associate(&d, &c, offset, MAX_PAIR_DT);
        log::warn!(
            "depth and colour timestamps are offset: only {} of {n} frames pair within {} ms; \
             removing the streams' median in-sequence offset of {:.1} ms pairs {}",
            pairs.len(),
            MAX_PAIR_DT * 1e3,
            offset * 1e3,
            shifted.len()
        );
        if shifted.len() > pairs.len() {
            pairs = shifted;
            offset_us = (offset * 1e6).round() as i64;
        }
    }
    let stats = PairingStats {
        depth: d.len(),
        colour: c.len(),
        paired: pairs.len(),
        unpaired_depth: d.len() - pairs.len(),
        unpaired_colour: c.len() - pairs.len(),
    };
    (
        pairs.into_iter().map(|(i, j)| (i, Some(j))).collect(),
        stats,
        offset_us,
    )
}

/// TUM's `associate.py`: every (depth, colour) candidate with |d - (c + offset)| < max_dt,
/// taken greedily by the smallest difference, each frame at most once. Returns the pairs
/// sorted by depth index.
pub(crate) fn associate(
    depth: &[f64],
    colour: &[f64],
    offset: f64,
    max_dt: f64,
) -> Vec<(usize, usize)> {
    let mut sorted: Vec<(f64, usize)> = colour.iter().map(|&t| t + offset).zip(0..).collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut candidates = Vec::new();
    for (i, &t) in depth.iter().enumerate() {
        let start = sorted.partition_point(|&(c, _)| c <= t - max_dt);
        for &(c, j) in sorted[start..].iter().take_while(|&&(c, _)| c < t + max_dt) {
            let dt = (t - c).abs();
            if dt < max_dt {
                candidates.push((dt, i, j));
            }
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut used_d = vec![false; depth.len()];
    let mut used_c = vec![false; colour.len()];
    let mut pairs = Vec::new();
    for (_, i, j) in candidates {
        if !used_d[i] && !used_c[j] {
            used_d[i] = true;
            used_c[j] = true;
            pairs.push((i, j));
        }
    }
    pairs.sort_unstable();
    pairs
}

/// The second read of a recording: delivers the planned pairs in depth order, keeping only
/// the frames a later pair still needs.
struct FilePlayback {
    path: PathBuf,
    /// Closed once the last pair is delivered, with the lease.
    capture: Option<OpenStreams>,
    lease: Option<FileLease>,
    scan: Scan,
    plan: Vec<(usize, Option<usize>)>,
    /// Colour sequence number -> whether a pair uses it.
    colour_needed: Vec<bool>,
    depth_needed: Vec<bool>,
    /// Added to the colour timestamps (the scan's, as played) to give them on the depth's
    /// clock: the offset removed to pair the streams, 0 when none was.
    colour_offset_us: i64,
    next_pair: usize,
    depth_read: usize,
    colour_read: usize,
    depth: HashMap<usize, Vec<f32>>,
    colour: HashMap<usize, Vec<u8>>,
}

impl FilePlayback {
    fn new(
        path: &Path,
        capture: OpenStreams,
        lease: FileLease,
        scan: Scan,
        plan: Vec<(usize, Option<usize>)>,
        colour_offset_us: i64,
    ) -> FilePlayback {
        let mut depth_needed = vec![false; scan.depth_us.len()];
        let mut colour_needed = vec![false; scan.colour_us.as_ref().map_or(0, Vec::len)];
        for &(i, j) in &plan {
            depth_needed[i] = true;
            if let Some(j) = j {
                colour_needed[j] = true;
            }
        }
        FilePlayback {
            path: path.to_path_buf(),
            capture: Some(capture),
            lease: Some(lease),
            scan,
            plan,
            colour_needed,
            colour_offset_us,
            depth_needed,
            next_pair: 0,
            depth_read: 0,
            colour_read: 0,
            depth: HashMap::new(),
            colour: HashMap::new(),
        }
    }

    fn next_pair(&mut self) -> Result<Option<RawPair>> {
        let Some(&(di, cj)) = self.plan.get(self.next_pair) else {
            self.close();
            return Ok(None);
        };
        loop {
            let have_depth = self.depth.contains_key(&di);
            let have_colour = cj.is_none_or(|j| self.colour.contains_key(&j));
            if have_depth && have_colour {
                break;
            }
            self.read_one()?;
        }
        self.next_pair += 1;
        if self.next_pair == self.plan.len() {
            self.close();
        }
        let depth = self.depth.remove(&di).unwrap_or_default();
        let depth_us = self.scan.depth_us[di];
        let (colour_us, colour) = match cj {
            Some(j) => (
                // On the depth's clock: the colour-depth interval is then only what remains
                // after the streams' offset (tracking samples the colour by it).
                self.scan
                    .colour_us
                    .as_ref()
                    .map_or(depth_us as i64, |c| c[j] as i64 + self.colour_offset_us),
                self.colour.remove(&j).unwrap_or_default(),
            ),
            None => (depth_us as i64, vec![MID_GREY; depth.len() * 3]),
        };
        Ok(Some((depth_us, colour_us, depth, colour)))
    }

    /// Closes the device (streams first) and then gives the file back.
    fn close(&mut self) {
        self.capture = None;
        self.lease = None;
    }

    /// Reads the next frame of either stream, keeping it if a pair needs it.
    fn read_one(&mut self) -> Result<()> {
        let path = self.path.clone();
        let in_file = |e: Error| Error::file(&path, e.to_string());
        let colour_total = self.scan.colour_us.as_ref().map_or(0, Vec::len);
        let Some(capture) = &self.capture else {
            return Err(Error::file(&path, "the recording was already closed"));
        };
        let streams = capture.streams(
            self.depth_read < self.scan.depth_us.len(),
            self.colour_read < colour_total,
        );
        let handles: Vec<&Stream> = streams.iter().map(|(s, _)| *s).collect();
        let index = wait_for_any(&handles, FILE_WAIT_MS).map_err(in_file)?;
        let Some(i) = index else {
            return Err(Error::file(
                &path,
                format!(
                    "the recording ended early on its second read ({} of {} depth and {} of {colour_total} colour frames)",
                    self.depth_read,
                    self.scan.depth_us.len(),
                    self.colour_read
                ),
            ));
        };
        let frame = handles[i].read_frame().map_err(in_file)?;
        let (seq, expected) = match streams[i].1 {
            SensorType::Depth => (self.depth_read, self.scan.depth_us[self.depth_read]),
            _ => (
                self.colour_read,
                self.scan
                    .colour_us
                    .as_ref()
                    .map_or(0, |c| c[self.colour_read]),
            ),
        };
        let name = streams[i].1.name();
        if frame.timestamp_us() != expected {
            return Err(Error::file(
                &path,
                format!(
                    "the recording played differently on its second read: {name} frame {seq} has timestamp {} us, first {expected} us",
                    frame.timestamp_us()
                ),
            ));
        }
        match streams[i].1 {
            SensorType::Depth => {
                if self.depth_needed[seq] {
                    let d = capture.depth_metres(&frame).map_err(in_file)?;
                    self.depth.insert(seq, d);
                }
                self.depth_read += 1;
            }
            _ => {
                if self.colour_needed[seq] {
                    let c = capture.colour_rgb(&frame).map_err(in_file)?;
                    self.colour.insert(seq, c);
                }
                self.colour_read += 1;
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Live sensors

/// A live sensor paired on the fly.
struct LiveCapture {
    capture: OpenStreams,
    /// Depth frames waiting for colour: (timestamp in us, metres).
    depth_q: VecDeque<(u64, Vec<f32>)>,
    /// Colour frames not yet paired: (timestamp in us, RGB8).
    colour_q: VecDeque<(u64, Vec<u8>)>,
    colour: bool,
}

impl LiveCapture {
    fn next_pair(&mut self, stats: &mut PairingStats) -> Result<Option<RawPair>> {
        let max_us = (MAX_PAIR_DT * 1e6) as u64;
        loop {
            if let Some(&(dt_us, _)) = self.depth_q.front() {
                if !self.colour {
                    let (t, d) = self.depth_q.pop_front().unwrap_or_default();
                    stats.unpaired_depth += 1;
                    let grey = vec![MID_GREY; d.len() * 3];
                    return Ok(Some((t, t as i64, d, grey)));
                }
                // Colour frames too old for this depth frame are too old for every later one.
                while self
                    .colour_q
                    .front()
                    .is_some_and(|(c, _)| c + max_us <= dt_us)
                {
                    self.colour_q.pop_front();
                    stats.unpaired_colour += 1;
                }
                // Once a colour frame at or after the depth frame has arrived, no later one can
                // be nearer: decide.
                if self.colour_q.back().is_some_and(|(c, _)| *c >= dt_us) {
                    let (t, d) = self.depth_q.pop_front().unwrap_or_default();
                    let best = self
                        .colour_q
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, (c, _))| c.abs_diff(t))
                        .map(|(k, (c, _))| (k, c.abs_diff(t)));
                    match best {
                        Some((k, diff)) if diff < max_us => {
                            for _ in 0..k {
                                self.colour_q.pop_front();
                                stats.unpaired_colour += 1;
                            }
                            let (c, rgb) = self.colour_q.pop_front().unwrap_or_default();
                            stats.paired += 1;
                            return Ok(Some((t, c as i64, d, rgb)));
                        }
                        _ => {
                            stats.unpaired_depth += 1;
                            continue;
                        }
                    }
                }
                if self.depth_q.len() > LIVE_MAX_PENDING {
                    self.depth_q.pop_front();
                    stats.unpaired_depth += 1;
                    continue;
                }
            }
            self.read_one(stats)?;
        }
    }

    fn read_one(&mut self, stats: &mut PairingStats) -> Result<()> {
        let streams = self.capture.streams(true, self.colour);
        let handles: Vec<&Stream> = streams.iter().map(|(s, _)| *s).collect();
        let Some(i) = wait_for_any(&handles, LIVE_WAIT_MS)? else {
            return Err(Error::input(format!(
                "the OpenNI2 sensor '{}' delivered no frame for {} s",
                self.capture.device.info().uri,
                LIVE_WAIT_MS / 1000
            )));
        };
        let frame = handles[i].read_frame()?;
        match streams[i].1 {
            SensorType::Depth => {
                let d = self.capture.depth_metres(&frame)?;
                stats.depth += 1;
                self.depth_q.push_back((frame.timestamp_us(), d));
            }
            _ => {
                let c = self.capture.colour_rgb(&frame)?;
                stats.colour += 1;
                self.colour_q.push_back((frame.timestamp_us(), c));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn associate_is_greedy_one_to_one() {
        // Depth 11.7 ms after colour, as in kinect_window.oni.
        let d: Vec<f64> = (0..12).map(|i| 0.01168 + i as f64 * 0.033369).collect();
        let c: Vec<f64> = (0..12).map(|i| i as f64 * 0.033338).collect();
        let p = associate(&d, &c, 0.0, MAX_PAIR_DT);
        assert_eq!(p, (0..12).map(|i| (i, i)).collect::<Vec<_>>());
        // Two depth frames near one colour frame: the nearer wins, the other stays unpaired.
        let p = associate(&[1.0, 1.015], &[1.012], 0.0, MAX_PAIR_DT);
        assert_eq!(p, vec![(1, 0)]);
        // Offset streams pair only once the offset is removed.
        let d: Vec<f64> = (0..10).map(|i| 0.05 + i as f64 * 0.1).collect();
        let c: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
        assert!(associate(&d, &c, 0.0, MAX_PAIR_DT).is_empty());
        assert_eq!(associate(&d, &c, 0.05, MAX_PAIR_DT).len(), 10);
    }

    #[test]
    fn plan_falls_back_to_offset_pairing() {
        let d: Vec<u64> = (0..10).map(|i| 50_000 + i * 100_000).collect();
        let c: Vec<u64> = (0..10).map(|i| i * 100_000).collect();
        let (plan, stats, offset_us) = plan_pairs(&d, Some(&c));
        assert_eq!(plan.len(), 10);
        assert_eq!(stats.paired, 10);
        assert_eq!(stats.unpaired_depth + stats.unpaired_colour, 0);
        // The offset that moves the colour onto the depth's clock.
        assert_eq!(offset_us, 50_000);
        // Streams that pair as they are keep their timestamps.
        assert_eq!(plan_pairs(&d, Some(&d)).2, 0);
        let (plan, stats, _) = plan_pairs(&d, None);
        assert_eq!(plan.len(), 10);
        assert_eq!(
            (stats.paired, stats.unpaired_depth, stats.colour),
            (0, 10, 0)
        );
    }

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
