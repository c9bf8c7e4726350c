//! Storage images that free themselves. They stay in the GENERAL layout for their whole life.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::{Bind, Bindable, Context};
use crate::error::{Error, Result, VkContext};

/// A 2D storage image in the GENERAL layout, with its view.
pub struct Image {
    ctx: Arc<Context>,
    raw: vk::Image,
    view: vk::ImageView,
    allocation: Option<Allocation>,
    pub width: u32,
    pub height: u32,
    pub format: vk::Format,
}

impl Image {
    /// Creates a `width` x `height` storage image of `format` and moves it to GENERAL.
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        width: u32,
        height: u32,
        format: vk::Format,
    ) -> Result<Self> {
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(format)
            .extent(vk::Extent3D {
                width,
                height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(
                vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::TRANSFER_SRC
                    | vk::ImageUsageFlags::TRANSFER_DST,
            )
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: valid device and create info.
        let raw = unsafe { ctx.device.create_image(&info, None) }
            .vk(&format!("vkCreateImage({name})"))?;
        // SAFETY: raw is valid.
        let requirements = unsafe { ctx.device.get_image_memory_requirements(raw) };
        let allocation = ctx
            .allocator
            .lock()
            .map_err(|_| Error::Internal("allocator lock poisoned".into()))?
            .allocate(&AllocationCreateDesc {
                name,
                requirements,
                location: MemoryLocation::GpuOnly,
                linear: false,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .map_err(|e| Error::Internal(format!("cannot allocate image {name}: {e}")))?;
        // SAFETY: memory from the allocator for this image.
        unsafe {
            ctx.device
                .bind_image_memory(raw, allocation.memory(), allocation.offset())
        }
        .vk("vkBindImageMemory")?;
        let range = vk::ImageSubresourceRange::default()
            .aspect_mask(vk::ImageAspectFlags::COLOR)
            .level_count(1)
            .layer_count(1);
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(vk::ImageViewType::TYPE_2D)
            .format(format)
            .subresource_range(range);
        // SAFETY: valid image.
        let view =
            unsafe { ctx.device.create_image_view(&view_info, None) }.vk("vkCreateImageView")?;
        let image = Image {
            ctx: ctx.clone(),
            raw,
            view,
            allocation: Some(allocation),
            width,
            height,
            format,
        };
        ctx.submit(None, |rec| {
            rec.image_to_general(&image);
            Ok(())
        })?;
        Ok(image)
    }

    /// The raw handle.
    pub fn raw(&self) -> vk::Image {
        self.raw
    }
}

impl Bindable for Image {
    fn bind(&self) -> Bind {
        Bind::Image(self.view)
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        // SAFETY: every submit waits, so the image is idle.
        unsafe {
            self.ctx.device.destroy_image_view(self.view, None);
            self.ctx.device.destroy_image(self.raw, None);
        }
        if let Some(a) = self.allocation.take() {
            if let Ok(mut alloc) = self.ctx.allocator.lock() {
                let _ = alloc.free(a);
            }
        }
    }
}
