//! Images that free themselves: 2D, layered (2D arrays) and cube images, for storage and/or
//! sampling, with their views; samplers. An image rests in one layout between submits
//! (GENERAL when it is a storage image, SHADER_READ_ONLY_OPTIMAL when only sampled); within a
//! command buffer the recorder tracks its layout and moves it as each command needs.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::command::ImageInfo;
use super::context::Retired;
use super::{Bind, Bindable, Context};
use crate::error::{Error, Result, VkContext};

/// The shape of an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageKind {
    /// One 2D layer (`image2D`, `sampler2D`).
    Flat,
    /// A 2D array of this many layers (`image2DArray`, `sampler2DArray`).
    Layered(u32),
    /// Six square faces (`imageCube`, `samplerCube`), +x -x +y -y +z -z.
    Cube,
}

/// What an image is made for.
#[derive(Clone, Copy, Debug)]
pub struct ImageDesc {
    pub width: u32,
    pub height: u32,
    pub format: vk::Format,
    pub kind: ImageKind,
    /// Bound as a storage image (read and written by kernels); it rests in GENERAL.
    pub storage: bool,
    /// Sampled through a [`Sampler`]; without `storage` it rests in SHADER_READ_ONLY_OPTIMAL.
    pub sampled: bool,
}

/// An image with its view (2D, 2D array or cube, by its kind).
pub struct Image {
    ctx: Arc<Context>,
    raw: vk::Image,
    view: vk::ImageView,
    allocation: Option<Allocation>,
    pub width: u32,
    pub height: u32,
    pub format: vk::Format,
    pub kind: ImageKind,
    /// Array layers (1, the layered count, or 6).
    pub layers: u32,
    storage: bool,
    rest: vk::ImageLayout,
}

impl Image {
    /// Creates a `width` x `height` 2D storage image of `format` (resting in GENERAL).
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        width: u32,
        height: u32,
        format: vk::Format,
    ) -> Result<Self> {
        Self::with(
            ctx,
            name,
            &ImageDesc {
                width,
                height,
                format,
                kind: ImageKind::Flat,
                storage: true,
                sampled: false,
            },
        )
    }

    /// Creates the image `desc` describes and moves it to its resting layout. `name` is its
    /// debug name (validation messages name it) and appears in errors.
    pub fn with(ctx: &Arc<Context>, name: &str, desc: &ImageDesc) -> Result<Self> {
        let layers = match desc.kind {
            ImageKind::Flat => 1,
            ImageKind::Layered(n) => n,
            ImageKind::Cube => 6,
        };
        if desc.width == 0 || desc.height == 0 || layers == 0 || !(desc.storage || desc.sampled) {
            return Err(Error::Internal(format!(
                "image {name}: {}x{} with {layers} layers, storage {} sampled {} (each at least 1, and one use)",
                desc.width, desc.height, desc.storage, desc.sampled
            )));
        }
        if desc.kind == ImageKind::Cube && desc.width != desc.height {
            return Err(Error::Internal(format!(
                "image {name}: a cube's faces are square, not {}x{}",
                desc.width, desc.height
            )));
        }
        let mut usage = vk::ImageUsageFlags::TRANSFER_SRC | vk::ImageUsageFlags::TRANSFER_DST;
        if desc.storage {
            usage |= vk::ImageUsageFlags::STORAGE;
        }
        if desc.sampled {
            usage |= vk::ImageUsageFlags::SAMPLED;
        }
        let flags = if desc.kind == ImageKind::Cube {
            vk::ImageCreateFlags::CUBE_COMPATIBLE
        } else {
            vk::ImageCreateFlags::empty()
        };
        let info = vk::ImageCreateInfo::default()
            .flags(flags)
            .image_type(vk::ImageType::TYPE_2D)
            .format(desc.format)
            .extent(vk::Extent3D {
                width: desc.width,
                height: desc.height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(layers)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(usage)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: valid device and create info.
        let raw = unsafe { ctx.device.create_image(&info, None) }
            .vk(&format!("vkCreateImage({name})"))?;
        ctx.set_name(raw, name);
        // From here on `image` owns what is made: its Drop frees it on every error path.
        let mut image = Image {
            ctx: ctx.clone(),
            raw,
            view: vk::ImageView::null(),
            allocation: None,
            width: desc.width,
            height: desc.height,
            format: desc.format,
            kind: desc.kind,
            layers,
            storage: desc.storage,
            rest: if desc.storage {
                vk::ImageLayout::GENERAL
            } else {
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL
            },
        };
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
        // SAFETY: the memory stays allocated while the image holds the allocation.
        let (memory, offset) = (unsafe { allocation.memory() }, allocation.offset());
        image.allocation = Some(allocation);
        // SAFETY: memory from the allocator for this image.
        unsafe { ctx.device.bind_image_memory(raw, memory, offset) }
            .vk(&format!("vkBindImageMemory({name})"))?;
        let range = vk::ImageSubresourceRange::default()
            .aspect_mask(vk::ImageAspectFlags::COLOR)
            .level_count(1)
            .layer_count(layers);
        let view_type = match desc.kind {
            ImageKind::Flat => vk::ImageViewType::TYPE_2D,
            ImageKind::Layered(_) => vk::ImageViewType::TYPE_2D_ARRAY,
            ImageKind::Cube => vk::ImageViewType::CUBE,
        };
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(view_type)
            .format(desc.format)
            .subresource_range(range);
        // SAFETY: valid image.
        image.view = unsafe { ctx.device.create_image_view(&view_info, None) }
            .vk(&format!("vkCreateImageView({name})"))?;
        ctx.set_name(image.view, name);
        ctx.submit(None, |rec| {
            rec.image_init(&image);
            Ok(())
        })?;
        Ok(image)
    }

    /// The raw handle.
    pub fn raw(&self) -> vk::Image {
        self.raw
    }

    /// The layout the image rests in between submits.
    pub fn rest_layout(&self) -> vk::ImageLayout {
        self.rest
    }

    pub(crate) fn info(&self) -> ImageInfo {
        ImageInfo {
            raw: self.raw,
            layers: self.layers,
            levels: 1,
            rest: self.rest,
        }
    }

    pub(crate) fn extent(&self) -> vk::Extent3D {
        vk::Extent3D {
            width: self.width,
            height: self.height,
            depth: 1,
        }
    }

    /// The image sampled through `sampler`, for a [`super::Binding::Sampled`] slot.
    pub fn sampled<'a>(&'a self, sampler: &'a Sampler) -> SampledImage<'a> {
        SampledImage {
            image: self,
            sampler,
        }
    }
}

impl Bindable for Image {
    fn bind(&self) -> Bind {
        // A sampled-only image has no storage binding: a null view, which a dispatch refuses.
        let view = if self.storage {
            self.view
        } else {
            vk::ImageView::null()
        };
        Bind::Image(view, self.info())
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        // Freed now if no submit in flight uses it, else once the timeline passes the last
        // submit that did.
        self.ctx.retire(Retired::Image {
            raw: self.raw,
            view: self.view,
            allocation: self.allocation.take(),
        });
    }
}

/// How a sampler filters and addresses.
#[derive(Clone, Copy, Debug)]
pub struct SamplerDesc {
    pub filter: vk::Filter,
    pub address: vk::SamplerAddressMode,
}

/// A sampler that frees itself.
pub struct Sampler {
    ctx: Arc<Context>,
    raw: vk::Sampler,
}

impl Sampler {
    /// Creates a sampler (no mipmaps; normalized coordinates).
    pub fn new(ctx: &Arc<Context>, name: &str, desc: &SamplerDesc) -> Result<Self> {
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(desc.filter)
            .min_filter(desc.filter)
            .mipmap_mode(vk::SamplerMipmapMode::NEAREST)
            .address_mode_u(desc.address)
            .address_mode_v(desc.address)
            .address_mode_w(desc.address)
            .max_lod(0.0);
        // SAFETY: valid device and create info.
        let raw = unsafe { ctx.device.create_sampler(&info, None) }
            .vk(&format!("vkCreateSampler({name})"))?;
        ctx.set_name(raw, name);
        Ok(Sampler {
            ctx: ctx.clone(),
            raw,
        })
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        if std::thread::panicking() {
            return;
        }
        // SAFETY: the submits that used the sampler completed.
        unsafe { self.ctx.device.destroy_sampler(self.raw, None) };
    }
}

/// An image with a sampler ([`Image::sampled`]).
pub struct SampledImage<'a> {
    image: &'a Image,
    sampler: &'a Sampler,
}

impl Bindable for SampledImage<'_> {
    fn bind(&self) -> Bind {
        Bind::Sampled(self.image.view, self.sampler.raw, self.image.info())
    }
}
