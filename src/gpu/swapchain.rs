//! The swapchain of a window's surface: FIFO, `B8G8R8A8_UNORM` (the sRGB bytes go in as they
//! are: the display decodes them), images that are transfer destinations.
//!
//! Presenting one image: its RGBA8 sRGB bytes (a device [`Buffer<u32>`], r in the low byte,
//! or host words copied into an upload buffer) are copied into a staging image
//! (`R8G8B8A8_UNORM`, resting in GENERAL), which is blitted onto the acquired swapchain image:
//! the blit swaps the channels into the swapchain's order and scales to the window
//! ([`Fit`]). Layouts change by image barriers: the swapchain image goes UNDEFINED ->
//! TRANSFER_DST_OPTIMAL (after the acquire semaphore, waited at the transfer stages) ->
//! PRESENT_SRC_KHR; the staging image goes from its resting GENERAL to TRANSFER_DST_OPTIMAL
//! (for the copy), TRANSFER_SRC_OPTIMAL (for the blit) and back. Each frame in flight has its acquire semaphore and its fence; each
//! swapchain image has the semaphore its present waits on (signalled by the submit that
//! wrote it), since a present's semaphore is known to be free only when its image comes
//! back.
//!
//! Processing never waits on the display: an image is acquired with the timeout the caller
//! gives (zero while frames are processed), and none free in time means the frame is not
//! shown ([`Shown::NoImage`]). An out-of-date or suboptimal swapchain, or a window of another
//! size, is recreated (after the queue is idle) before the next present.

use std::sync::Arc;
use std::time::Duration;

use ash::vk;

use super::context::RawSubmit;
use super::{Buffer, Context, Image, ImageDesc, ImageKind, Memory};
use crate::error::{Error, Result, VkContext};

/// Frames in flight: each has its acquire semaphore and fence.
const FRAMES_IN_FLIGHT: usize = 2;

/// The staging image's format: the bytes as the buffer holds them (r in the low byte).
const STAGING_FORMAT: vk::Format = vk::Format::R8G8B8A8_UNORM;

/// How an image is placed in a window of another size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fit {
    /// Scaled to fit, its aspect kept, centred; the rest black.
    Scale,
    /// Pixel for pixel, centred (cropped where the window is smaller); the rest black. For
    /// layouts whose pixels map to the panel's (interleaved).
    OneToOne,
}

/// A rectangle: x, y, width, height in pixels.
pub type Rect = (i32, i32, u32, u32);

/// Where an image of `src` size goes in a window of `dst` size: (the part of the image
/// shown, where it goes). An empty destination (a zero-size window) gives zero sizes.
pub fn placement(src: (u32, u32), dst: (u32, u32), fit: Fit) -> (Rect, Rect) {
    let (w, h) = src;
    let (ww, wh) = dst;
    if w == 0 || h == 0 || ww == 0 || wh == 0 {
        return ((0, 0, 0, 0), (0, 0, 0, 0));
    }
    match fit {
        Fit::Scale => {
            let s = (ww as f64 / w as f64).min(wh as f64 / h as f64);
            let dw = ((w as f64 * s).round() as u32).clamp(1, ww);
            let dh = ((h as f64 * s).round() as u32).clamp(1, wh);
            (
                (0, 0, w, h),
                (((ww - dw) / 2) as i32, ((wh - dh) / 2) as i32, dw, dh),
            )
        }
        Fit::OneToOne => {
            let axis = |n: u32, m: u32| {
                if m >= n {
                    (0, ((m - n) / 2) as i32, n)
                } else {
                    (((n - m) / 2) as i32, 0, m)
                }
            };
            let (sx, dx, cw) = axis(w, ww);
            let (sy, dy, ch) = axis(h, wh);
            ((sx, sy, cw, ch), (dx, dy, cw, ch))
        }
    }
}

/// The blit's filter: nearest where every destination pixel maps to exactly one source
/// pixel (the same size, or a whole multiple), else linear (in the sRGB bytes).
fn filter_for(src: Rect, dst: Rect) -> vk::Filter {
    let whole = |s: u32, d: u32| d >= s && d % s == 0;
    if whole(src.2, dst.2) && whole(src.3, dst.3) && dst.2 / src.2 == dst.3 / src.3 {
        vk::Filter::NEAREST
    } else {
        vk::Filter::LINEAR
    }
}

/// What a present did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shown {
    /// The image was presented.
    Presented,
    /// No swapchain image was free within the timeout: the image was not shown.
    NoImage,
    /// The window has no area (minimised): nothing was presented.
    Hidden,
}

/// The image bytes to present: RGBA8 sRGB, r in the low byte, row-major, tightly packed.
pub enum Pixels<'a> {
    /// On the device (written by kernels; copied from on the queue, after them).
    Device(&'a Buffer<u32>),
    /// On the host (copied into an upload buffer of the frame in flight).
    Host(&'a [u32]),
    /// The image presented last, again (after a resize or an expose).
    Again,
}

struct FrameSync {
    /// Signalled when the acquired image is free to write.
    acquired: vk::Semaphore,
    /// Signalled when the frame's submit ends.
    fence: vk::Fence,
    /// The frame's upload buffer (host pixels).
    upload: Option<Buffer<u32>>,
}

/// A swapchain on the context's surface.
pub struct Swapchain {
    ctx: Arc<Context>,
    raw: vk::SwapchainKHR,
    format: vk::Format,
    extent: vk::Extent2D,
    images: Vec<vk::Image>,
    /// Per swapchain image: signalled by the submit that wrote it, waited by its present.
    rendered: Vec<vk::Semaphore>,
    frames: Vec<FrameSync>,
    next: usize,
    /// The last image's bytes, and its size and fit.
    staging: Option<Image>,
    last: Option<(u32, u32, Fit)>,
    /// Recreate before the next present.
    stale: bool,
    /// The window size the swapchain was made for.
    built_for: (u32, u32),
    /// A submit failed (the device is lost): every later present fails.
    failed: bool,
    /// Swapchains made after the first.
    recreated: u32,
}

fn surface_of(ctx: &Context) -> Result<&super::context::Surface> {
    ctx.surface.as_ref().ok_or_else(|| {
        Error::Internal("a swapchain needs a context made with a window's surface".into())
    })
}

impl Swapchain {
    /// Creates the swapchain for a window whose drawable area is `window` pixels (used where
    /// the surface leaves the extent to the application, as on Wayland).
    pub fn new(ctx: &Arc<Context>, window: (u32, u32)) -> Result<Swapchain> {
        let surface = surface_of(ctx)?;
        // SAFETY: valid physical device and surface.
        let formats = unsafe {
            surface
                .loader
                .get_physical_device_surface_formats(ctx.physical, surface.raw)
        }
        .vk("vkGetPhysicalDeviceSurfaceFormatsKHR")?;
        let format = [vk::Format::B8G8R8A8_UNORM, vk::Format::R8G8B8A8_UNORM]
            .into_iter()
            .find(|f| {
                formats
                    .iter()
                    .any(|s| s.format == *f && s.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR)
            })
            .ok_or_else(|| {
                Error::NoDevice(format!(
                    "the window's surface offers no B8G8R8A8_UNORM (or R8G8B8A8_UNORM) with the sRGB colour space, only {:?}",
                    formats.iter().map(|f| f.format).collect::<Vec<_>>()
                ))
            })?;
        let features = |f: vk::Format| {
            // SAFETY: valid physical device.
            unsafe {
                ctx.instance
                    .get_physical_device_format_properties(ctx.physical, f)
            }
            .optimal_tiling_features
        };
        let need = [
            (format, vk::FormatFeatureFlags::BLIT_DST),
            (
                STAGING_FORMAT,
                vk::FormatFeatureFlags::BLIT_SRC
                    | vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR
                    | vk::FormatFeatureFlags::STORAGE_IMAGE,
            ),
        ];
        for (f, want) in need {
            if !features(f).contains(want) {
                return Err(Error::NoDevice(format!(
                    "{}: {f:?} images lack {want:?}, which presenting needs",
                    ctx.info.name
                )));
            }
        }
        let mut chain = Swapchain {
            ctx: ctx.clone(),
            raw: vk::SwapchainKHR::null(),
            format,
            extent: vk::Extent2D::default(),
            images: Vec::new(),
            rendered: Vec::new(),
            frames: Vec::new(),
            next: 0,
            staging: None,
            last: None,
            stale: false,
            built_for: (0, 0),
            failed: false,
            recreated: 0,
        };
        for _ in 0..FRAMES_IN_FLIGHT {
            // SAFETY: valid device; what is made is destroyed by the chain's Drop.
            unsafe {
                let acquired = ctx
                    .device
                    .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
                    .vk("vkCreateSemaphore(acquire)")?;
                let fence = ctx.device.create_fence(
                    &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                    None,
                );
                let fence = match fence {
                    Ok(f) => f,
                    Err(e) => {
                        ctx.device.destroy_semaphore(acquired, None);
                        return Err(e).vk("vkCreateFence");
                    }
                };
                chain.frames.push(FrameSync {
                    acquired,
                    fence,
                    upload: None,
                });
            }
        }
        chain.build(window)?;
        Ok(chain)
    }

    /// The swapchain's size in pixels.
    pub fn extent(&self) -> (u32, u32) {
        (self.extent.width, self.extent.height)
    }

    /// The swapchain images' format.
    pub fn format(&self) -> vk::Format {
        self.format
    }

    /// Swapchains made after the first (resizes, out-of-date).
    pub fn recreated(&self) -> u32 {
        self.recreated
    }

    /// Asks for a new swapchain before the next present (the window was resized).
    pub fn invalidate(&mut self) {
        self.stale = true;
    }

    /// (Re)creates the swapchain for the surface's current size (`window` where the surface
    /// leaves it to us). With a zero size (minimised), keeps the old one and stays stale.
    fn build(&mut self, window: (u32, u32)) -> Result<bool> {
        let ctx = self.ctx.clone();
        let surface = surface_of(&ctx)?;
        // SAFETY: valid physical device and surface.
        let caps = unsafe {
            surface
                .loader
                .get_physical_device_surface_capabilities(ctx.physical, surface.raw)
        }
        .vk("vkGetPhysicalDeviceSurfaceCapabilitiesKHR")?;
        let extent = if caps.current_extent.width != u32::MAX {
            caps.current_extent
        } else {
            vk::Extent2D {
                width: window.0.clamp(
                    caps.min_image_extent.width,
                    caps.max_image_extent.width.max(1),
                ),
                height: window.1.clamp(
                    caps.min_image_extent.height,
                    caps.max_image_extent.height.max(1),
                ),
            }
        };
        if extent.width == 0 || extent.height == 0 {
            self.stale = true;
            return Ok(false);
        }
        if !caps
            .supported_usage_flags
            .contains(vk::ImageUsageFlags::TRANSFER_DST)
        {
            return Err(Error::NoDevice(format!(
                "{}: the window's swapchain images cannot be transfer destinations (usage {:?})",
                ctx.info.name, caps.supported_usage_flags
            )));
        }
        let mut count = (caps.min_image_count + 1).max(3);
        if caps.max_image_count > 0 {
            count = count.min(caps.max_image_count);
        }
        let alpha = [
            vk::CompositeAlphaFlagsKHR::OPAQUE,
            vk::CompositeAlphaFlagsKHR::INHERIT,
            vk::CompositeAlphaFlagsKHR::PRE_MULTIPLIED,
            vk::CompositeAlphaFlagsKHR::POST_MULTIPLIED,
        ]
        .into_iter()
        .find(|a| caps.supported_composite_alpha.contains(*a))
        .unwrap_or(vk::CompositeAlphaFlagsKHR::OPAQUE);
        let fns = ctx
            .swapchain_fns
            .as_ref()
            .ok_or_else(|| Error::Internal("no VK_KHR_swapchain on the device".into()))?;
        // Nothing may use the old swapchain's images or semaphores any more.
        if self.raw != vk::SwapchainKHR::null() {
            ctx.queue_idle()?;
        }
        let info = vk::SwapchainCreateInfoKHR::default()
            .surface(surface.raw)
            .min_image_count(count)
            .image_format(self.format)
            .image_color_space(vk::ColorSpaceKHR::SRGB_NONLINEAR)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(vk::ImageUsageFlags::TRANSFER_DST)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(alpha)
            .present_mode(vk::PresentModeKHR::FIFO)
            .clipped(true)
            .old_swapchain(self.raw);
        // SAFETY: valid surface; the old swapchain is idle.
        let raw = unsafe { fns.create_swapchain(&info, None) }.vk("vkCreateSwapchainKHR")?;
        let old = std::mem::replace(&mut self.raw, raw);
        let old_semaphores = std::mem::take(&mut self.rendered);
        // SAFETY: the old swapchain and its semaphores are idle (the queue is).
        unsafe {
            for s in old_semaphores {
                ctx.device.destroy_semaphore(s, None);
            }
            if old != vk::SwapchainKHR::null() {
                fns.destroy_swapchain(old, None);
                self.recreated += 1;
            }
        }
        // SAFETY: valid swapchain.
        self.images = unsafe { fns.get_swapchain_images(raw) }.vk("vkGetSwapchainImagesKHR")?;
        for _ in 0..self.images.len() {
            // SAFETY: valid device; destroyed on the next recreation or in Drop.
            let s = unsafe {
                ctx.device
                    .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
            }
            .vk("vkCreateSemaphore(present)")?;
            self.rendered.push(s);
        }
        for (i, &image) in self.images.iter().enumerate() {
            ctx.set_name(image, &format!("swapchain.image{i}"));
        }
        self.extent = extent;
        self.built_for = window;
        self.stale = false;
        log::info!(
            "swapchain: {}x{} {:?} FIFO, {} images",
            extent.width,
            extent.height,
            self.format,
            self.images.len()
        );
        Ok(true)
    }

    /// Presents `pixels` (`width` x `height`), placed by `fit` in a window of `window`
    /// pixels, waiting at most `timeout` for a free swapchain image. `Pixels::Again` shows
    /// the last image again (nothing when there was none).
    pub fn present(
        &mut self,
        pixels: Pixels,
        width: u32,
        height: u32,
        fit: Fit,
        window: (u32, u32),
        timeout: Duration,
    ) -> Result<Shown> {
        if !matches!(pixels, Pixels::Again) {
            if width == 0 || height == 0 {
                return Err(Error::Internal(format!(
                    "present: a {width}x{height} image"
                )));
            }
            let n = (width * height) as usize;
            let have = match &pixels {
                Pixels::Device(b) => b.len(),
                Pixels::Host(h) => h.len(),
                Pixels::Again => n,
            };
            if have < n {
                return Err(Error::Internal(format!(
                    "present: {have} pixels for a {width}x{height} image"
                )));
            }
        }
        let (width, height, fit) = match (&pixels, self.last) {
            (Pixels::Again, Some((w, h, _))) => (w, h, fit),
            (Pixels::Again, None) => return Ok(Shown::Hidden),
            _ => (width, height, fit),
        };
        if self.failed {
            return Err(Error::Internal(
                "present: an earlier present's submit failed".into(),
            ));
        }
        if window.0 == 0 || window.1 == 0 {
            return Ok(Shown::Hidden);
        }
        if (self.stale || window != self.built_for) && !self.build(window)? {
            return Ok(Shown::Hidden);
        }
        let ctx = self.ctx.clone();
        let slot = self.next;
        let frame_fence = self.frames[slot].fence;
        // SAFETY: valid fence. It waits for GPU work submitted before (the frame two back).
        unsafe { ctx.device.wait_for_fences(&[frame_fence], true, u64::MAX) }
            .vk("vkWaitForFences")?;
        let index = match self.acquire(slot, timeout)? {
            Some(i) => i,
            None if self.stale => {
                // Out of date: one more try on a new swapchain.
                if !self.build(window)? {
                    return Ok(Shown::Hidden);
                }
                match self.acquire(slot, timeout)? {
                    Some(i) => i,
                    None => return Ok(Shown::NoImage),
                }
            }
            None => return Ok(Shown::NoImage),
        };
        // The staging image, for this size.
        if !matches!(pixels, Pixels::Again)
            && self
                .staging
                .as_ref()
                .is_none_or(|s| (s.width, s.height) != (width, height))
        {
            self.staging = Some(Image::with(
                &ctx,
                "present.staging",
                &ImageDesc {
                    width,
                    height,
                    format: STAGING_FORMAT,
                    kind: ImageKind::Flat,
                    storage: true,
                    sampled: false,
                },
            )?);
        }
        let source: Option<vk::Buffer> = match pixels {
            Pixels::Device(b) => Some(b.raw()),
            Pixels::Host(words) => {
                let n = (width * height) as usize;
                let upload = &mut self.frames[slot].upload;
                if upload.as_ref().is_none_or(|u| u.len() != n) {
                    *upload = Some(Buffer::new(&ctx, "present.upload", n, Memory::Upload)?);
                }
                let up = upload.as_mut().expect("made above");
                // The frame's fence has passed: its last copy from this buffer is done.
                up.write(&words[..n])?;
                Some(up.raw())
            }
            Pixels::Again => None,
        };
        let staging = self.staging.as_ref().expect("made above");
        self.last = Some((width, height, fit));
        let image = self.images[index as usize];
        let (src, dst) = placement((width, height), self.extent(), fit);
        let covers = dst == (0, 0, self.extent.width, self.extent.height);
        let filter = filter_for(src, dst);
        let rendered = self.rendered[index as usize];
        let acquired = self.frames[slot].acquired;
        // SAFETY: valid fence, not in use (waited above).
        unsafe { ctx.device.reset_fences(&[frame_fence]) }.vk("vkResetFences")?;
        use vk::Handle;
        let mut used = vec![staging.raw().as_raw()];
        used.extend(source.map(|b| b.as_raw()));
        let staging_raw = staging.raw();
        let wait_stage = vk::PipelineStageFlags2::ALL_TRANSFER;
        let submitted = ctx.submit_raw(
            &RawSubmit {
                wait: &[(acquired, wait_stage)],
                signal: &[rendered],
                fence: frame_fence,
                used: &used,
            },
            |d, cmd| {
                record_present(
                    d,
                    cmd,
                    &Blit {
                        source,
                        staging: staging_raw,
                        width,
                        height,
                        target: image,
                        covers,
                        src,
                        dst,
                        filter,
                    },
                );
                Ok(())
            },
        );
        if let Err(e) = submitted {
            // The fence stays unsignalled and the acquired image is lost: no more presents.
            self.failed = true;
            return Err(e);
        }
        self.next = (slot + 1) % FRAMES_IN_FLIGHT;
        let waits = [rendered];
        let chains = [self.raw];
        let indices = [index];
        let info = vk::PresentInfoKHR::default()
            .wait_semaphores(&waits)
            .swapchains(&chains)
            .image_indices(&indices);
        match ctx.queue_present(&info) {
            Ok(false) => {}
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => self.stale = true,
            Err(e) => return Err(e).vk("vkQueuePresentKHR"),
        }
        Ok(Shown::Presented)
    }

    /// Acquires an image with frame `slot`'s semaphore: `None` when none is free within
    /// `timeout`, or when the swapchain is out of date (then it is marked stale).
    fn acquire(&mut self, slot: usize, timeout: Duration) -> Result<Option<u32>> {
        let fns = self
            .ctx
            .swapchain_fns
            .as_ref()
            .ok_or_else(|| Error::Internal("no VK_KHR_swapchain on the device".into()))?;
        let ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
        // SAFETY: valid swapchain; the semaphore is unsignalled (its last wait was submitted
        // and the frame's fence passed, or the acquire that would signal it failed).
        let r = unsafe {
            fns.acquire_next_image(self.raw, ns, self.frames[slot].acquired, vk::Fence::null())
        };
        match r {
            Ok((index, suboptimal)) => {
                if suboptimal {
                    self.stale = true;
                }
                Ok(Some(index))
            }
            Err(vk::Result::NOT_READY) | Err(vk::Result::TIMEOUT) => Ok(None),
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                self.stale = true;
                Ok(None)
            }
            Err(e) => Err(e).vk("vkAcquireNextImageKHR"),
        }
    }
}

/// What one present's commands do.
struct Blit {
    /// The buffer to copy into the staging image first (none: the staging image holds it).
    source: Option<vk::Buffer>,
    staging: vk::Image,
    width: u32,
    height: u32,
    target: vk::Image,
    /// Whether the blit covers the whole target (else it is cleared to black first).
    covers: bool,
    src: Rect,
    dst: Rect,
    filter: vk::Filter,
}

fn colour_range() -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange::default()
        .aspect_mask(vk::ImageAspectFlags::COLOR)
        .level_count(1)
        .layer_count(1)
}

fn colour_layers() -> vk::ImageSubresourceLayers {
    vk::ImageSubresourceLayers::default()
        .aspect_mask(vk::ImageAspectFlags::COLOR)
        .layer_count(1)
}

/// An image barrier on the whole colour range.
fn image_barrier(
    image: vk::Image,
    (src_stage, src_access): (vk::PipelineStageFlags2, vk::AccessFlags2),
    (dst_stage, dst_access): (vk::PipelineStageFlags2, vk::AccessFlags2),
    (old, new): (vk::ImageLayout, vk::ImageLayout),
) -> vk::ImageMemoryBarrier2<'static> {
    vk::ImageMemoryBarrier2::default()
        .image(image)
        .subresource_range(colour_range())
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access)
        .old_layout(old)
        .new_layout(new)
}

fn barriers(d: &ash::Device, cmd: vk::CommandBuffer, b: &[vk::ImageMemoryBarrier2]) {
    // SAFETY: recording; the images are valid.
    unsafe {
        d.cmd_pipeline_barrier2(cmd, &vk::DependencyInfo::default().image_memory_barriers(b))
    };
}

/// Records one present: the copy into the staging image, the clear (unless the blit covers
/// the target), the blit, and the target's move to PRESENT_SRC_KHR.
fn record_present(d: &ash::Device, cmd: vk::CommandBuffer, b: &Blit) {
    type S = vk::PipelineStageFlags2;
    type A = vk::AccessFlags2;
    use vk::ImageLayout as L;
    // The staging image rests in GENERAL (a storage image); it is moved to the transfer
    // layouts for the copy and the blit, and back. What came before is ordered by the
    // submit's global barrier, which these barriers' source stages chain with.
    let mut before = Vec::new();
    if let Some(buffer) = b.source {
        // Its old contents are overwritten: discard them.
        barriers(
            d,
            cmd,
            &[image_barrier(
                b.staging,
                (S::ALL_TRANSFER, A::NONE),
                (S::COPY, A::TRANSFER_WRITE),
                (L::UNDEFINED, L::TRANSFER_DST_OPTIMAL),
            )],
        );
        let region = [vk::BufferImageCopy::default()
            .image_subresource(colour_layers())
            .image_extent(vk::Extent3D {
                width: b.width,
                height: b.height,
                depth: 1,
            })];
        // SAFETY: the buffer holds width x height words; the image is in TRANSFER_DST.
        unsafe {
            d.cmd_copy_buffer_to_image(cmd, buffer, b.staging, L::TRANSFER_DST_OPTIMAL, &region)
        };
        before.push(image_barrier(
            b.staging,
            (S::COPY, A::TRANSFER_WRITE),
            (S::BLIT, A::TRANSFER_READ),
            (L::TRANSFER_DST_OPTIMAL, L::TRANSFER_SRC_OPTIMAL),
        ));
    } else {
        before.push(image_barrier(
            b.staging,
            (S::ALL_TRANSFER, A::NONE),
            (S::BLIT, A::TRANSFER_READ),
            (L::GENERAL, L::TRANSFER_SRC_OPTIMAL),
        ));
    }
    // The acquire semaphore is waited at the transfer stages: the transition follows it.
    before.push(image_barrier(
        b.target,
        (S::ALL_TRANSFER, A::NONE),
        (S::CLEAR | S::BLIT, A::TRANSFER_WRITE),
        (L::UNDEFINED, L::TRANSFER_DST_OPTIMAL),
    ));
    barriers(d, cmd, &before);
    if !b.covers {
        let black = vk::ClearColorValue {
            float32: [0.0, 0.0, 0.0, 1.0],
        };
        // SAFETY: the target is in TRANSFER_DST_OPTIMAL with TRANSFER_DST usage.
        unsafe {
            d.cmd_clear_color_image(
                cmd,
                b.target,
                L::TRANSFER_DST_OPTIMAL,
                &black,
                &[colour_range()],
            )
        };
        barriers(
            d,
            cmd,
            &[image_barrier(
                b.target,
                (S::CLEAR, A::TRANSFER_WRITE),
                (S::BLIT, A::TRANSFER_WRITE),
                (L::TRANSFER_DST_OPTIMAL, L::TRANSFER_DST_OPTIMAL),
            )],
        );
    }
    let corners = |r: Rect| {
        [
            vk::Offset3D {
                x: r.0,
                y: r.1,
                z: 0,
            },
            vk::Offset3D {
                x: r.0 + r.2 as i32,
                y: r.1 + r.3 as i32,
                z: 1,
            },
        ]
    };
    let region = [vk::ImageBlit::default()
        .src_subresource(colour_layers())
        .src_offsets(corners(b.src))
        .dst_subresource(colour_layers())
        .dst_offsets(corners(b.dst))];
    // SAFETY: the staging image is in TRANSFER_SRC_OPTIMAL with TRANSFER_SRC usage, the
    // target in TRANSFER_DST_OPTIMAL; both formats take blits (checked at creation).
    unsafe {
        d.cmd_blit_image(
            cmd,
            b.staging,
            L::TRANSFER_SRC_OPTIMAL,
            b.target,
            L::TRANSFER_DST_OPTIMAL,
            &region,
            b.filter,
        )
    };
    barriers(
        d,
        cmd,
        &[
            image_barrier(
                b.target,
                (S::BLIT, A::TRANSFER_WRITE),
                (S::NONE, A::NONE),
                (L::TRANSFER_DST_OPTIMAL, L::PRESENT_SRC_KHR),
            ),
            image_barrier(
                b.staging,
                (S::BLIT, A::NONE),
                (S::ALL_TRANSFER, A::NONE),
                (L::TRANSFER_SRC_OPTIMAL, L::GENERAL),
            ),
        ],
    );
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        let _ = self.ctx.queue_idle();
        // SAFETY: the queue is idle: nothing uses the swapchain, its semaphores or fences.
        unsafe {
            let d = &self.ctx.device;
            for f in self.frames.drain(..) {
                d.destroy_semaphore(f.acquired, None);
                d.destroy_fence(f.fence, None);
            }
            for s in self.rendered.drain(..) {
                d.destroy_semaphore(s, None);
            }
            if let Some(fns) = &self.ctx.swapchain_fns {
                if self.raw != vk::SwapchainKHR::null() {
                    fns.destroy_swapchain(self.raw, None);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_size_is_pixel_for_pixel_with_nearest() {
        for fit in [Fit::Scale, Fit::OneToOne] {
            let (s, d) = placement((640, 480), (640, 480), fit);
            assert_eq!(s, (0, 0, 640, 480));
            assert_eq!(d, (0, 0, 640, 480));
            assert_eq!(filter_for(s, d), vk::Filter::NEAREST);
        }
    }

    #[test]
    fn scaling_keeps_the_aspect_and_centres() {
        // A side-by-side 1280x480 in a 640x480 window: half size, centred vertically.
        let (s, d) = placement((1280, 480), (640, 480), Fit::Scale);
        assert_eq!(s, (0, 0, 1280, 480));
        assert_eq!(d, (0, 120, 640, 240));
        assert_eq!(filter_for(s, d), vk::Filter::LINEAR);
        // Twice the size: whole multiples, nearest.
        let (s, d) = placement((320, 240), (640, 480), Fit::Scale);
        assert_eq!(d, (0, 0, 640, 480));
        assert_eq!(filter_for(s, d), vk::Filter::NEAREST);
        // A wider window: pillar-boxed.
        let (_, d) = placement((320, 240), (1000, 480), Fit::Scale);
        assert_eq!(d, (180, 0, 640, 480));
    }

    #[test]
    fn one_to_one_crops_or_centres_without_scaling() {
        let (s, d) = placement((640, 480), (600, 500), Fit::OneToOne);
        assert_eq!(s, (20, 0, 600, 480));
        assert_eq!(d, (0, 10, 600, 480));
        assert_eq!(filter_for(s, d), vk::Filter::NEAREST);
        assert_eq!(placement((640, 480), (0, 500), Fit::OneToOne).1 .2, 0);
    }
}
