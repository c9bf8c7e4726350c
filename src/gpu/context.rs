//! The Vulkan context: instance (with the validation layer when asked), the chosen physical
//! device, one compute queue, the allocator and a command pool.

use std::collections::HashMap;
use std::ffi::{c_void, CStr, CString};
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use super::command::Recorder;
use super::profiler::Profiler;
use crate::error::{Error, Result, VkContext};

/// How to create the context.
#[derive(Clone, Debug, Default)]
pub struct ContextOptions {
    /// Enable `VK_LAYER_KHRONOS_validation` with synchronization validation.
    pub validation: bool,
    /// Choose the first device whose name contains this (case-insensitive).
    pub device_filter: Option<String>,
}

impl ContextOptions {
    /// Options from the environment: `ARLIGHT_VALIDATION=1` and `ARLIGHT_DEVICE=substring`.
    pub fn from_env() -> Self {
        ContextOptions {
            validation: std::env::var("ARLIGHT_VALIDATION").is_ok_and(|v| v == "1"),
            device_filter: std::env::var("ARLIGHT_DEVICE")
                .ok()
                .filter(|s| !s.is_empty()),
        }
    }
}

/// What `report.json` and `arlight devices` say about a device.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DeviceInfo {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub driver: String,
    /// Nanoseconds per timestamp tick.
    #[serde(skip)]
    pub timestamp_period_ns: f64,
    /// Valid bits of the compute queue's timestamps.
    #[serde(skip)]
    pub timestamp_valid_bits: u32,
    #[serde(skip)]
    pub subgroup_size: u32,
    /// Largest range of one storage-buffer binding, in bytes (128 MiB on lavapipe).
    #[serde(skip)]
    pub max_storage_buffer_range: u64,
    /// Most texels in one texel buffer view (2^27 on lavapipe; Vulkan's minimum is 65536).
    #[serde(skip)]
    pub max_texel_buffer_elements: u64,
    #[serde(skip)]
    pub shader_int64_atomics: bool,
}

/// Validation messages (WARNING and ERROR) collected by the debug messenger.
type Messages = Mutex<Vec<String>>;

/// The Vulkan instance, device, compute queue and allocator. Every GPU resource holds an
/// `Arc<Context>`, so the context is destroyed last.
pub struct Context {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    /// Debug names of buffers, images and pipelines (with the validation layer).
    names: Option<ash::ext::debug_utils::Device>,
    messages: *mut Messages,
    pub physical: vk::PhysicalDevice,
    pub device: ash::Device,
    pub push_descriptor: ash::khr::push_descriptor::Device,
    pub queue: vk::Queue,
    pub queue_family: u32,
    pub info: DeviceInfo,
    /// The window's surface, when the instance had one ([`Instance::with_surface`]).
    pub(crate) surface: Option<Surface>,
    /// `VK_KHR_swapchain`'s functions, with a surface.
    pub(crate) swapchain_fns: Option<ash::khr::swapchain::Device>,
    pub(crate) allocator: ManuallyDrop<Mutex<Allocator>>,
    submit: Mutex<Submits>,
    /// The timeline semaphore every submit signals (its value counts the submits).
    timeline: vk::Semaphore,
    /// Per resource, the timeline value of the last submit that used it.
    last_use: Mutex<HashMap<u64, u64>>,
    /// Resources dropped while a submit that used them may be in flight: (value, resource).
    retired: Mutex<Vec<(u64, Retired)>>,
    /// Commands and pipeline barriers recorded, over every submit.
    commands: AtomicU64,
    barriers: AtomicU64,
}

/// The command pool and what is in flight on the queue.
struct Submits {
    pool: vk::CommandPool,
    /// The timeline value of the last submit.
    value: u64,
    /// Command buffers of submits not waited for: (value, command buffer).
    in_flight: Vec<(u64, vk::CommandBuffer)>,
}

/// A resource whose destruction waits for the timeline.
pub(crate) enum Retired {
    Buffer {
        raw: vk::Buffer,
        view: vk::BufferView,
        allocation: Option<gpu_allocator::vulkan::Allocation>,
    },
    Image {
        raw: vk::Image,
        view: vk::ImageView,
        allocation: Option<gpu_allocator::vulkan::Allocation>,
    },
}

impl Retired {
    fn key(&self) -> u64 {
        use vk::Handle;
        match self {
            Retired::Buffer { raw, .. } => raw.as_raw(),
            Retired::Image { raw, .. } => raw.as_raw(),
        }
    }
}

/// How [`Context::submit_with`] submits.
#[derive(Clone, Debug, Default)]
pub struct SubmitOptions {
    /// Semaphores to wait on before the commands run: (semaphore, value for a timeline one,
    /// ignored for a binary one, stages that wait).
    pub wait: Vec<(vk::Semaphore, u64, vk::PipelineStageFlags2)>,
    /// Semaphores to signal when the commands end: (semaphore, value for a timeline one).
    pub signal: Vec<(vk::Semaphore, u64)>,
    /// Return at once, without waiting for the commands to end: the caller waits for the
    /// returned timeline value ([`Context::wait_for`]) before reading what they wrote.
    pub no_wait: bool,
}

/// A Vulkan instance, made before the device so that a surface can be made from it and
/// constrain the device's queue family ([`Context::with_instance`]).
pub struct Instance {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    messages: *mut Messages,
    /// The window's surface ([`Instance::with_surface`]); the context takes it over.
    surface: Option<Surface>,
}

/// A window's surface. It holds what keeps the window alive, so that the window outlives it.
pub(crate) struct Surface {
    pub(crate) loader: ash::khr::surface::Instance,
    pub(crate) raw: vk::SurfaceKHR,
    _window: Arc<dyn std::any::Any + Send + Sync>,
}

impl Surface {
    /// Destroys the surface (its swapchains are gone), then lets the window go.
    ///
    /// # Safety
    /// The instance is alive and no swapchain of the surface is.
    unsafe fn destroy(self) {
        self.loader.destroy_surface(self.raw, None);
    }
}

impl Instance {
    /// Creates the instance (with the validation layer and synchronization validation when
    /// `validation`).
    pub fn new(validation: bool) -> Result<Instance> {
        Self::create(validation, &[])
    }

    fn create(validation: bool, extensions: &[*const std::ffi::c_char]) -> Result<Instance> {
        let entry = load_entry()?;
        let messages: *mut Messages = Box::into_raw(Box::new(Mutex::new(Vec::new())));
        match create_instance(&entry, validation, messages, extensions) {
            Ok((instance, debug)) => Ok(Instance {
                entry,
                instance,
                debug,
                messages,
                surface: None,
            }),
            Err(e) => {
                // SAFETY: no messenger refers to the messages (the instance failed).
                drop(unsafe { Box::from_raw(messages) });
                Err(e)
            }
        }
    }

    /// Creates the instance with the surface extensions that `display` needs (from
    /// ash-window), and a surface for `window` on it. `keep` keeps the window alive until the
    /// surface is destroyed (with the context that takes this instance over). The device is
    /// then chosen among those with a compute queue family that presents to the surface and
    /// `VK_KHR_swapchain` ([`Context::with_instance`]).
    pub fn with_surface(
        validation: bool,
        display: raw_window_handle::RawDisplayHandle,
        window: raw_window_handle::RawWindowHandle,
        keep: Arc<dyn std::any::Any + Send + Sync>,
    ) -> Result<Instance> {
        let required = ash_window::enumerate_required_extensions(display).map_err(|e| {
            Error::NoDevice(format!(
                "no Vulkan surface extension for this kind of display ({e})"
            ))
        })?;
        let entry = load_entry()?;
        // SAFETY: enumerating extensions has no preconditions.
        let available =
            unsafe { entry.enumerate_instance_extension_properties(None) }.unwrap_or_default();
        for &name in required {
            // SAFETY: ash-window's names are NUL-terminated statics.
            let name = unsafe { CStr::from_ptr(name) };
            if !available
                .iter()
                .any(|e| unsafe { CStr::from_ptr(e.extension_name.as_ptr()) } == name)
            {
                return Err(Error::NoDevice(format!(
                    "the Vulkan loader offers no {} to present to this display: install a driver with window-system support (mesa-vulkan-drivers) or run with --headless",
                    name.to_string_lossy()
                )));
            }
        }
        let mut instance = Self::create(validation, required)?;
        // SAFETY: the handles are the live window's (kept alive by `keep`); the instance has
        // the extensions the display needs.
        let raw = unsafe {
            ash_window::create_surface(&instance.entry, &instance.instance, display, window, None)
        }
        .vk("vkCreate*SurfaceKHR (the window's surface)")?;
        instance.surface = Some(Surface {
            loader: ash::khr::surface::Instance::new(&instance.entry, &instance.instance),
            raw,
            _window: keep,
        });
        Ok(instance)
    }

    /// Whether the instance has a window's surface.
    pub fn has_surface(&self) -> bool {
        self.surface.is_some()
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: nothing made from the instance is alive (a Context takes the instance over).
        unsafe {
            if let Some(s) = self.surface.take() {
                s.destroy();
            }
            if let Some((loader, m)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(m, None);
            }
            self.instance.destroy_instance(None);
            drop(Box::from_raw(self.messages));
        }
    }
}

// SAFETY: the raw messages pointer is only dereferenced through its Mutex, and every other
// field is a Vulkan handle or a thread-safe ash loader.
unsafe impl Send for Context {}
unsafe impl Sync for Context {}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    let message = if data.is_null() || (*data).p_message.is_null() {
        String::from("(no message)")
    } else {
        CStr::from_ptr((*data).p_message)
            .to_string_lossy()
            .into_owned()
    };
    if severity.intersects(
        vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
            | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
    ) {
        log::error!("validation: {message}");
        if let Some(messages) = (user as *const Messages).as_ref() {
            if let Ok(mut m) = messages.lock() {
                m.push(message);
            }
        }
    } else {
        log::debug!("validation: {message}");
    }
    vk::FALSE
}

fn device_type_name(t: vk::PhysicalDeviceType) -> &'static str {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual",
        vk::PhysicalDeviceType::CPU => "cpu",
        _ => "other",
    }
}

fn device_rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

const NO_DRIVER: &str = "install a Vulkan driver: apt-get install mesa-vulkan-drivers libvulkan1 \
                         (lavapipe, software) or your GPU vendor's driver";

/// One physical device as `arlight devices` lists it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DeviceListing {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub driver: String,
    pub api: String,
    pub usable: std::result::Result<(), String>,
}

fn load_entry() -> Result<ash::Entry> {
    // SAFETY: loading the system's Vulkan loader; it is kept alive in the context.
    unsafe { ash::Entry::load() }.map_err(|e| {
        Error::NoDevice(format!(
            "cannot load the Vulkan loader libvulkan.so.1 ({e}): {NO_DRIVER}"
        ))
    })
}

fn cstr_name(raw: &[std::ffi::c_char]) -> String {
    // SAFETY: Vulkan guarantees NUL-terminated fixed-size name arrays.
    unsafe { CStr::from_ptr(raw.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

struct Candidate {
    physical: vk::PhysicalDevice,
    props: vk::PhysicalDeviceProperties,
    driver: String,
    queue_family: Option<u32>,
    push_descriptor: bool,
    /// Whether some family has compute (whether or not it can present).
    has_compute: bool,
    /// `VK_KHR_swapchain`, asked for with a surface (true without one).
    swapchain: bool,
}

/// Whether queue family `family` of a physical device can present (to a surface made between
/// instance and device creation); `None` accepts every family.
pub type CanPresent<'a> = Option<&'a dyn Fn(vk::PhysicalDevice, u32) -> bool>;

fn candidates(
    instance: &ash::Instance,
    can_present: CanPresent,
    surface: Option<&Surface>,
) -> Result<Vec<Candidate>> {
    // SAFETY: valid instance.
    let physicals =
        unsafe { instance.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
    let mut out = Vec::new();
    for physical in physicals {
        // SAFETY: physical comes from this instance.
        unsafe {
            let props = instance.get_physical_device_properties(physical);
            let mut driver_props = vk::PhysicalDeviceDriverProperties::default();
            let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver_props);
            instance.get_physical_device_properties2(physical, &mut props2);
            let driver = format!(
                "{} ({})",
                cstr_name(&driver_props.driver_name),
                cstr_name(&driver_props.driver_info)
            );
            let families = instance.get_physical_device_queue_family_properties(physical);
            // Prefer a compute family with valid timestamps; graphics+compute is fine (lavapipe
            // has one family that does everything).
            let queue_family = families
                .iter()
                .enumerate()
                .filter(|(_, f)| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
                .filter(|(i, _)| can_present.is_none_or(|p| p(physical, *i as u32)))
                .filter(|(i, _)| {
                    surface.is_none_or(|s| {
                        s.loader
                            .get_physical_device_surface_support(physical, *i as u32, s.raw)
                            .unwrap_or(false)
                    })
                })
                .min_by_key(|(_, f)| {
                    (
                        f.timestamp_valid_bits == 0,
                        f.queue_flags.contains(vk::QueueFlags::GRAPHICS),
                    )
                })
                .map(|(i, _)| i as u32);
            let exts = instance
                .enumerate_device_extension_properties(physical)
                .unwrap_or_default();
            let has = |name: &CStr| {
                exts.iter()
                    .any(|e| CStr::from_ptr(e.extension_name.as_ptr()) == name)
            };
            let push_descriptor = has(ash::khr::push_descriptor::NAME);
            let swapchain = surface.is_none() || has(ash::khr::swapchain::NAME);
            let has_compute = families
                .iter()
                .any(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE));
            out.push(Candidate {
                physical,
                props,
                driver,
                queue_family,
                push_descriptor,
                has_compute,
                swapchain,
            });
        }
    }
    Ok(out)
}

fn unusable_reason(c: &Candidate) -> Option<String> {
    if c.props.api_version < vk::API_VERSION_1_3 {
        return Some(format!(
            "Vulkan {}.{} (1.3 needed)",
            vk::api_version_major(c.props.api_version),
            vk::api_version_minor(c.props.api_version)
        ));
    }
    if c.queue_family.is_none() && c.has_compute {
        return Some(
            "no compute queue family that can present to the window (run with --headless, or choose a device whose compute queue presents with ARLIGHT_DEVICE)"
                .into(),
        );
    }
    if c.queue_family.is_none() {
        return Some("no compute queue".into());
    }
    if !c.push_descriptor {
        return Some("no VK_KHR_push_descriptor".into());
    }
    if !c.swapchain {
        return Some("no VK_KHR_swapchain to present to the window".into());
    }
    None
}

fn create_instance(
    entry: &ash::Entry,
    validation: bool,
    messages: *mut Messages,
    surface_extensions: &[*const std::ffi::c_char],
) -> Result<(
    ash::Instance,
    Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
)> {
    let app_name = CString::new("arlight").unwrap();
    let app = vk::ApplicationInfo::default()
        .application_name(&app_name)
        .engine_name(&app_name)
        .api_version(vk::API_VERSION_1_3);
    let layer = CString::new("VK_LAYER_KHRONOS_validation").unwrap();
    let mut layers = Vec::new();
    let mut extensions = surface_extensions.to_vec();
    if validation {
        // SAFETY: enumerating layers has no preconditions.
        let available = unsafe { entry.enumerate_instance_layer_properties() }.unwrap_or_default();
        let found = available
            .iter()
            .any(|l| cstr_name(&l.layer_name) == "VK_LAYER_KHRONOS_validation");
        if !found {
            return Err(Error::NoDevice(
                "validation was requested but VK_LAYER_KHRONOS_validation is not installed: apt-get install vulkan-validationlayers".into(),
            ));
        }
        layers.push(layer.as_ptr());
        extensions.push(ash::ext::debug_utils::NAME.as_ptr());
    }
    let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
    let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
    let severity = vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
        | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
        | vk::DebugUtilsMessageSeverityFlagsEXT::INFO;
    let types = vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE;
    let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(severity)
        .message_type(types)
        .pfn_user_callback(Some(debug_callback))
        .user_data(messages as *mut c_void);
    let mut info = vk::InstanceCreateInfo::default()
        .application_info(&app)
        .enabled_layer_names(&layers)
        .enabled_extension_names(&extensions);
    if validation {
        info = info.push_next(&mut features).push_next(&mut messenger_info);
    }
    // SAFETY: all pointers in `info` outlive the call.
    let instance = unsafe { entry.create_instance(&info, None) }.map_err(|e| match e {
        vk::Result::ERROR_INCOMPATIBLE_DRIVER => {
            Error::NoDevice(format!("no Vulkan 1.3 driver: {NO_DRIVER}"))
        }
        e => Error::Vulkan {
            context: "vkCreateInstance".into(),
            result: e,
        },
    })?;
    let debug = if validation {
        let loader = ash::ext::debug_utils::Instance::new(entry, &instance);
        // A fresh create info: the one above was chained into the instance's pNext list.
        let messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(severity)
            .message_type(types)
            .pfn_user_callback(Some(debug_callback))
            .user_data(messages as *mut c_void);
        // SAFETY: valid instance; the callback data outlives the messenger (freed in Drop).
        let messenger = unsafe { loader.create_debug_utils_messenger(&messenger_info, None) }
            .vk("vkCreateDebugUtilsMessengerEXT")?;
        Some((loader, messenger))
    } else {
        None
    };
    Ok((instance, debug))
}

/// Lists the Vulkan devices and whether arlight can use each.
pub fn list_devices() -> Result<Vec<DeviceListing>> {
    let entry = load_entry()?;
    let (instance, _) = create_instance(&entry, false, std::ptr::null_mut(), &[])?;
    let result = candidates(&instance, None, None).map(|cs| {
        cs.iter()
            .map(|c| DeviceListing {
                name: cstr_name(&c.props.device_name),
                kind: device_type_name(c.props.device_type).into(),
                driver: c.driver.clone(),
                api: format!(
                    "{}.{}.{}",
                    vk::api_version_major(c.props.api_version),
                    vk::api_version_minor(c.props.api_version),
                    vk::api_version_patch(c.props.api_version)
                ),
                usable: unusable_reason(c).map_or(Ok(()), Err),
            })
            .collect()
    });
    // SAFETY: nothing else uses the instance.
    unsafe { instance.destroy_instance(None) };
    result
}

impl Context {
    /// Creates the context: the best usable device (discrete > integrated > virtual > CPU,
    /// or the first matching `device_filter`) and its compute queue.
    pub fn new(options: &ContextOptions) -> Result<Arc<Context>> {
        Self::with_instance(Instance::new(options.validation)?, options, None)
    }

    /// Creates the device on `instance`: as [`Context::new`], with the queue family limited
    /// to those `can_present` accepts and, when the instance has a window's surface
    /// ([`Instance::with_surface`]), to those that present to it, with `VK_KHR_swapchain`
    /// enabled. The context takes the surface over.
    pub fn with_instance(
        instance: Instance,
        options: &ContextOptions,
        can_present: CanPresent,
    ) -> Result<Arc<Context>> {
        let all = candidates(&instance.instance, can_present, instance.surface.as_ref())?;
        let mut usable: Vec<&Candidate> = all
            .iter()
            .filter(|c| unusable_reason(c).is_none())
            .collect();
        usable.sort_by_key(|c| device_rank(c.props.device_type));
        let chosen = match &options.device_filter {
            Some(f) => usable
                .iter()
                .find(|c| {
                    cstr_name(&c.props.device_name)
                        .to_lowercase()
                        .contains(&f.to_lowercase())
                })
                .copied(),
            None => usable.first().copied(),
        };
        let Some(chosen) = chosen else {
            let names: Vec<String> = all
                .iter()
                .map(|c| {
                    format!(
                        "{} ({})",
                        cstr_name(&c.props.device_name),
                        unusable_reason(c).unwrap_or_else(|| "usable".into())
                    )
                })
                .collect();
            let msg = match &options.device_filter {
                Some(f) => format!("no usable Vulkan device matches ARLIGHT_DEVICE={f}; devices: [{}]", names.join(", ")),
                None if all.is_empty() => format!("no Vulkan device found: {NO_DRIVER}"),
                None => format!("no usable Vulkan device (need Vulkan 1.3, compute, push descriptors): [{}]; {NO_DRIVER}", names.join(", ")),
            };
            return Err(Error::NoDevice(msg));
        };
        let physical = chosen.physical;
        let queue_family = chosen
            .queue_family
            .expect("a usable device has a queue family");
        let inst = &instance.instance;

        // SAFETY: physical belongs to instance; every pointer outlives its call.
        unsafe {
            let family_props =
                inst.get_physical_device_queue_family_properties(physical)[queue_family as usize];
            let mut f12_avail = vk::PhysicalDeviceVulkan12Features::default();
            let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12_avail);
            inst.get_physical_device_features2(physical, &mut f2);
            let base = f2.features;
            let int64_atomics = f12_avail.shader_buffer_int64_atomics == vk::TRUE;
            if f12_avail.timeline_semaphore != vk::TRUE {
                return Err(Error::NoDevice(format!(
                    "{}: no timeline semaphores (Vulkan 1.2 core)",
                    cstr_name(&chosen.props.device_name)
                )));
            }

            let mut f13 = vk::PhysicalDeviceVulkan13Features::default().synchronization2(true);
            let mut f12 = vk::PhysicalDeviceVulkan12Features::default()
                .host_query_reset(true)
                .timeline_semaphore(true)
                .shader_buffer_int64_atomics(int64_atomics);
            let features = vk::PhysicalDeviceFeatures::default()
                .shader_int64(base.shader_int64 == vk::TRUE)
                .shader_float64(base.shader_float64 == vk::TRUE);
            let priorities = [1.0f32];
            let queue_info = [vk::DeviceQueueCreateInfo::default()
                .queue_family_index(queue_family)
                .queue_priorities(&priorities)];
            let mut exts = vec![ash::khr::push_descriptor::NAME.as_ptr()];
            if instance.surface.is_some() {
                exts.push(ash::khr::swapchain::NAME.as_ptr());
            }
            let info = vk::DeviceCreateInfo::default()
                .queue_create_infos(&queue_info)
                .enabled_extension_names(&exts)
                .enabled_features(&features)
                .push_next(&mut f12)
                .push_next(&mut f13);
            let device = inst
                .create_device(physical, &info, None)
                .vk("vkCreateDevice")?;
            // From here on every error path destroys the device (and what was made on it)
            // before the instance is dropped.
            let mut made = Made {
                device: &device,
                allocator: None,
                pool: vk::CommandPool::null(),
                timeline: vk::Semaphore::null(),
            };
            let queue = device.get_device_queue(queue_family, 0);
            let push_descriptor = ash::khr::push_descriptor::Device::new(inst, &device);
            let swapchain_fns = instance
                .surface
                .as_ref()
                .map(|_| ash::khr::swapchain::Device::new(inst, &device));
            let names = instance
                .debug
                .as_ref()
                .map(|_| ash::ext::debug_utils::Device::new(inst, &device));

            let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
            let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup);
            inst.get_physical_device_properties2(physical, &mut props2);
            let props = props2.properties;
            let info = DeviceInfo {
                name: cstr_name(&props.device_name),
                kind: device_type_name(props.device_type).into(),
                driver: chosen.driver.clone(),
                timestamp_period_ns: props.limits.timestamp_period as f64,
                timestamp_valid_bits: family_props.timestamp_valid_bits,
                subgroup_size: subgroup.subgroup_size,
                max_storage_buffer_range: props.limits.max_storage_buffer_range as u64,
                max_texel_buffer_elements: props.limits.max_texel_buffer_elements as u64,
                shader_int64_atomics: int64_atomics,
            };

            made.allocator = Some(
                Allocator::new(&AllocatorCreateDesc {
                    instance: inst.clone(),
                    device: device.clone(),
                    physical_device: physical,
                    debug_settings: Default::default(),
                    buffer_device_address: false,
                    allocation_sizes: Default::default(),
                })
                .map_err(|e| Error::Internal(format!("gpu-allocator: {e}")))?,
            );
            made.pool = device
                .create_command_pool(
                    &vk::CommandPoolCreateInfo::default()
                        .queue_family_index(queue_family)
                        .flags(
                            vk::CommandPoolCreateFlags::TRANSIENT
                                | vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER,
                        ),
                    None,
                )
                .vk("vkCreateCommandPool")?;
            let mut timeline_info = vk::SemaphoreTypeCreateInfo::default()
                .semaphore_type(vk::SemaphoreType::TIMELINE)
                .initial_value(0);
            made.timeline = device
                .create_semaphore(
                    &vk::SemaphoreCreateInfo::default().push_next(&mut timeline_info),
                    None,
                )
                .vk("vkCreateSemaphore(timeline)")?;
            log::info!(
                "Vulkan device: {} ({}, {})",
                info.name,
                info.kind,
                info.driver
            );
            let (allocator, pool, timeline) = made.keep();
            // The context takes the instance over (its Drop destroys it).
            let instance = ManuallyDrop::new(instance);
            Ok(Arc::new(Context {
                entry: std::ptr::read(&instance.entry),
                instance: std::ptr::read(&instance.instance),
                debug: std::ptr::read(&instance.debug),
                names,
                messages: instance.messages,
                physical,
                device,
                push_descriptor,
                queue,
                queue_family,
                info,
                surface: std::ptr::read(&instance.surface),
                swapchain_fns,
                allocator: ManuallyDrop::new(Mutex::new(allocator)),
                submit: Mutex::new(Submits {
                    pool,
                    value: 0,
                    in_flight: Vec::new(),
                }),
                timeline,
                last_use: Mutex::new(HashMap::new()),
                retired: Mutex::new(Vec::new()),
                commands: AtomicU64::new(0),
                barriers: AtomicU64::new(0),
            }))
        }
    }

    /// The WARNING and ERROR messages the validation layer has reported so far.
    pub fn validation_messages(&self) -> Vec<String> {
        // SAFETY: the pointer lives until Drop.
        unsafe {
            (*self.messages)
                .lock()
                .map(|v| v.clone())
                .unwrap_or_default()
        }
    }

    /// Whether the validation layer is on.
    pub fn validation(&self) -> bool {
        self.debug.is_some()
    }

    /// Gives `handle` its debug name (with the validation layer; validation messages name
    /// it). A name with a NUL is cut there.
    pub(crate) fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(names) = &self.names else { return };
        let name = CString::new(name.split('\0').next().unwrap_or_default()).unwrap_or_default();
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        // SAFETY: the handle belongs to this device; the name outlives the call.
        let _ = unsafe { names.set_debug_utils_object_name(&info) };
    }

    /// Commands and pipeline barriers recorded so far, over every submit.
    pub fn recorded(&self) -> (u64, u64) {
        (
            self.commands.load(Ordering::Relaxed),
            self.barriers.load(Ordering::Relaxed),
        )
    }

    /// The timeline semaphore that every submit signals (its value is the submit's).
    pub fn timeline(&self) -> vk::Semaphore {
        self.timeline
    }

    /// The timeline value the device has reached.
    pub fn completed_value(&self) -> Result<u64> {
        // SAFETY: valid timeline semaphore.
        unsafe { self.device.get_semaphore_counter_value(self.timeline) }
            .map_err(|e| self.lost(e, "vkGetSemaphoreCounterValue", &[]))
    }

    /// Waits until the timeline reaches `value`, then frees what waited for it.
    pub fn wait_for(&self, value: u64) -> Result<()> {
        let semaphores = [self.timeline];
        let values = [value];
        // SAFETY: valid timeline semaphore.
        unsafe {
            self.device.wait_semaphores(
                &vk::SemaphoreWaitInfo::default()
                    .semaphores(&semaphores)
                    .values(&values),
                u64::MAX,
            )
        }
        .map_err(|e| self.lost(e, "vkWaitSemaphores", &[]))?;
        self.collect()
    }

    /// A submit's semaphore infos: the waits (semaphore, value, stage), then the signals
    /// (semaphore, value) with the queue's timeline at `value` last.
    fn semaphore_infos(
        &self,
        wait: impl Iterator<Item = (vk::Semaphore, u64, vk::PipelineStageFlags2)>,
        signal: impl Iterator<Item = (vk::Semaphore, u64)>,
        value: u64,
    ) -> (
        Vec<vk::SemaphoreSubmitInfo<'static>>,
        Vec<vk::SemaphoreSubmitInfo<'static>>,
    ) {
        let waits = wait
            .map(|(s, v, stage)| {
                vk::SemaphoreSubmitInfo::default()
                    .semaphore(s)
                    .value(v)
                    .stage_mask(stage)
            })
            .collect();
        let signals = signal
            .chain(std::iter::once((self.timeline, value)))
            .map(|(s, v)| {
                vk::SemaphoreSubmitInfo::default()
                    .semaphore(s)
                    .value(v)
                    .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)
            })
            .collect();
        (waits, signals)
    }

    /// Resources waiting to be destroyed (dropped while a submit using them was in flight).
    pub fn retired_count(&self) -> usize {
        self.retired.lock().map(|r| r.len()).unwrap_or(0)
    }

    fn lost(&self, e: vk::Result, call: &str, scopes: &[&'static str]) -> Error {
        let context = if e == vk::Result::ERROR_DEVICE_LOST {
            match scopes {
                [] => format!("{call}: the device was lost"),
                s => format!(
                    "{call}: the device was lost while running the stage {}",
                    s.join(", ")
                ),
            }
        } else {
            call.to_string()
        };
        Error::Vulkan { context, result: e }
    }

    /// Destroys `r` now when no submit in flight used it, else once the timeline passes the
    /// last one that did.
    pub(crate) fn retire(&self, r: Retired) {
        let used = self
            .last_use
            .lock()
            .ok()
            .and_then(|mut m| m.remove(&r.key()))
            .unwrap_or(0);
        let done = self.completed_value().unwrap_or(u64::MAX);
        if used <= done {
            self.destroy(r);
        } else if let Ok(mut q) = self.retired.lock() {
            q.push((used, r));
        }
    }

    fn destroy(&self, r: Retired) {
        let allocation = match r {
            Retired::Buffer {
                raw,
                view,
                allocation,
            } => {
                // SAFETY: no submit in flight uses the buffer.
                unsafe {
                    if view != vk::BufferView::null() {
                        self.device.destroy_buffer_view(view, None);
                    }
                    self.device.destroy_buffer(raw, None);
                }
                allocation
            }
            Retired::Image {
                raw,
                view,
                allocation,
            } => {
                // SAFETY: no submit in flight uses the image.
                unsafe {
                    if view != vk::ImageView::null() {
                        self.device.destroy_image_view(view, None);
                    }
                    self.device.destroy_image(raw, None);
                }
                allocation
            }
        };
        if let Some(a) = allocation {
            if let Ok(mut alloc) = self.allocator.lock() {
                let _ = alloc.free(a);
            }
        }
    }

    /// Frees the retired resources and command buffers the timeline has passed.
    fn collect(&self) -> Result<()> {
        let done = self.completed_value()?;
        let ready: Vec<Retired> = match self.retired.lock() {
            Ok(mut q) => {
                let (ready, wait): (Vec<_>, Vec<_>) = q.drain(..).partition(|(v, _)| *v <= done);
                *q = wait;
                ready.into_iter().map(|(_, r)| r).collect()
            }
            Err(_) => Vec::new(),
        };
        for r in ready {
            self.destroy(r);
        }
        if let Ok(mut s) = self.submit.lock() {
            let pool = s.pool;
            let (ready, wait): (Vec<_>, Vec<_>) =
                s.in_flight.drain(..).partition(|(v, _)| *v <= done);
            s.in_flight = wait;
            let cmds: Vec<vk::CommandBuffer> = ready.into_iter().map(|(_, c)| c).collect();
            if !cmds.is_empty() {
                // SAFETY: these command buffers' submits completed.
                unsafe { self.device.free_command_buffers(pool, &cmds) };
            }
        }
        Ok(())
    }

    /// Records commands with `record`, submits them on the queue and waits for them. With a
    /// profiler, `record` can open scopes; their timestamps are read when the frame ends.
    pub fn submit<R>(
        &self,
        profiler: Option<&mut Profiler>,
        record: impl FnOnce(&mut Recorder) -> Result<R>,
    ) -> Result<R> {
        self.submit_with(profiler, &SubmitOptions::default(), record)
            .map(|(r, _)| r)
    }

    /// As [`Context::submit`], waiting on and signalling the semaphores of `options`, and
    /// waiting for the commands unless `options.no_wait`. Returns the submit's timeline value
    /// too. Buffers and images used by a submit not waited for are kept (when dropped) until
    /// the timeline passes it; kernels, samplers and a profiler's frame must outlive it (wait
    /// with [`Context::wait_for`] before [`Profiler::end_frame`] or dropping them).
    pub fn submit_with<R>(
        &self,
        profiler: Option<&mut Profiler>,
        options: &SubmitOptions,
        record: impl FnOnce(&mut Recorder) -> Result<R>,
    ) -> Result<(R, u64)> {
        let mut guard = self
            .submit
            .lock()
            .map_err(|_| Error::Internal("submit lock poisoned".into()))?;
        let pool = guard.pool;
        let value = guard.value + 1;
        // SAFETY: the pool is used only under the lock; the command buffer is freed below or,
        // when not waited for, once the timeline passes its value.
        unsafe {
            let cmd = self
                .device
                .allocate_command_buffers(
                    &vk::CommandBufferAllocateInfo::default()
                        .command_pool(pool)
                        .command_buffer_count(1),
                )
                .vk("vkAllocateCommandBuffers")?[0];
            let mut submitted = false;
            let result = (|| {
                self.device
                    .begin_command_buffer(
                        cmd,
                        &vk::CommandBufferBeginInfo::default()
                            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                    )
                    .vk("vkBeginCommandBuffer")?;
                let mut rec = Recorder::new(self, cmd, profiler);
                rec.barrier_from_previous();
                let out = record(&mut rec)?;
                let scopes = rec.scopes();
                let used = rec.used();
                let (profiler, commands, barriers) = rec.finish()?;
                self.commands.fetch_add(commands as u64, Ordering::Relaxed);
                self.barriers.fetch_add(barriers as u64, Ordering::Relaxed);
                log::debug!("submit {value}: {commands} commands, {barriers} barriers");
                self.device
                    .end_command_buffer(cmd)
                    .vk("vkEndCommandBuffer")?;
                let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
                let (waits, signals) = self.semaphore_infos(
                    options.wait.iter().copied(),
                    options.signal.iter().copied(),
                    value,
                );
                let submit = [vk::SubmitInfo2::default()
                    .command_buffer_infos(&cmds)
                    .wait_semaphore_infos(&waits)
                    .signal_semaphore_infos(&signals)];
                let start = Instant::now();
                self.device
                    .queue_submit2(self.queue, &submit, vk::Fence::null())
                    .map_err(|e| self.lost(e, "vkQueueSubmit2", &scopes))?;
                submitted = true;
                if let Ok(mut m) = self.last_use.lock() {
                    for key in used {
                        m.insert(key, value);
                    }
                }
                if options.no_wait {
                    return Ok(out);
                }
                let semaphores = [self.timeline];
                let values = [value];
                self.device
                    .wait_semaphores(
                        &vk::SemaphoreWaitInfo::default()
                            .semaphores(&semaphores)
                            .values(&values),
                        u64::MAX,
                    )
                    .map_err(|e| self.lost(e, "vkWaitSemaphores", &scopes))?;
                if let Some(p) = profiler {
                    p.add_host_submit_ms(start.elapsed().as_secs_f64() * 1e3);
                }
                Ok(out)
            })();
            if submitted {
                guard.value = value;
            }
            if submitted && options.no_wait && result.is_ok() {
                guard.in_flight.push((value, cmd));
            } else if !submitted || result.is_ok() {
                self.device.free_command_buffers(pool, &[cmd]);
            } else {
                // Submitted, and waiting failed (the device is lost): free it with the pool.
                guard.in_flight.push((value, cmd));
            }
            drop(guard);
            let out = result?;
            self.collect()?;
            Ok((out, value))
        }
    }
}

/// What [`Context::submit_raw`] waits on and signals: binary semaphores and a fence.
pub(crate) struct RawSubmit<'a> {
    /// Binary semaphores to wait on, and the stages that wait.
    pub wait: &'a [(vk::Semaphore, vk::PipelineStageFlags2)],
    /// Binary semaphores to signal when the commands end.
    pub signal: &'a [vk::Semaphore],
    /// Signalled when the commands end (null: none).
    pub fence: vk::Fence,
    /// The raw handles of the buffers and images the commands use: the ones dropped while
    /// the submit is in flight wait for it.
    pub used: &'a [u64],
}

impl Context {
    /// Records commands into a raw command buffer (for the swapchain, whose images the
    /// [`Recorder`] does not track) and submits them without waiting. The command buffer
    /// starts with the same global barrier as [`Context::submit`]'s (everything submitted
    /// before, and host writes, come first); the submit signals the timeline too, so that
    /// its command buffer and the resources in `used` are freed once it ends.
    pub(crate) fn submit_raw(
        &self,
        what: &RawSubmit,
        record: impl FnOnce(&ash::Device, vk::CommandBuffer) -> Result<()>,
    ) -> Result<u64> {
        let mut guard = self
            .submit
            .lock()
            .map_err(|_| Error::Internal("submit lock poisoned".into()))?;
        let pool = guard.pool;
        let value = guard.value + 1;
        // SAFETY: the pool and queue are used only under the lock; the command buffer is
        // freed below on failure, else once the timeline passes its value.
        unsafe {
            let d = &self.device;
            let cmd = d
                .allocate_command_buffers(
                    &vk::CommandBufferAllocateInfo::default()
                        .command_pool(pool)
                        .command_buffer_count(1),
                )
                .vk("vkAllocateCommandBuffers")?[0];
            let result = (|| {
                d.begin_command_buffer(
                    cmd,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .vk("vkBeginCommandBuffer")?;
                let barrier = [vk::MemoryBarrier2::default()
                    .src_stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)
                    .src_access_mask(vk::AccessFlags2::MEMORY_WRITE)
                    .dst_stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)
                    .dst_access_mask(
                        vk::AccessFlags2::MEMORY_READ | vk::AccessFlags2::MEMORY_WRITE,
                    )];
                d.cmd_pipeline_barrier2(
                    cmd,
                    &vk::DependencyInfo::default().memory_barriers(&barrier),
                );
                record(d, cmd)?;
                d.end_command_buffer(cmd).vk("vkEndCommandBuffer")?;
                let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
                // Binary semaphores: their value is ignored.
                let (waits, signals) = self.semaphore_infos(
                    what.wait.iter().map(|&(s, stage)| (s, 0, stage)),
                    what.signal.iter().map(|&s| (s, 0)),
                    value,
                );
                let submit = [vk::SubmitInfo2::default()
                    .command_buffer_infos(&cmds)
                    .wait_semaphore_infos(&waits)
                    .signal_semaphore_infos(&signals)];
                d.queue_submit2(self.queue, &submit, what.fence)
                    .map_err(|e| self.lost(e, "vkQueueSubmit2 (present)", &[]))
            })();
            match result {
                Ok(()) => {
                    guard.value = value;
                    guard.in_flight.push((value, cmd));
                    if let Ok(mut m) = self.last_use.lock() {
                        for &key in what.used {
                            m.insert(key, value);
                        }
                    }
                }
                Err(e) => {
                    d.free_command_buffers(pool, &[cmd]);
                    return Err(e);
                }
            }
        }
        drop(guard);
        self.collect()?;
        Ok(value)
    }

    /// `vkQueuePresentKHR` on the queue (under the submit lock). Returns whether the
    /// swapchain is suboptimal, or the error (ERROR_OUT_OF_DATE_KHR among them).
    pub(crate) fn queue_present(
        &self,
        info: &vk::PresentInfoKHR,
    ) -> std::result::Result<bool, vk::Result> {
        let Some(fns) = &self.swapchain_fns else {
            return Err(vk::Result::ERROR_EXTENSION_NOT_PRESENT);
        };
        let _guard = self.submit.lock().map_err(|_| vk::Result::ERROR_UNKNOWN)?;
        // SAFETY: the queue is used only under the lock; `info` is valid.
        unsafe { fns.queue_present(self.queue, info) }
    }

    /// Waits until the queue is idle (presents included), then frees what waited.
    pub(crate) fn queue_idle(&self) -> Result<()> {
        {
            let _guard = self
                .submit
                .lock()
                .map_err(|_| Error::Internal("submit lock poisoned".into()))?;
            // SAFETY: the queue is used only under the lock.
            unsafe { self.device.queue_wait_idle(self.queue) }
                .map_err(|e| self.lost(e, "vkQueueWaitIdle", &[]))?;
        }
        self.collect()
    }

    /// Whether the context has a window's surface to present to.
    pub fn presents(&self) -> bool {
        self.surface.is_some()
    }
}

/// What device creation made so far, destroyed unless kept (on an error path).
struct Made<'a> {
    device: &'a ash::Device,
    allocator: Option<Allocator>,
    pool: vk::CommandPool,
    timeline: vk::Semaphore,
}

impl Made<'_> {
    fn keep(mut self) -> (Allocator, vk::CommandPool, vk::Semaphore) {
        let out = (
            self.allocator.take().expect("the allocator was made"),
            self.pool,
            self.timeline,
        );
        self.pool = vk::CommandPool::null();
        self.timeline = vk::Semaphore::null();
        std::mem::forget(self);
        out
    }
}

impl Drop for Made<'_> {
    fn drop(&mut self) {
        // SAFETY: nothing made on the device is in use (creation failed before any submit).
        unsafe {
            if self.timeline != vk::Semaphore::null() {
                self.device.destroy_semaphore(self.timeline, None);
            }
            if self.pool != vk::CommandPool::null() {
                self.device.destroy_command_pool(self.pool, None);
            }
            drop(self.allocator.take());
            self.device.destroy_device(None);
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: every resource holding an Arc<Context> is gone, so nothing uses the device.
        unsafe {
            let _ = self.device.device_wait_idle();
            let retired: Vec<Retired> = self
                .retired
                .lock()
                .map(|mut q| q.drain(..).map(|(_, r)| r).collect())
                .unwrap_or_default();
            for r in retired {
                self.destroy(r);
            }
            if let Ok(guard) = self.submit.lock() {
                self.device.destroy_command_pool(guard.pool, None);
            }
            self.device.destroy_semaphore(self.timeline, None);
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            // Its swapchains (which hold the context) are gone.
            if let Some(s) = self.surface.take() {
                s.destroy();
            }
            if let Some((loader, messenger)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            self.instance.destroy_instance(None);
            drop(Box::from_raw(self.messages));
        }
    }
}
