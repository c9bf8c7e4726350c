//! The Vulkan context: instance (with the validation layer when asked), the chosen physical
//! device, one compute queue, the allocator and a command pool.

use std::ffi::{c_void, CStr, CString};
use std::mem::ManuallyDrop;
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
    messages: *mut Messages,
    pub physical: vk::PhysicalDevice,
    pub device: ash::Device,
    pub push_descriptor: ash::khr::push_descriptor::Device,
    pub queue: vk::Queue,
    pub queue_family: u32,
    pub info: DeviceInfo,
    pub(crate) allocator: ManuallyDrop<Mutex<Allocator>>,
    submit: Mutex<(vk::CommandPool, vk::Fence)>,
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
}

fn candidates(instance: &ash::Instance) -> Result<Vec<Candidate>> {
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
            let push_descriptor = exts.iter().any(|e| {
                CStr::from_ptr(e.extension_name.as_ptr()) == ash::khr::push_descriptor::NAME
            });
            out.push(Candidate {
                physical,
                props,
                driver,
                queue_family,
                push_descriptor,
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
    if c.queue_family.is_none() {
        return Some("no compute queue".into());
    }
    if !c.push_descriptor {
        return Some("no VK_KHR_push_descriptor".into());
    }
    None
}

fn create_instance(
    entry: &ash::Entry,
    validation: bool,
    messages: *mut Messages,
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
    let mut extensions = Vec::new();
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
    let (instance, _) = create_instance(&entry, false, std::ptr::null_mut())?;
    let result = candidates(&instance).map(|cs| {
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
        let entry = load_entry()?;
        let messages: *mut Messages = Box::into_raw(Box::new(Mutex::new(Vec::new())));
        let created = Self::create(entry, options, messages);
        if created.is_err() {
            // SAFETY: the messenger (if any) was destroyed with the failed instance.
            drop(unsafe { Box::from_raw(messages) });
        }
        created
    }

    fn create(
        entry: ash::Entry,
        options: &ContextOptions,
        messages: *mut Messages,
    ) -> Result<Arc<Context>> {
        let (instance, debug) = create_instance(&entry, options.validation, messages)?;
        let destroy_instance =
            |debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>| unsafe {
                if let Some((loader, m)) = debug {
                    loader.destroy_debug_utils_messenger(m, None);
                }
                instance.destroy_instance(None);
            };
        let all = match candidates(&instance) {
            Ok(c) => c,
            Err(e) => {
                destroy_instance(debug);
                return Err(e);
            }
        };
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
            destroy_instance(debug);
            return Err(Error::NoDevice(msg));
        };
        let physical = chosen.physical;
        let queue_family = chosen.queue_family.unwrap();

        // SAFETY: physical belongs to instance; every pointer outlives its call.
        unsafe {
            let family_props = instance.get_physical_device_queue_family_properties(physical)
                [queue_family as usize];
            let mut f12_avail = vk::PhysicalDeviceVulkan12Features::default();
            let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12_avail);
            instance.get_physical_device_features2(physical, &mut f2);
            let base = f2.features;
            let int64_atomics = f12_avail.shader_buffer_int64_atomics == vk::TRUE;

            let mut f13 = vk::PhysicalDeviceVulkan13Features::default().synchronization2(true);
            let mut f12 = vk::PhysicalDeviceVulkan12Features::default()
                .host_query_reset(true)
                .shader_buffer_int64_atomics(int64_atomics);
            let features = vk::PhysicalDeviceFeatures::default()
                .shader_int64(base.shader_int64 == vk::TRUE)
                .shader_float64(base.shader_float64 == vk::TRUE);
            let priorities = [1.0f32];
            let queue_info = [vk::DeviceQueueCreateInfo::default()
                .queue_family_index(queue_family)
                .queue_priorities(&priorities)];
            let exts = [ash::khr::push_descriptor::NAME.as_ptr()];
            let info = vk::DeviceCreateInfo::default()
                .queue_create_infos(&queue_info)
                .enabled_extension_names(&exts)
                .enabled_features(&features)
                .push_next(&mut f12)
                .push_next(&mut f13);
            let device = match instance.create_device(physical, &info, None) {
                Ok(d) => d,
                Err(e) => {
                    destroy_instance(debug);
                    return Err(Error::Vulkan {
                        context: "vkCreateDevice".into(),
                        result: e,
                    });
                }
            };
            let queue = device.get_device_queue(queue_family, 0);
            let push_descriptor = ash::khr::push_descriptor::Device::new(&instance, &device);

            let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
            let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup);
            instance.get_physical_device_properties2(physical, &mut props2);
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

            let allocator = Allocator::new(&AllocatorCreateDesc {
                instance: instance.clone(),
                device: device.clone(),
                physical_device: physical,
                debug_settings: Default::default(),
                buffer_device_address: false,
                allocation_sizes: Default::default(),
            })
            .map_err(|e| Error::Internal(format!("gpu-allocator: {e}")))?;
            let pool = device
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
            let fence = device
                .create_fence(&vk::FenceCreateInfo::default(), None)
                .vk("vkCreateFence")?;
            log::info!(
                "Vulkan device: {} ({}, {})",
                info.name,
                info.kind,
                info.driver
            );
            Ok(Arc::new(Context {
                entry,
                instance,
                debug,
                messages,
                physical,
                device,
                push_descriptor,
                queue,
                queue_family,
                info,
                allocator: ManuallyDrop::new(Mutex::new(allocator)),
                submit: Mutex::new((pool, fence)),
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

    /// Records commands with `record`, submits them on the queue and waits for them. Returns
    /// the host's submit-to-fence time in milliseconds. With a profiler, `record` can open
    /// scopes; their timestamps are read when the frame ends.
    pub fn submit<R>(
        &self,
        profiler: Option<&mut Profiler>,
        record: impl FnOnce(&mut Recorder) -> Result<R>,
    ) -> Result<R> {
        let guard = self
            .submit
            .lock()
            .map_err(|_| Error::Internal("submit lock poisoned".into()))?;
        let (pool, fence) = *guard;
        // SAFETY: the pool is used only under the lock; the command buffer is freed below.
        unsafe {
            let cmd = self
                .device
                .allocate_command_buffers(
                    &vk::CommandBufferAllocateInfo::default()
                        .command_pool(pool)
                        .command_buffer_count(1),
                )
                .vk("vkAllocateCommandBuffers")?[0];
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
                let value = record(&mut rec)?;
                rec.barrier_to_host();
                let profiler = rec.finish()?;
                self.device
                    .end_command_buffer(cmd)
                    .vk("vkEndCommandBuffer")?;
                let cmds = [cmd];
                let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
                let start = Instant::now();
                self.device
                    .queue_submit(self.queue, &submit, fence)
                    .vk("vkQueueSubmit")?;
                let waited = self
                    .device
                    .wait_for_fences(&[fence], true, u64::MAX)
                    .vk("vkWaitForFences");
                let host_ms = start.elapsed().as_secs_f64() * 1e3;
                self.device.reset_fences(&[fence]).vk("vkResetFences")?;
                waited?;
                if let Some(p) = profiler {
                    p.add_host_submit_ms(host_ms);
                }
                Ok(value)
            })();
            self.device.free_command_buffers(pool, &[cmd]);
            result
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: every resource holding an Arc<Context> is gone, so nothing uses the device.
        unsafe {
            let _ = self.device.device_wait_idle();
            if let Ok(guard) = self.submit.lock() {
                self.device.destroy_fence(guard.1, None);
                self.device.destroy_command_pool(guard.0, None);
            }
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            if let Some((loader, messenger)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            self.instance.destroy_instance(None);
            drop(Box::from_raw(self.messages));
        }
    }
}
