//! Typed buffers that free themselves.

use std::marker::PhantomData;
use std::sync::Arc;

use ash::vk;
use bytemuck::Pod;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::context::Retired;
use super::{Bind, Bindable, Context, Texels};
use crate::error::{Error, Result, VkContext};

/// Where a buffer lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Memory {
    /// Device-local: kernels read and write it.
    Device,
    /// Host-visible, written by the host and copied to the device (staging).
    Upload,
    /// Host-visible, copied into by the device and read by the host.
    Readback,
}

/// An element type that a storage texel buffer view can show as one texel.
pub trait TexelFormat {
    /// The view's format (`r32f`, `r32ui` or `rgba32f` in GLSL).
    const FORMAT: vk::Format;
}

impl TexelFormat for f32 {
    const FORMAT: vk::Format = vk::Format::R32_SFLOAT;
}

impl TexelFormat for u32 {
    const FORMAT: vk::Format = vk::Format::R32_UINT;
}

impl TexelFormat for [f32; 4] {
    const FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;
}

/// A buffer of `len` elements of `T`. It holds its context and destroys itself on drop.
pub struct Buffer<T: Pod> {
    ctx: Arc<Context>,
    raw: vk::Buffer,
    allocation: Option<Allocation>,
    len: usize,
    memory: Memory,
    /// The storage texel buffer view over the whole buffer, once [`Buffer::with_texels`] made it.
    texel_view: vk::BufferView,
    name: String,
    _t: PhantomData<T>,
}

impl<T: Pod> Buffer<T> {
    /// Creates a buffer of `len` elements (at least one). `name` is its debug name
    /// (validation messages name it) and appears in errors.
    pub fn new(ctx: &Arc<Context>, name: &str, len: usize, memory: Memory) -> Result<Self> {
        Self::new_with_usage(ctx, name, len, memory, vk::BufferUsageFlags::empty())
    }

    fn new_with_usage(
        ctx: &Arc<Context>,
        name: &str,
        len: usize,
        memory: Memory,
        extra: vk::BufferUsageFlags,
    ) -> Result<Self> {
        let size = (len.max(1) * std::mem::size_of::<T>()) as u64;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::STORAGE_TEXEL_BUFFER
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::TRANSFER_DST
            | extra;
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        let location = match memory {
            Memory::Device => MemoryLocation::GpuOnly,
            Memory::Upload => MemoryLocation::CpuToGpu,
            Memory::Readback => MemoryLocation::GpuToCpu,
        };
        // SAFETY: valid device and create info.
        let raw = unsafe { ctx.device.create_buffer(&info, None) }
            .vk(&format!("vkCreateBuffer({name})"))?;
        ctx.set_name(raw, name);
        // SAFETY: raw is a valid buffer.
        let requirements = unsafe { ctx.device.get_buffer_memory_requirements(raw) };
        let allocation = ctx
            .allocator
            .lock()
            .map_err(|_| Error::Internal("allocator lock poisoned".into()))?
            .allocate(&AllocationCreateDesc {
                name,
                requirements,
                location,
                linear: true,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            });
        let allocation = match allocation {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: the buffer is unused.
                unsafe { ctx.device.destroy_buffer(raw, None) };
                return Err(Error::Internal(format!(
                    "cannot allocate {size} bytes for {name}: {e}"
                )));
            }
        };
        // SAFETY: the memory stays allocated while the buffer holds the allocation.
        let (device_memory, offset) = (unsafe { allocation.memory() }, allocation.offset());
        // From here on the buffer's Drop frees what was made, on every error path.
        let buffer = Buffer {
            ctx: ctx.clone(),
            raw,
            allocation: Some(allocation),
            len: len.max(1),
            memory,
            texel_view: vk::BufferView::null(),
            name: name.to_string(),
            _t: PhantomData,
        };
        // SAFETY: memory and offset come from the allocator for this buffer.
        unsafe { ctx.device.bind_buffer_memory(raw, device_memory, offset) }
            .vk(&format!("vkBindBufferMemory({name})"))?;
        Ok(buffer)
    }

    /// The buffer with a storage texel buffer view over it, one texel of `T`'s format per
    /// element, so that kernels can read it as an `imageBuffer` through [`Buffer::texels`].
    pub fn with_texels(mut self) -> Result<Self>
    where
        T: TexelFormat,
    {
        let limit = self.ctx.info.max_texel_buffer_elements;
        if self.len as u64 > limit {
            return Err(Error::Input(format!(
                "{} texels in one buffer, more than this device's texel buffers hold ({limit})",
                self.len
            )));
        }
        let info = vk::BufferViewCreateInfo::default()
            .buffer(self.raw)
            .format(T::FORMAT)
            .offset(0)
            .range(vk::WHOLE_SIZE);
        // SAFETY: the buffer is valid and has STORAGE_TEXEL_BUFFER usage.
        self.texel_view = unsafe { self.ctx.device.create_buffer_view(&info, None) }
            .vk(&format!("vkCreateBufferView({})", self.name))?;
        self.ctx.set_name(self.texel_view, &self.name);
        Ok(self)
    }

    /// The buffer as a storage texel buffer, for a [`super::Binding::Texels`] slot (a null
    /// view, which a dispatch refuses, without [`Buffer::with_texels`]).
    pub fn texels(&self) -> Texels {
        Texels(self.texel_view, self.raw)
    }

    /// The raw storage texel buffer view (null without [`Buffer::with_texels`]).
    pub fn texel_view(&self) -> vk::BufferView {
        self.texel_view
    }

    /// A host-visible buffer holding a copy of `data`.
    pub fn from_slice(ctx: &Arc<Context>, name: &str, data: &[T]) -> Result<Self> {
        let mut b = Self::new(ctx, name, data.len(), Memory::Upload)?;
        b.write(data)?;
        Ok(b)
    }

    /// The raw handle.
    pub fn raw(&self) -> vk::Buffer {
        self.raw
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the buffer is empty (never: a buffer holds at least one element).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Size in bytes.
    pub fn size_bytes(&self) -> u64 {
        (self.len * std::mem::size_of::<T>()) as u64
    }

    /// Where the buffer lives.
    pub fn memory(&self) -> Memory {
        self.memory
    }

    fn mapped_bytes(&self) -> Result<&[u8]> {
        let a = self.allocation.as_ref().unwrap();
        let bytes = a
            .mapped_slice()
            .ok_or_else(|| Error::Internal("buffer is not host-visible".into()))?;
        Ok(&bytes[..self.size_bytes() as usize])
    }

    /// The contents of a host-visible buffer (valid after the submit that wrote it finished).
    pub fn read(&self) -> Result<&[T]> {
        Ok(bytemuck::cast_slice(self.mapped_bytes()?))
    }

    /// Writes `data` at the start of a host-visible buffer.
    pub fn write(&mut self, data: &[T]) -> Result<()> {
        if data.len() > self.len {
            return Err(Error::Internal(format!(
                "write of {} elements into a buffer of {}",
                data.len(),
                self.len
            )));
        }
        let size = self.size_bytes() as usize;
        let a = self.allocation.as_mut().unwrap();
        let bytes = a
            .mapped_slice_mut()
            .ok_or_else(|| Error::Internal("buffer is not host-visible".into()))?;
        let src: &[u8] = bytemuck::cast_slice(data);
        bytes[..src.len()].copy_from_slice(src);
        debug_assert!(src.len() <= size);
        Ok(())
    }
}

impl<T: Pod> Bindable for Buffer<T> {
    fn bind(&self) -> Bind {
        Bind::Buffer(self.raw, self.size_bytes())
    }
}

impl<T: Pod> Drop for Buffer<T> {
    fn drop(&mut self) {
        // Skip the destroy while panicking, so a failing test reports its own error.
        if std::thread::panicking() {
            return;
        }
        // Freed now if no submit in flight uses it, else once the timeline passes the last
        // submit that did.
        self.ctx.retire(Retired::Buffer {
            raw: self.raw,
            view: self.texel_view,
            allocation: self.allocation.take(),
        });
    }
}

/// A uniform buffer of one `T` (per-frame constants beyond the 128 push-constant bytes),
/// host-visible: written by the host before the submit that reads it.
pub struct Uniform<T: Pod> {
    buffer: Buffer<T>,
}

impl<T: Pod> Uniform<T> {
    /// A uniform buffer holding `value`. `T` is `#[repr(C)]` with std140 layout.
    pub fn new(ctx: &Arc<Context>, name: &str, value: &T) -> Result<Self> {
        let mut buffer = Buffer::new_with_usage(
            ctx,
            name,
            1,
            Memory::Upload,
            vk::BufferUsageFlags::UNIFORM_BUFFER,
        )?;
        buffer.write(std::slice::from_ref(value))?;
        Ok(Uniform { buffer })
    }

    /// Replaces the constants (no submit reading them may be in flight).
    pub fn set(&mut self, value: &T) -> Result<()> {
        self.buffer.write(std::slice::from_ref(value))
    }

    /// The constants as last written.
    pub fn get(&self) -> Result<T> {
        Ok(self.buffer.read()?[0])
    }
}

impl<T: Pod> Bindable for Uniform<T> {
    fn bind(&self) -> Bind {
        Bind::Uniform(self.buffer.raw, self.buffer.size_bytes())
    }
}
