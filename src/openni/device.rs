//! An open OpenNI2 device (a live sensor or an `.oni` file): its sensors, video modes,
//! registration, depth-colour sync and playback control.

use std::ffi::CString;
use std::os::raw::{c_int, c_void};
use std::sync::Arc;

use super::{
    check, initialise, list_all_devices, sensor_modes, sys, DeviceInfo, SensorType, Stream,
    VideoMode,
};
use crate::error::{Error, Result};

/// What `arlight` says when no sensor can be found, on one line.
pub(crate) const NO_DEVICE_MESSAGE: &str = "no OpenNI2 device found: check that the sensor is \
     plugged in (lsusb), that your user may access it (udev rules / run as root), and that \
     OpenNI2 has a driver for it (PS1080 for PrimeSense/Xtion; libFreenectDriver.so for a \
     Kinect v1)";

/// The raw handle; closed when the last [`Device`] or [`Stream`] holding it goes.
pub(super) struct DeviceHandle(pub(super) sys::OniDeviceHandle);

// SAFETY: OpenNI2 guards its device objects with internal locks, and a handle is an opaque
// pointer that any thread may pass to the C API; `DeviceHandle` is never shared without `Arc`
// and is closed exactly once.
unsafe impl Send for DeviceHandle {}
unsafe impl Sync for DeviceHandle {}

impl Drop for DeviceHandle {
    fn drop(&mut self) {
        // SAFETY: the handle came from oniDeviceOpen and every stream of it holds this
        // `Arc`, so all of them are destroyed already.
        unsafe { sys::oniDeviceClose(self.0) };
    }
}

/// An open device. Streams created from it keep it open; it closes itself when the last of
/// them and the device itself are dropped.
pub struct Device {
    handle: Arc<DeviceHandle>,
    info: DeviceInfo,
}

impl Device {
    /// Opens the device at `uri`: a sensor's URI from [`super::list_devices`], or the path of an
    /// `.oni` recording. The DummyDevice is refused.
    pub fn open(uri: &str) -> Result<Device> {
        initialise()?;
        if list_all_devices()?
            .iter()
            .any(|d| d.uri == uri && d.is_dummy())
        {
            return Err(Error::input(format!(
                "OpenNI2 device '{uri}' is the DummyDevice, which arlight never uses (it \
                 crashes at teardown)"
            )));
        }
        let c_uri = CString::new(uri)
            .map_err(|_| Error::input(format!("OpenNI2 device URI '{uri}' contains a NUL")))?;
        let mut raw: sys::OniDeviceHandle = std::ptr::null_mut();
        // SAFETY: `c_uri` is NUL-terminated and `raw` a valid out-pointer.
        check(
            unsafe { sys::oniDeviceOpen(c_uri.as_ptr(), &mut raw) },
            "oniDeviceOpen",
        )
        .map_err(|e| Error::input(format!("cannot open '{uri}': {e}")))?;
        if raw.is_null() {
            return Err(Error::input(format!(
                "OpenNI2 oniDeviceOpen('{uri}') gave no device"
            )));
        }
        let handle = Arc::new(DeviceHandle(raw));
        let mut info = sys::OniDeviceInfo::default();
        // SAFETY: valid handle and out-pointer.
        check(
            unsafe { sys::oniDeviceGetInfo(handle.0, &mut info) },
            "oniDeviceGetInfo",
        )?;
        let info = DeviceInfo::from_sys(&info);
        log::info!(
            "OpenNI2 opened {} ({} {})",
            info.uri,
            info.vendor,
            info.name
        );
        Ok(Device { handle, info })
    }

    /// Opens the first device OpenNI2 lists, skipping the DummyDevice. No device at all is
    /// [`Error::NoDevice`] with a one-line hint (USB, permissions, drivers).
    pub fn open_first() -> Result<Device> {
        let devices = super::list_devices()?;
        let first = devices
            .first()
            .ok_or_else(|| Error::NoDevice(NO_DEVICE_MESSAGE.into()))?;
        Device::open(&first.uri)
    }

    /// The device's URI, name, vendor and USB ids.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// Whether the device has a sensor of this type.
    pub fn has_sensor(&self, sensor: SensorType) -> bool {
        // SAFETY: valid handle; the returned pointer (possibly null) is only tested.
        !unsafe { sys::oniDeviceGetSensorInfo(self.handle.0, sensor.to_sys()) }.is_null()
    }

    /// The video modes the sensor supports (empty when the device has no such sensor).
    pub fn video_modes(&self, sensor: SensorType) -> Vec<VideoMode> {
        // SAFETY: valid handle; OpenNI2 owns the returned info for the device's lifetime.
        unsafe { sensor_modes(sys::oniDeviceGetSensorInfo(self.handle.0, sensor.to_sys())) }
    }

    /// Creates a (stopped) stream of the sensor.
    pub fn create_stream(&self, sensor: SensorType) -> Result<Stream> {
        let mut raw: sys::OniStreamHandle = std::ptr::null_mut();
        // SAFETY: valid handle and out-pointer.
        check(
            unsafe { sys::oniDeviceCreateStream(self.handle.0, sensor.to_sys(), &mut raw) },
            &format!("oniDeviceCreateStream({})", sensor.name()),
        )?;
        if raw.is_null() {
            return Err(Error::input(format!(
                "OpenNI2 oniDeviceCreateStream({}) gave no stream",
                sensor.name()
            )));
        }
        Ok(Stream::new(raw, sensor, Arc::clone(&self.handle)))
    }

    /// Whether the device can register depth to colour (`ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR`).
    /// Quirk (measured on `kinect_window.oni`): a file device says no, and its registration
    /// property cannot be read, though the recorded depth is registered.
    pub fn registration_supported(&self) -> bool {
        // SAFETY: valid handle.
        let r = unsafe {
            sys::oniDeviceIsImageRegistrationModeSupported(
                self.handle.0,
                sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR,
            )
        };
        r != 0
    }

    /// Whether depth is registered to colour, when the device can say.
    pub fn registration(&self) -> Option<bool> {
        let mode: sys::OniImageRegistrationMode = self
            .get_property(sys::ONI_DEVICE_PROPERTY_IMAGE_REGISTRATION, "registration")
            .ok()?;
        Some(mode == sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR)
    }

    /// Turns depth-to-colour registration on or off.
    pub fn set_registration(&self, on: bool) -> Result<()> {
        let mode = if on {
            sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR
        } else {
            sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_OFF
        };
        self.set_property(
            sys::ONI_DEVICE_PROPERTY_IMAGE_REGISTRATION,
            &mode,
            "registration",
        )
    }

    /// Turns the driver's depth-colour frame synchronisation on or off.
    pub fn set_depth_colour_sync(&self, on: bool) -> Result<()> {
        if on {
            // SAFETY: valid handle.
            check(
                unsafe { sys::oniDeviceEnableDepthColorSync(self.handle.0) },
                "oniDeviceEnableDepthColorSync",
            )
        } else {
            // SAFETY: valid handle.
            unsafe { sys::oniDeviceDisableDepthColorSync(self.handle.0) };
            Ok(())
        }
    }

    /// Sets a file device's playback speed: 1 = recorded rate, 0 = as fast as possible,
    /// -1 = manual (the next frame is read when the previous one was; no frame is dropped).
    /// Fails on a live sensor.
    pub fn set_playback_speed(&self, speed: f32) -> Result<()> {
        self.set_property(
            sys::ONI_DEVICE_PROPERTY_PLAYBACK_SPEED,
            &speed,
            "playback speed",
        )
    }

    /// Turns a file device's looping on or off. Fails on a live sensor.
    pub fn set_playback_repeat(&self, repeat: bool) -> Result<()> {
        let value: sys::OniBool = repeat.into();
        self.set_property(
            sys::ONI_DEVICE_PROPERTY_PLAYBACK_REPEAT_ENABLED,
            &value,
            "playback repeat",
        )
    }

    fn get_property<T: Copy + Default>(&self, id: u32, what: &str) -> Result<T> {
        let mut value = T::default();
        let mut size = std::mem::size_of::<T>() as c_int;
        // SAFETY: `value` has `size` writable bytes; OpenNI2 checks the size.
        check(
            unsafe {
                sys::oniDeviceGetProperty(
                    self.handle.0,
                    id as c_int,
                    (&mut value as *mut T).cast::<c_void>(),
                    &mut size,
                )
            },
            &format!("oniDeviceGetProperty({what})"),
        )?;
        Ok(value)
    }

    fn set_property<T: Copy>(&self, id: u32, value: &T, what: &str) -> Result<()> {
        // SAFETY: `value` has size_of::<T>() readable bytes.
        check(
            unsafe {
                sys::oniDeviceSetProperty(
                    self.handle.0,
                    id as c_int,
                    (value as *const T).cast::<c_void>(),
                    std::mem::size_of::<T>() as c_int,
                )
            },
            &format!("oniDeviceSetProperty({what})"),
        )
    }
}
