//! Vulkan through ash: the context (instance, device, queue, allocator), buffers and images
//! that free themselves, compute kernels checked against their SPIR-V, command recording with
//! barriers, and the timestamp profiler.

mod buffer;
mod command;
mod context;
mod image;
mod kernel;
mod profiler;
mod reflect;

pub use buffer::{Buffer, Memory, TexelFormat};
pub use command::Recorder;
pub use context::{list_devices, Context, ContextOptions, DeviceInfo, DeviceListing};
pub use image::Image;
pub use kernel::{Binding, Kernel};
pub use profiler::{FrameTimings, Profiler, ScopeTiming};

/// The SPIR-V of a kernel compiled by build.rs from `glsl/<name>.comp`.
#[macro_export]
macro_rules! spirv {
    ($name:literal) => {
        include_bytes!(concat!(env!("OUT_DIR"), "/", $name, ".spv")).as_slice()
    };
}

/// What a kernel's descriptor slot is bound to.
pub enum Bind {
    /// A storage buffer and its size in bytes.
    Buffer(ash::vk::Buffer, u64),
    /// A storage image's view (in the GENERAL layout).
    Image(ash::vk::ImageView),
    /// A storage texel buffer's view.
    Texels(ash::vk::BufferView),
}

/// Anything that can be bound (a [`Buffer`], its [`Texels`] or an [`Image`]).
pub trait Bindable {
    fn bind(&self) -> Bind;
}

/// A buffer's storage texel buffer view ([`Buffer::texels`]).
pub struct Texels(pub(crate) ash::vk::BufferView);

impl Bindable for Texels {
    fn bind(&self) -> Bind {
        Bind::Texels(self.0)
    }
}

/// Workgroup count covering `n` items with groups of `local`.
pub fn groups(n: u32, local: u32) -> u32 {
    n.div_ceil(local)
}
