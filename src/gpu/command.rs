//! Command recording: dispatches with push descriptors and push constants, copies, fills, and
//! the barriers between them. Every command is separated from the one before it by a global
//! compute/transfer memory barrier: the stage order is fixed, so no graph is needed.

use ash::vk;
use bytemuck::Pod;

use super::profiler::Profiler;
use super::{Bind, Bindable, Binding, Buffer, Context, Image, Kernel};
use crate::error::{Error, Result};

const WORK: vk::PipelineStageFlags2 = vk::PipelineStageFlags2::from_raw(
    vk::PipelineStageFlags2::COMPUTE_SHADER.as_raw()
        | vk::PipelineStageFlags2::ALL_TRANSFER.as_raw(),
);
const WORK_ACCESS: vk::AccessFlags2 = vk::AccessFlags2::from_raw(
    vk::AccessFlags2::SHADER_STORAGE_READ.as_raw()
        | vk::AccessFlags2::SHADER_STORAGE_WRITE.as_raw()
        | vk::AccessFlags2::TRANSFER_READ.as_raw()
        | vk::AccessFlags2::TRANSFER_WRITE.as_raw(),
);

/// Records into one command buffer. Made by [`Context::submit`].
pub struct Recorder<'a> {
    ctx: &'a Context,
    cmd: vk::CommandBuffer,
    profiler: Option<&'a mut Profiler>,
    /// Whether a command was recorded since the last barrier.
    dirty: bool,
    error: Option<Error>,
}

impl<'a> Recorder<'a> {
    pub(crate) fn new(
        ctx: &'a Context,
        cmd: vk::CommandBuffer,
        profiler: Option<&'a mut Profiler>,
    ) -> Self {
        Recorder {
            ctx,
            cmd,
            profiler,
            dirty: false,
            error: None,
        }
    }

    pub(crate) fn finish(self) -> Result<Option<&'a mut Profiler>> {
        if let Some(e) = self.error {
            return Err(e);
        }
        if let Some(p) = &self.profiler {
            if let Some(open) = p.open_scope() {
                return Err(Error::Internal(format!(
                    "profiler scope {open} was not closed"
                )));
            }
        }
        Ok(self.profiler)
    }

    fn memory_barrier(
        &mut self,
        src: vk::PipelineStageFlags2,
        src_access: vk::AccessFlags2,
        dst: vk::PipelineStageFlags2,
        dst_access: vk::AccessFlags2,
    ) {
        let barrier = [vk::MemoryBarrier2::default()
            .src_stage_mask(src)
            .src_access_mask(src_access)
            .dst_stage_mask(dst)
            .dst_access_mask(dst_access)];
        let dep = vk::DependencyInfo::default().memory_barriers(&barrier);
        // SAFETY: recording into a command buffer in the recording state.
        unsafe { self.ctx.device.cmd_pipeline_barrier2(self.cmd, &dep) };
    }

    /// Orders this command buffer after everything submitted before it, and after host writes.
    pub(crate) fn barrier_from_previous(&mut self) {
        self.memory_barrier(
            vk::PipelineStageFlags2::ALL_COMMANDS,
            vk::AccessFlags2::MEMORY_WRITE,
            WORK,
            WORK_ACCESS,
        );
    }

    /// Makes every write of this command buffer visible to the host.
    pub(crate) fn barrier_to_host(&mut self) {
        self.memory_barrier(
            WORK,
            vk::AccessFlags2::SHADER_STORAGE_WRITE | vk::AccessFlags2::TRANSFER_WRITE,
            vk::PipelineStageFlags2::HOST,
            vk::AccessFlags2::HOST_READ,
        );
    }

    /// A barrier before the next command when a command was recorded since the last one.
    fn before_command(&mut self) {
        if self.dirty {
            self.memory_barrier(
                WORK,
                vk::AccessFlags2::SHADER_STORAGE_WRITE | vk::AccessFlags2::TRANSFER_WRITE,
                WORK,
                WORK_ACCESS,
            );
        }
        self.dirty = true;
    }

    /// Dispatches `kernel` over `groups` workgroups with `bind[i]` at binding i and `push` as
    /// its push constants.
    pub fn dispatch<P: Pod>(
        &mut self,
        kernel: &Kernel,
        bind: &[&dyn Bindable],
        push: &P,
        groups: [u32; 3],
    ) {
        if bind.len() != kernel.bindings.len()
            || std::mem::size_of::<P>() as u32 != kernel.push_size
        {
            self.error.get_or_insert(Error::Internal(format!(
                "dispatch of {}: {} bindings and {} push bytes given, {} and {} expected",
                kernel.name,
                bind.len(),
                std::mem::size_of::<P>(),
                kernel.bindings.len(),
                kernel.push_size
            )));
            return;
        }
        if groups.contains(&0) {
            return;
        }
        let binds: Vec<Bind> = bind.iter().map(|b| b.bind()).collect();
        let kinds_match = binds.iter().zip(&kernel.bindings).all(|(b, k)| {
            matches!(
                (b, k),
                (Bind::Buffer(..), Binding::Buffer)
                    | (Bind::Image(_), Binding::Image)
                    | (Bind::Texels(_), Binding::Texels)
            )
        });
        let views_made = binds
            .iter()
            .all(|b| !matches!(b, Bind::Texels(v) if *v == vk::BufferView::null()));
        if !kinds_match || !views_made {
            self.error.get_or_insert(Error::Internal(format!(
                "dispatch of {}: a binding of the wrong kind (buffer, image or texel buffer), or a buffer without its texel view",
                kernel.name
            )));
            return;
        }
        self.before_command();
        let buffer_infos: Vec<[vk::DescriptorBufferInfo; 1]> = binds
            .iter()
            .map(|b| match b {
                Bind::Buffer(buf, size) => [vk::DescriptorBufferInfo {
                    buffer: *buf,
                    offset: 0,
                    range: *size,
                }],
                _ => [vk::DescriptorBufferInfo::default()],
            })
            .collect();
        let image_infos: Vec<[vk::DescriptorImageInfo; 1]> = binds
            .iter()
            .map(|b| match b {
                Bind::Image(view) => [vk::DescriptorImageInfo {
                    sampler: vk::Sampler::null(),
                    image_view: *view,
                    image_layout: vk::ImageLayout::GENERAL,
                }],
                _ => [vk::DescriptorImageInfo::default()],
            })
            .collect();
        let texel_views: Vec<[vk::BufferView; 1]> = binds
            .iter()
            .map(|b| match b {
                Bind::Texels(view) => [*view],
                _ => [vk::BufferView::null()],
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = binds
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let w = vk::WriteDescriptorSet::default().dst_binding(i as u32);
                match b {
                    Bind::Image(_) => w
                        .descriptor_type(vk::DescriptorType::STORAGE_IMAGE)
                        .image_info(&image_infos[i]),
                    Bind::Buffer(..) => w
                        .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                        .buffer_info(&buffer_infos[i]),
                    Bind::Texels(_) => w
                        .descriptor_type(vk::DescriptorType::STORAGE_TEXEL_BUFFER)
                        .texel_buffer_view(&texel_views[i]),
                }
            })
            .collect();
        // SAFETY: the kernel's layout matches the writes (checked at creation and above).
        unsafe {
            let d = &self.ctx.device;
            d.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::COMPUTE, kernel.pipeline);
            self.ctx.push_descriptor.cmd_push_descriptor_set(
                self.cmd,
                vk::PipelineBindPoint::COMPUTE,
                kernel.layout,
                0,
                &writes,
            );
            if kernel.push_size > 0 {
                d.cmd_push_constants(
                    self.cmd,
                    kernel.layout,
                    vk::ShaderStageFlags::COMPUTE,
                    0,
                    bytemuck::bytes_of(push),
                );
            }
            d.cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]);
        }
    }

    /// Copies all of `src` into the start of `dst` (`dst` at least as long).
    pub fn copy<T: Pod>(&mut self, src: &Buffer<T>, dst: &Buffer<T>) {
        let size = src.size_bytes().min(dst.size_bytes());
        self.before_command();
        let region = [vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size,
        }];
        // SAFETY: both buffers have TRANSFER usage and are large enough.
        unsafe {
            self.ctx
                .device
                .cmd_copy_buffer(self.cmd, src.raw(), dst.raw(), &region)
        };
    }

    /// Fills `dst` with the 32-bit pattern `value`.
    pub fn fill<T: Pod>(&mut self, dst: &Buffer<T>, value: u32) {
        self.fill_range(dst, 0..dst.len(), value);
    }

    /// Fills elements `range` of `dst` with the 32-bit pattern `value` (`T` a multiple of 4 bytes).
    pub fn fill_range<T: Pod>(
        &mut self,
        dst: &Buffer<T>,
        range: std::ops::Range<usize>,
        value: u32,
    ) {
        let size = std::mem::size_of::<T>() as u64;
        self.before_command();
        // SAFETY: the range lies inside the buffer; offsets and sizes are multiples of 4.
        unsafe {
            self.ctx.device.cmd_fill_buffer(
                self.cmd,
                dst.raw(),
                range.start as u64 * size,
                (range.end - range.start) as u64 * size,
                value,
            )
        };
    }

    fn image_layout(&mut self, image: &Image, old: vk::ImageLayout, new: vk::ImageLayout) {
        let range = vk::ImageSubresourceRange::default()
            .aspect_mask(vk::ImageAspectFlags::COLOR)
            .level_count(1)
            .layer_count(1);
        let src = if old == vk::ImageLayout::UNDEFINED {
            vk::PipelineStageFlags2::NONE
        } else {
            WORK
        };
        let src_access = if old == vk::ImageLayout::UNDEFINED {
            vk::AccessFlags2::NONE
        } else {
            WORK_ACCESS
        };
        let barrier = [vk::ImageMemoryBarrier2::default()
            .src_stage_mask(src)
            .src_access_mask(src_access)
            .dst_stage_mask(WORK)
            .dst_access_mask(WORK_ACCESS)
            .old_layout(old)
            .new_layout(new)
            .image(image.raw())
            .subresource_range(range)];
        let dep = vk::DependencyInfo::default().image_memory_barriers(&barrier);
        // SAFETY: recording state; the image is in `old`.
        unsafe { self.ctx.device.cmd_pipeline_barrier2(self.cmd, &dep) };
    }

    /// Moves `image` from UNDEFINED to GENERAL (once, at creation).
    pub(crate) fn image_to_general(&mut self, image: &Image) {
        self.image_layout(image, vk::ImageLayout::UNDEFINED, vk::ImageLayout::GENERAL);
    }

    /// Copies a storage image into a tightly packed buffer (through TRANSFER_SRC_OPTIMAL and
    /// back to GENERAL).
    pub fn copy_image_to_buffer<T: Pod>(&mut self, image: &Image, dst: &Buffer<T>) {
        self.before_command();
        self.image_layout(
            image,
            vk::ImageLayout::GENERAL,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        );
        let region = [vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(vk::ImageAspectFlags::COLOR)
                    .layer_count(1),
            )
            .image_extent(vk::Extent3D {
                width: image.width,
                height: image.height,
                depth: 1,
            })];
        // SAFETY: the image is in TRANSFER_SRC_OPTIMAL and has TRANSFER_SRC usage.
        unsafe {
            self.ctx.device.cmd_copy_image_to_buffer(
                self.cmd,
                image.raw(),
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                dst.raw(),
                &region,
            )
        };
        self.image_layout(
            image,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            vk::ImageLayout::GENERAL,
        );
    }

    /// Opens the profiler scope `name` (a stage name): its GPU time is measured by timestamps.
    pub fn begin_scope(&mut self, name: &'static str) {
        if let Some(p) = self.profiler.as_deref_mut() {
            if let Err(e) = p.begin(&self.ctx.device, self.cmd, name) {
                self.error.get_or_insert(e);
            }
        }
    }

    /// Closes the open profiler scope.
    pub fn end_scope(&mut self) {
        if let Some(p) = self.profiler.as_deref_mut() {
            if let Err(e) = p.end(&self.ctx.device, self.cmd) {
                self.error.get_or_insert(e);
            }
        }
    }

    /// Runs `body` inside the profiler scope `name`.
    pub fn scope<R>(&mut self, name: &'static str, body: impl FnOnce(&mut Self) -> R) -> R {
        self.begin_scope(name);
        let r = body(self);
        self.end_scope();
        r
    }
}
