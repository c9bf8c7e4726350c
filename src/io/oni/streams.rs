//! A device's depth and colour streams, opened, unmirrored and started; their frames converted.

use crate::error::{Error, Result};
use crate::openni::convert::{
    check_colour_format, check_depth_format, colour_to_rgb, depth_to_metres, COLOUR_FORMATS,
    DEPTH_FORMATS,
};
use crate::openni::{wait_for_any, Device, SensorType, Stream, VideoFrame, VideoMode};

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
pub(super) struct OpenStreams {
    pub(super) depth: Stream,
    pub(super) colour: Option<Stream>,
    pub(super) device: Device,
    pub(super) depth_mode: VideoMode,
    pub(super) flip_depth: bool,
    pub(super) flip_colour: bool,
    /// Whether depth is registered to colour (assumed for a recording, which cannot say).
    pub(super) registered: bool,
    /// A recording's player, which must settle before its streams are destroyed.
    pub(super) file: bool,
}

/// How long a recording's player is given, after delivering its next frame, to block in its
/// wait for the next read before the streams are destroyed (see [`OpenStreams`]).
pub(super) const FILE_SETTLE: std::time::Duration = std::time::Duration::from_millis(10);

/// How long to wait for a recording's player to deliver its next frame before closing, in
/// milliseconds (it takes well under 1 ms at speed -1).
pub(super) const FILE_CLOSE_WAIT_MS: i32 = 500;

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
    pub(super) fn open(device: Device, live: bool) -> Result<OpenStreams> {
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
    pub(super) fn streams(
        &self,
        want_depth: bool,
        want_colour: bool,
    ) -> Vec<(&Stream, SensorType)> {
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

    pub(super) fn depth_metres(&self, frame: &VideoFrame<'_>) -> Result<Vec<f32>> {
        depth_to_metres(
            frame,
            self.depth_mode.width,
            self.depth_mode.height,
            self.flip_depth,
        )
    }

    pub(super) fn colour_rgb(&self, frame: &VideoFrame<'_>) -> Result<Vec<u8>> {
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
pub(super) fn unmirror(stream: &mut Stream, assume: bool) -> bool {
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
