//! OpenNI2 streams (one sensor of a device) and the frames they deliver.

use std::marker::PhantomData;
use std::os::raw::{c_int, c_void};
use std::sync::Arc;

use super::device::DeviceHandle;
use super::{check, sensor_modes, sys, PixelFormat, SensorType, VideoMode};
use crate::error::{Error, Result};

/// One sensor's stream. It keeps its device open, stops itself and is destroyed in `Drop`.
pub struct Stream {
    raw: sys::OniStreamHandle,
    sensor: SensorType,
    started: bool,
    _device: Arc<DeviceHandle>,
}

// SAFETY: a stream handle is an opaque pointer that OpenNI2 accepts from any thread (its
// stream objects lock internally); `Stream` owns it alone and is not `Sync`.
unsafe impl Send for Stream {}

impl Drop for Stream {
    fn drop(&mut self) {
        // SAFETY: the handle came from oniDeviceCreateStream, its device is still open (we
        // hold its `Arc`), and every frame borrowing this stream has been released.
        unsafe {
            if self.started {
                sys::oniStreamStop(self.raw);
            }
            sys::oniStreamDestroy(self.raw);
        }
    }
}

impl Stream {
    pub(super) fn new(
        raw: sys::OniStreamHandle,
        sensor: SensorType,
        device: Arc<DeviceHandle>,
    ) -> Stream {
        Stream {
            raw,
            sensor,
            started: false,
            _device: device,
        }
    }

    /// The sensor this stream reads.
    pub fn sensor(&self) -> SensorType {
        self.sensor
    }

    /// The video modes the stream's sensor supports.
    pub fn supported_modes(&self) -> Vec<VideoMode> {
        // SAFETY: valid handle; OpenNI2 owns the info while the stream lives.
        unsafe { sensor_modes(sys::oniStreamGetSensorInfo(self.raw)) }
    }

    /// The current video mode.
    pub fn video_mode(&self) -> Result<VideoMode> {
        let mode: sys::OniVideoMode =
            self.get_property(sys::ONI_STREAM_PROPERTY_VIDEO_MODE, "video mode")?;
        Ok(VideoMode::from_sys(&mode))
    }

    /// Sets the video mode (before [`Stream::start`]).
    pub fn set_video_mode(&mut self, mode: VideoMode) -> Result<()> {
        self.set_property(
            sys::ONI_STREAM_PROPERTY_VIDEO_MODE,
            &mode.to_sys(),
            "video mode",
        )
    }

    /// Picks, among the supported modes whose format is in `formats`, the one nearest to
    /// `width` x `height` @ `fps` (resolution first, then the frame rate; earlier formats in
    /// `formats` win ties), sets it, and logs which. An empty mode list keeps the current
    /// mode if its format is acceptable.
    pub fn select_mode(
        &mut self,
        width: u32,
        height: u32,
        fps: u32,
        formats: &[PixelFormat],
    ) -> Result<VideoMode> {
        let modes = self.supported_modes();
        let name = self.sensor.name();
        let best = modes
            .iter()
            .filter_map(|m| {
                formats
                    .iter()
                    .position(|f| *f == m.format)
                    .map(|rank| (m, rank))
            })
            .min_by_key(|(m, rank)| {
                let res =
                    (m.width as i64 - width as i64).abs() + (m.height as i64 - height as i64).abs();
                (res, (m.fps as i64 - fps as i64).abs(), *rank)
            })
            .map(|(m, _)| *m);
        let chosen = match best {
            Some(m) => m,
            None => {
                let current = self.video_mode()?;
                if formats.contains(&current.format) {
                    current
                } else {
                    let offered: Vec<String> = modes.iter().map(|m| m.to_string()).collect();
                    let wanted: Vec<String> = formats.iter().map(|f| f.name()).collect();
                    return Err(Error::input(format!(
                        "the OpenNI2 {name} stream offers no mode in {} (it offers: {})",
                        wanted.join(", "),
                        if offered.is_empty() {
                            current.to_string()
                        } else {
                            offered.join(", ")
                        }
                    )));
                }
            }
        };
        if chosen.width == width && chosen.height == height && chosen.fps == fps {
            log::info!("OpenNI2 {name} stream: video mode {chosen}");
        } else {
            log::warn!("OpenNI2 {name} stream: no {width}x{height}@{fps} mode; using the nearest, {chosen}");
        }
        if self.video_mode().ok() != Some(chosen) {
            self.set_video_mode(chosen)?;
        }
        Ok(chosen)
    }

    /// Whether the stream mirrors its images horizontally, when it can say.
    pub fn mirroring(&self) -> Option<bool> {
        let on: sys::OniBool = self
            .get_property(sys::ONI_STREAM_PROPERTY_MIRRORING, "mirroring")
            .ok()?;
        Some(on != 0)
    }

    /// Turns mirroring on or off. Quirk (measured on `kinect_window.oni`): a file stream reads
    /// mirroring on and refuses to change it.
    pub fn set_mirroring(&mut self, on: bool) -> Result<()> {
        let value: sys::OniBool = on.into();
        self.set_property(sys::ONI_STREAM_PROPERTY_MIRRORING, &value, "mirroring")
    }

    /// The number of frames of a file stream (`None` for a live sensor).
    pub fn frame_count(&self) -> Option<usize> {
        let n: c_int = self
            .get_property(
                sys::ONI_STREAM_PROPERTY_NUMBER_OF_FRAMES,
                "number of frames",
            )
            .ok()?;
        usize::try_from(n).ok()
    }

    /// The horizontal and vertical field of view in radians, when the stream reports them.
    /// Quirk (measured on `kinect_window.oni`): the depth stream reports the IR camera's
    /// (1.0145 x 0.7898 rad, fx = 575.8 at 640 px), wrong for depth registered to colour, and
    /// the colour stream's query fails.
    pub fn field_of_view(&self) -> Option<(f32, f32)> {
        let h: f32 = self
            .get_property(sys::ONI_STREAM_PROPERTY_HORIZONTAL_FOV, "horizontal FOV")
            .ok()?;
        let v: f32 = self
            .get_property(sys::ONI_STREAM_PROPERTY_VERTICAL_FOV, "vertical FOV")
            .ok()?;
        (h.is_finite()
            && v.is_finite()
            && h > 0.0
            && v > 0.0
            && h < std::f32::consts::PI
            && v < std::f32::consts::PI)
            .then_some((h, v))
    }

    /// Starts delivering frames.
    pub fn start(&mut self) -> Result<()> {
        if !self.started {
            // SAFETY: valid handle.
            check(
                unsafe { sys::oniStreamStart(self.raw) },
                &format!("oniStreamStart({})", self.sensor.name()),
            )?;
            self.started = true;
        }
        Ok(())
    }

    /// Stops delivering frames.
    pub fn stop(&mut self) {
        if self.started {
            // SAFETY: valid, started handle.
            unsafe { sys::oniStreamStop(self.raw) };
            self.started = false;
        }
    }

    /// Reads the next frame, blocking until there is one (use [`wait_for_any`] to wait with a
    /// timeout).
    pub fn read_frame(&self) -> Result<VideoFrame<'_>> {
        let mut raw: *mut sys::OniFrame = std::ptr::null_mut();
        // SAFETY: valid handle and out-pointer; the frame is released by `VideoFrame`.
        check(
            unsafe { sys::oniStreamReadFrame(self.raw, &mut raw) },
            &format!("oniStreamReadFrame({})", self.sensor.name()),
        )?;
        if raw.is_null() {
            return Err(Error::input(format!(
                "OpenNI2 oniStreamReadFrame({}) gave no frame",
                self.sensor.name()
            )));
        }
        Ok(VideoFrame {
            raw,
            _stream: PhantomData,
        })
    }

    fn get_property<T: Copy + Default>(&self, id: u32, what: &str) -> Result<T> {
        let mut value = T::default();
        let mut size = std::mem::size_of::<T>() as c_int;
        // SAFETY: `value` has `size` writable bytes; OpenNI2 checks the size.
        check(
            unsafe {
                sys::oniStreamGetProperty(
                    self.raw,
                    id as c_int,
                    (&mut value as *mut T).cast::<c_void>(),
                    &mut size,
                )
            },
            &format!("oniStreamGetProperty({} {what})", self.sensor.name()),
        )?;
        Ok(value)
    }

    fn set_property<T: Copy>(&mut self, id: u32, value: &T, what: &str) -> Result<()> {
        // SAFETY: `value` has size_of::<T>() readable bytes.
        check(
            unsafe {
                sys::oniStreamSetProperty(
                    self.raw,
                    id as c_int,
                    (value as *const T).cast::<c_void>(),
                    std::mem::size_of::<T>() as c_int,
                )
            },
            &format!("oniStreamSetProperty({} {what})", self.sensor.name()),
        )
    }
}

/// Waits up to `timeout_ms` milliseconds (-1: forever) for a frame on any of `streams`, and
/// returns the index of a stream that has one, or `None` on timeout.
pub fn wait_for_any(streams: &[&Stream], timeout_ms: i32) -> Result<Option<usize>> {
    if streams.is_empty() {
        return Ok(None);
    }
    let mut raw: Vec<sys::OniStreamHandle> = streams.iter().map(|s| s.raw).collect();
    let mut index: c_int = -1;
    // SAFETY: `raw` holds `len` valid stream handles; `index` is a valid out-pointer.
    let status = unsafe {
        sys::oniWaitForAnyStream(raw.as_mut_ptr(), raw.len() as c_int, &mut index, timeout_ms)
    };
    if status == sys::OniStatus_ONI_STATUS_TIME_OUT {
        return Ok(None);
    }
    check(status, "oniWaitForAnyStream")?;
    usize::try_from(index)
        .ok()
        .filter(|&i| i < streams.len())
        .map(Some)
        .ok_or_else(|| {
            Error::input(format!(
                "OpenNI2 oniWaitForAnyStream gave stream index {index}"
            ))
        })
}

/// One frame of a stream, released (`oniFrameRelease`) when dropped.
pub struct VideoFrame<'s> {
    raw: *mut sys::OniFrame,
    _stream: PhantomData<&'s Stream>,
}

impl Drop for VideoFrame<'_> {
    fn drop(&mut self) {
        // SAFETY: the frame came from oniStreamReadFrame and is released once.
        unsafe { sys::oniFrameRelease(self.raw) };
    }
}

impl VideoFrame<'_> {
    fn frame(&self) -> &sys::OniFrame {
        // SAFETY: valid until released in Drop.
        unsafe { &*self.raw }
    }

    /// The sensor that produced it (`None` for a type this wrapper does not know).
    pub fn sensor(&self) -> Option<SensorType> {
        SensorType::from_sys(self.frame().sensorType)
    }

    /// The device's timestamp in microseconds (a file's recorded timestamp).
    pub fn timestamp_us(&self) -> u64 {
        self.frame().timestamp
    }

    /// The driver's frame number (a file's count from 1).
    pub fn frame_index(&self) -> i64 {
        self.frame().frameIndex as i64
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.frame().width.max(0) as u32
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.frame().height.max(0) as u32
    }

    /// Bytes from one row to the next.
    pub fn stride(&self) -> usize {
        self.frame().stride.max(0) as usize
    }

    /// The frame's pixel format.
    pub fn format(&self) -> PixelFormat {
        PixelFormat::from_sys(self.frame().videoMode.pixelFormat)
    }

    /// The pixel data (`dataSize` bytes).
    pub fn data(&self) -> &[u8] {
        let f = self.frame();
        if f.data.is_null() || f.dataSize <= 0 {
            return &[];
        }
        // SAFETY: OpenNI2 owns `dataSize` bytes at `data` until the frame is released.
        unsafe { std::slice::from_raw_parts(f.data.cast::<u8>(), f.dataSize as usize) }
    }
}
