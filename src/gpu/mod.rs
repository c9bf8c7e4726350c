//! Vulkan through ash: the context (instance, device, queue, allocator), buffers and images
//! that free themselves, compute kernels checked against their SPIR-V, command recording with
//! barriers derived from each command's declared use, the timestamp profiler, and the
//! swapchain of a window's surface (the presenter's; the window itself is `present/`'s).

mod buffer;
mod command;
mod context;
mod image;
mod kernel;
mod profiler;
mod reflect;
mod swapchain;

pub use buffer::{Buffer, Memory, TexelFormat, Uniform};
pub use command::{ImageInfo, Recorder};
pub use context::{
    list_devices, Context, ContextOptions, DeviceInfo, DeviceListing, Instance, SubmitOptions,
};
pub use image::{Image, ImageDesc, ImageKind, SampledImage, Sampler, SamplerDesc};
pub use kernel::{push_field, Binding, Kernel, Push, PushConstants};
pub use profiler::{FrameTimings, Profiler, ScopeTiming};
pub use reflect::{Mismatch, Scalar};
pub use swapchain::{placement, Fit, Pixels, Rect, Shown, Swapchain};

/// The SPIR-V of a kernel compiled by build.rs from `glsl/<name>.comp`.
#[macro_export]
macro_rules! spirv {
    ($name:literal) => {
        include_bytes!(concat!(env!("OUT_DIR"), "/", $name, ".spv")).as_slice()
    };
}

/// What a kernel's descriptor slot is bound to (and what the recorder tracks it by).
pub enum Bind {
    /// A storage buffer and its size in bytes.
    Buffer(ash::vk::Buffer, u64),
    /// A storage image's view (used in the GENERAL layout) and its image.
    Image(ash::vk::ImageView, command::ImageInfo),
    /// A storage texel buffer's view and its buffer.
    Texels(ash::vk::BufferView, ash::vk::Buffer),
    /// A uniform buffer and its size in bytes.
    Uniform(ash::vk::Buffer, u64),
    /// A sampled image's view (used in SHADER_READ_ONLY_OPTIMAL), its sampler and its image.
    Sampled(ash::vk::ImageView, ash::vk::Sampler, command::ImageInfo),
}

/// Anything that can be bound (a [`Buffer`], its [`Texels`] or an [`Image`]).
pub trait Bindable {
    fn bind(&self) -> Bind;
}

/// A buffer's storage texel buffer view ([`Buffer::texels`]).
pub struct Texels(pub(crate) ash::vk::BufferView, pub(crate) ash::vk::Buffer);

impl Bindable for Texels {
    fn bind(&self) -> Bind {
        Bind::Texels(self.0, self.1)
    }
}

/// Workgroup count covering `n` items with groups of `local`.
pub fn groups(n: u32, local: u32) -> u32 {
    n.div_ceil(local)
}
