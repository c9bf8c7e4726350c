//! Command recording: dispatches with push descriptors and push constants, copies, fills,
//! image copies, blits and layout transitions, and the barriers between them.
//!
//! Barriers come from declared use: every command says which buffers and images it reads and
//! writes, at which stage, with which access (a dispatch's from its kernel's reflected
//! `readonly` / `writeonly` bindings; a copy's from its source and destination). The recorder
//! keeps, per resource, the last write of this command buffer and the stages that read it
//! since, and puts a barrier before a command only where a hazard is (read after write, write
//! after read, write after write, or a layout change), one `vkCmdPipelineBarrier2` per command
//! with every resource's barrier in it. Commands that touch different resources follow each
//! other without one. Whatever was submitted before (and host writes) is ordered by one
//! global barrier at the start; the host sees every write through one at the end.

use std::collections::HashMap;

use ash::vk;
use bytemuck::Pod;

use super::profiler::Profiler;
use super::{Bind, Bindable, Binding, Buffer, Context, Image, Kernel};
use crate::error::{Error, Result};

type Stage = vk::PipelineStageFlags2;
type Access = vk::AccessFlags2;

const WORK: Stage = Stage::from_raw(Stage::COMPUTE_SHADER.as_raw() | Stage::ALL_TRANSFER.as_raw());
const WORK_ACCESS: Access = Access::from_raw(
    Access::SHADER_STORAGE_READ.as_raw()
        | Access::SHADER_STORAGE_WRITE.as_raw()
        | Access::SHADER_SAMPLED_READ.as_raw()
        | Access::UNIFORM_READ.as_raw()
        | Access::TRANSFER_READ.as_raw()
        | Access::TRANSFER_WRITE.as_raw(),
);
const WRITES: Access =
    Access::from_raw(Access::SHADER_STORAGE_WRITE.as_raw() | Access::TRANSFER_WRITE.as_raw());

/// What a command touches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Resource {
    Buffer(vk::Buffer),
    Image(vk::Image),
}

/// How a command touches a resource.
#[derive(Clone, Copy, Debug)]
struct Use {
    stage: Stage,
    access: Access,
    /// The layout an image must be in (UNDEFINED for buffers).
    layout: vk::ImageLayout,
}

impl Use {
    fn writes(&self) -> bool {
        self.access.intersects(WRITES)
    }
}

/// An image's whole subresource range and the layout it rests in between submits (what a
/// [`Bind`](super::Bind) of an image carries).
#[derive(Clone, Copy, Debug)]
pub struct ImageInfo {
    pub raw: vk::Image,
    pub layers: u32,
    pub levels: u32,
    pub rest: vk::ImageLayout,
}

/// What the recorder knows of one resource in this command buffer.
#[derive(Clone, Copy, Debug)]
struct Track {
    /// The stages and access of the last write (or layout transition), if any.
    write: Option<(Stage, Access)>,
    /// Stages that read since the last write.
    read_stages: Stage,
    /// The stages and access the last write was made visible to.
    visible_stages: Stage,
    visible_access: Access,
    /// Images: the current layout, and the range and resting layout.
    layout: vk::ImageLayout,
    image: Option<ImageInfo>,
}

impl Track {
    fn new(layout: vk::ImageLayout, image: Option<ImageInfo>) -> Self {
        Track {
            write: None,
            read_stages: Stage::NONE,
            visible_stages: Stage::NONE,
            visible_access: Access::NONE,
            layout,
            image,
        }
    }
}

/// One hazard's barrier, before it is recorded.
struct Pending {
    resource: Resource,
    src_stage: Stage,
    src_access: Access,
    dst_stage: Stage,
    dst_access: Access,
    old_layout: vk::ImageLayout,
    new_layout: vk::ImageLayout,
}

/// One use per resource: a buffer bound twice is read and written by the command.
fn merge(uses: &[(Resource, Use)]) -> Vec<(Resource, Use)> {
    let mut merged: Vec<(Resource, Use)> = Vec::with_capacity(uses.len());
    for (r, u) in uses {
        match merged.iter_mut().find(|(m, _)| m == r) {
            Some((_, m)) => {
                m.stage |= u.stage;
                m.access |= u.access;
                if u.layout != vk::ImageLayout::UNDEFINED {
                    m.layout = u.layout;
                }
            }
            None => merged.push((*r, *u)),
        }
    }
    merged
}

/// A [`Recorder::parallel`] group's pass.
enum Group {
    /// Gathering the barriers of the group's commands (against what came before the group),
    /// and what each touches: (whether written, layout).
    Declare {
        pending: Vec<Pending>,
        touched: HashMap<Resource, (bool, vk::ImageLayout)>,
    },
    /// Recording the group's commands after their barrier.
    Replay,
}

/// The barriers that `uses` (the next command's) need after what `tracks` holds, and the
/// tracks updated past the command.
fn hazards(tracks: &mut HashMap<Resource, Track>, uses: &[(Resource, Use)]) -> Vec<Pending> {
    let mut pending = Vec::new();
    for (r, u) in merge(uses) {
        let t = tracks
            .entry(r)
            .or_insert_with(|| Track::new(vk::ImageLayout::UNDEFINED, None));
        let transition = t.image.is_some() && u.layout != t.layout;
        let barrier = |t: &Track, src_access: Access| Pending {
            resource: r,
            // With no earlier use in this command buffer, the source is the global barrier
            // at its start (which ends at WORK).
            src_stage: match t.write.map(|w| w.0).unwrap_or(Stage::NONE) | t.read_stages {
                s if s.is_empty() => WORK,
                s => s,
            },
            src_access,
            dst_stage: u.stage,
            dst_access: u.access,
            old_layout: if transition { t.layout } else { u.layout },
            new_layout: u.layout,
        };
        if u.writes() || transition {
            let hazard = t.write.is_some() || !t.read_stages.is_empty() || transition;
            if hazard {
                let src_access = t.write.map_or(Access::NONE, |w| w.1);
                pending.push(barrier(t, src_access));
            }
            t.write = Some((u.stage, u.access & WRITES));
            t.read_stages = if u.writes() { Stage::NONE } else { u.stage };
            // Nothing has seen this write yet; a layout transition alone (a write without
            // access bits) is visible to the use it was made for.
            let seen = !u.writes() && hazard;
            t.visible_stages = if seen { u.stage } else { Stage::NONE };
            t.visible_access = if seen { u.access } else { Access::NONE };
            t.layout = u.layout;
        } else {
            if let Some((_, w_access)) = t.write {
                let covered =
                    t.visible_stages.contains(u.stage) && t.visible_access.contains(u.access);
                if !covered {
                    let mut p = barrier(t, w_access);
                    p.src_stage = t.write.map(|w| w.0).unwrap_or(WORK);
                    pending.push(p);
                    t.visible_stages |= u.stage;
                    t.visible_access |= u.access;
                }
            }
            t.read_stages |= u.stage;
        }
    }
    pending
}

/// Records into one command buffer. Made by [`Context::submit`].
pub struct Recorder<'a> {
    ctx: &'a Context,
    cmd: vk::CommandBuffer,
    profiler: Option<&'a mut Profiler>,
    tracks: HashMap<Resource, Track>,
    /// Pipeline barrier commands recorded (each may hold several resources' barriers).
    barriers: u32,
    /// Commands recorded (dispatches, copies, fills, blits).
    commands: u32,
    /// The profiler scopes opened in this command buffer (named when the device is lost).
    scopes: Vec<&'static str>,
    /// Per open scope: whether it is nested in another (and so not timed on its own).
    nested: Vec<bool>,
    /// The pass of the parallel group being recorded, if any.
    group: Option<Group>,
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
            tracks: HashMap::new(),
            barriers: 0,
            commands: 0,
            scopes: Vec::new(),
            nested: Vec::new(),
            group: None,
            error: None,
        }
    }

    fn open_in_profiler(&self) -> bool {
        self.profiler
            .as_deref()
            .is_some_and(|p| p.open_scope().is_some())
    }

    /// The profiler scopes opened in this command buffer.
    pub(crate) fn scopes(&self) -> Vec<&'static str> {
        self.scopes.clone()
    }

    /// The raw handles of every buffer and image this command buffer uses.
    pub(crate) fn used(&self) -> Vec<u64> {
        use vk::Handle;
        self.tracks
            .keys()
            .map(|r| match r {
                Resource::Buffer(b) => b.as_raw(),
                Resource::Image(i) => i.as_raw(),
            })
            .collect()
    }

    pub(crate) fn finish(mut self) -> Result<(Option<&'a mut Profiler>, u32, u32)> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if let Some(p) = &self.profiler {
            if let Some(open) = p.open_scope() {
                return Err(Error::Internal(format!(
                    "profiler scope {open} was not closed"
                )));
            }
        }
        self.restore_layouts();
        self.barrier_to_host();
        Ok((self.profiler, self.commands, self.barriers))
    }

    /// Pipeline barrier commands recorded so far in this command buffer, the one at its
    /// start ([`Recorder::barrier_from_previous`]) included.
    pub fn barriers(&self) -> u32 {
        self.barriers
    }

    fn memory_barrier(&mut self, src: Stage, src_access: Access, dst: Stage, dst_access: Access) {
        let barrier = [vk::MemoryBarrier2::default()
            .src_stage_mask(src)
            .src_access_mask(src_access)
            .dst_stage_mask(dst)
            .dst_access_mask(dst_access)];
        let dep = vk::DependencyInfo::default().memory_barriers(&barrier);
        // SAFETY: recording into a command buffer in the recording state.
        unsafe { self.ctx.device.cmd_pipeline_barrier2(self.cmd, &dep) };
        self.barriers += 1;
    }

    /// Orders this command buffer after everything submitted before it, and after host writes.
    pub(crate) fn barrier_from_previous(&mut self) {
        self.memory_barrier(Stage::ALL_COMMANDS, Access::MEMORY_WRITE, WORK, WORK_ACCESS);
    }

    /// Makes every write of this command buffer visible to the host (and to later submits,
    /// which begin with [`Recorder::barrier_from_previous`]).
    fn barrier_to_host(&mut self) {
        self.memory_barrier(WORK, WRITES, Stage::HOST, Access::HOST_READ);
    }

    /// Moves every image this command buffer touched back to its resting layout.
    fn restore_layouts(&mut self) {
        let back: Vec<(Resource, Use)> = self
            .tracks
            .iter()
            .filter_map(|(r, t)| {
                let info = t.image?;
                (t.layout != info.rest).then_some((
                    *r,
                    Use {
                        stage: WORK,
                        access: Access::NONE,
                        layout: info.rest,
                    },
                ))
            })
            .collect();
        if !back.is_empty() {
            let _ = self.uses(&back);
        }
    }

    /// Registers an image before its first use in this command buffer.
    fn image(&mut self, info: ImageInfo, current: vk::ImageLayout) {
        self.tracks
            .entry(Resource::Image(info.raw))
            .or_insert_with(|| Track::new(current, Some(info)));
    }

    /// Declares the uses of the next command and records the barriers its hazards need.
    /// Declares the uses of the next command. Outside a [`Recorder::parallel`] group, records
    /// the barriers its hazards need and returns true (record the command). In a group's
    /// first pass, gathers them (and returns false: the command is not recorded yet); in its
    /// second pass, returns true with nothing to add.
    fn uses(&mut self, uses: &[(Resource, Use)]) -> bool {
        match &mut self.group {
            None => {
                let pending = hazards(&mut self.tracks, uses);
                self.emit(&pending);
                true
            }
            Some(Group::Replay) => true,
            Some(Group::Declare { pending, touched }) => {
                for (r, u) in merge(uses) {
                    let conflict = match touched.get(&r) {
                        Some(&(written, layout)) => written || u.writes() || layout != u.layout,
                        None => false,
                    };
                    if conflict {
                        self.error.get_or_insert(Error::Internal(format!(
                            "two commands of one parallel group use {r:?}, one writing it: they are not independent"
                        )));
                    }
                    let e = touched.entry(r).or_insert((false, u.layout));
                    e.0 |= u.writes();
                }
                pending.extend(hazards(&mut self.tracks, uses));
                false
            }
        }
    }

    /// Records `body`'s commands, which must be independent of each other (no resource that
    /// one writes is used by another), after one barrier that holds every barrier they need.
    /// `body` runs twice: once to declare the commands' uses, once to record them.
    pub fn parallel(&mut self, body: impl Fn(&mut Self)) {
        if self.group.is_some() {
            self.error
                .get_or_insert(Error::Internal("a parallel group inside another".into()));
            return;
        }
        self.group = Some(Group::Declare {
            pending: Vec::new(),
            touched: HashMap::new(),
        });
        body(self);
        let group = self.group.take();
        if self.error.is_some() {
            // The submit fails: record nothing that would run without its barriers.
            return;
        }
        if let Some(Group::Declare { pending, .. }) = group {
            self.emit(&pending);
        }
        self.group = Some(Group::Replay);
        body(self);
        self.group = None;
    }

    /// Records `pending` as one pipeline barrier (none when empty).
    fn emit(&mut self, pending: &[Pending]) {
        if pending.is_empty() {
            return;
        }
        let mut buffers = Vec::new();
        let mut images = Vec::new();
        for p in pending {
            match p.resource {
                Resource::Buffer(b) => buffers.push(
                    vk::BufferMemoryBarrier2::default()
                        .src_stage_mask(p.src_stage)
                        .src_access_mask(p.src_access)
                        .dst_stage_mask(p.dst_stage)
                        .dst_access_mask(p.dst_access)
                        .buffer(b)
                        .offset(0)
                        .size(vk::WHOLE_SIZE),
                ),
                Resource::Image(i) => {
                    let info = self.tracks[&p.resource].image.expect("an image's track");
                    images.push(
                        vk::ImageMemoryBarrier2::default()
                            .src_stage_mask(p.src_stage)
                            .src_access_mask(p.src_access)
                            .dst_stage_mask(p.dst_stage)
                            .dst_access_mask(p.dst_access)
                            .old_layout(p.old_layout)
                            .new_layout(p.new_layout)
                            .image(i)
                            .subresource_range(
                                vk::ImageSubresourceRange::default()
                                    .aspect_mask(vk::ImageAspectFlags::COLOR)
                                    .level_count(info.levels)
                                    .layer_count(info.layers),
                            ),
                    )
                }
            }
        }
        let dep = vk::DependencyInfo::default()
            .buffer_memory_barriers(&buffers)
            .image_memory_barriers(&images);
        // SAFETY: recording state; every image is in its old layout (tracked above).
        unsafe { self.ctx.device.cmd_pipeline_barrier2(self.cmd, &dep) };
        self.barriers += 1;
    }

    fn buffer_use(buffer: vk::Buffer, stage: Stage, access: Access) -> (Resource, Use) {
        (
            Resource::Buffer(buffer),
            Use {
                stage,
                access,
                layout: vk::ImageLayout::UNDEFINED,
            },
        )
    }

    fn image_use(
        &mut self,
        image: &Image,
        stage: Stage,
        access: Access,
        layout: vk::ImageLayout,
    ) -> (Resource, Use) {
        self.image(image.info(), image.rest_layout());
        (
            Resource::Image(image.raw()),
            Use {
                stage,
                access,
                layout,
            },
        )
    }

    /// Dispatches `kernel` over `groups` workgroups with `bind[i]` at binding i and `push` as
    /// its push constants. Each binding is read and/or written as the shader declares it.
    pub fn dispatch<P: Pod>(
        &mut self,
        kernel: &Kernel,
        bind: &[&dyn Bindable],
        push: &P,
        groups: [u32; 3],
    ) {
        if bind.len() != kernel.bindings.len() {
            self.error.get_or_insert(Error::Internal(format!(
                "dispatch of {}: {} bindings given, {} expected",
                kernel.name,
                bind.len(),
                kernel.bindings.len(),
            )));
            return;
        }
        if let Err(e) = kernel.check_push::<P>() {
            self.error.get_or_insert(Error::Internal(e));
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
                    | (Bind::Image(..), Binding::Image)
                    | (Bind::Texels(..), Binding::Texels)
                    | (Bind::Uniform(..), Binding::Uniform)
                    | (Bind::Sampled(..), Binding::Sampled)
            )
        });
        let views_made = binds.iter().all(|b| match b {
            Bind::Texels(v, _) => *v != vk::BufferView::null(),
            Bind::Image(v, _) => *v != vk::ImageView::null(),
            _ => true,
        });
        if !kinds_match || !views_made {
            self.error.get_or_insert(Error::Internal(format!(
                "dispatch of {}: a binding of the wrong kind (buffer, image, texel buffer, uniform or sampled image), a buffer without its texel view, or a sampled-only image bound for storage",
                kernel.name
            )));
            return;
        }
        let cs = Stage::COMPUTE_SHADER;
        let mut uses = Vec::with_capacity(binds.len());
        for (b, access) in binds.iter().zip(&kernel.access) {
            let mut a = Access::NONE;
            if access.reads() {
                a |= Access::SHADER_STORAGE_READ;
            }
            if access.writes() {
                a |= Access::SHADER_STORAGE_WRITE;
            }
            match b {
                Bind::Buffer(buf, _) | Bind::Texels(_, buf) => {
                    uses.push(Self::buffer_use(*buf, cs, a));
                }
                Bind::Uniform(buf, _) => {
                    uses.push(Self::buffer_use(*buf, cs, Access::UNIFORM_READ));
                }
                Bind::Image(_, info) => {
                    self.image(*info, info.rest);
                    uses.push((
                        Resource::Image(info.raw),
                        Use {
                            stage: cs,
                            access: a,
                            layout: vk::ImageLayout::GENERAL,
                        },
                    ));
                }
                Bind::Sampled(_, _, info) => {
                    self.image(*info, info.rest);
                    uses.push((
                        Resource::Image(info.raw),
                        Use {
                            stage: cs,
                            access: Access::SHADER_SAMPLED_READ,
                            layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                        },
                    ));
                }
            }
        }
        if !self.uses(&uses) {
            return;
        }
        self.commands += 1;
        let buffer_infos: Vec<[vk::DescriptorBufferInfo; 1]> = binds
            .iter()
            .map(|b| match b {
                Bind::Buffer(buf, size) | Bind::Uniform(buf, size) => [vk::DescriptorBufferInfo {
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
                Bind::Image(view, _) => [vk::DescriptorImageInfo {
                    sampler: vk::Sampler::null(),
                    image_view: *view,
                    image_layout: vk::ImageLayout::GENERAL,
                }],
                Bind::Sampled(view, sampler, _) => [vk::DescriptorImageInfo {
                    sampler: *sampler,
                    image_view: *view,
                    image_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                }],
                _ => [vk::DescriptorImageInfo::default()],
            })
            .collect();
        let texel_views: Vec<[vk::BufferView; 1]> = binds
            .iter()
            .map(|b| match b {
                Bind::Texels(view, _) => [*view],
                _ => [vk::BufferView::null()],
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = binds
            .iter()
            .zip(&kernel.bindings)
            .enumerate()
            .map(|(i, (b, k))| {
                let w = vk::WriteDescriptorSet::default()
                    .dst_binding(i as u32)
                    .descriptor_type(k.descriptor_type());
                match b {
                    Bind::Image(..) | Bind::Sampled(..) => w.image_info(&image_infos[i]),
                    Bind::Buffer(..) | Bind::Uniform(..) => w.buffer_info(&buffer_infos[i]),
                    Bind::Texels(..) => w.texel_buffer_view(&texel_views[i]),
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
        let t = Stage::COPY;
        if !self.uses(&[
            Self::buffer_use(src.raw(), t, Access::TRANSFER_READ),
            Self::buffer_use(dst.raw(), t, Access::TRANSFER_WRITE),
        ]) {
            return;
        }
        self.commands += 1;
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

    /// Fills elements `range` of `dst` with the 32-bit pattern `value` (`T` a multiple of 4
    /// bytes). The barriers treat it as a write of the whole buffer.
    pub fn fill_range<T: Pod>(
        &mut self,
        dst: &Buffer<T>,
        range: std::ops::Range<usize>,
        value: u32,
    ) {
        let size = std::mem::size_of::<T>() as u64;
        let fill = Self::buffer_use(
            dst.raw(),
            // Its stage is COPY or CLEAR by which reading of the spec: both.
            Stage::ALL_TRANSFER,
            Access::TRANSFER_WRITE,
        );
        if !self.uses(&[fill]) {
            return;
        }
        self.commands += 1;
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

    /// Moves `image` to `layout` now (a barrier after its last use). Later uses move it on as
    /// they need; at the end of the command buffer it goes back to its resting layout.
    pub fn transition(&mut self, image: &Image, layout: vk::ImageLayout) {
        let u = self.image_use(image, WORK, Access::NONE, layout);
        let _ = self.uses(&[u]);
    }

    /// Moves a new image from UNDEFINED to its resting layout (once, at creation).
    pub(crate) fn image_init(&mut self, image: &Image) {
        self.image(image.info(), vk::ImageLayout::UNDEFINED);
        let rest = image.rest_layout();
        let u = self.image_use(image, WORK, Access::NONE, rest);
        let _ = self.uses(&[u]);
    }

    fn image_layers(image: &Image) -> vk::ImageSubresourceLayers {
        vk::ImageSubresourceLayers::default()
            .aspect_mask(vk::ImageAspectFlags::COLOR)
            .mip_level(0)
            .base_array_layer(0)
            .layer_count(image.layers)
    }

    /// Copies every layer of `image` into a tightly packed buffer (layer after layer).
    pub fn copy_image_to_buffer<T: Pod>(&mut self, image: &Image, dst: &Buffer<T>) {
        let src = self.image_use(
            image,
            Stage::COPY,
            Access::TRANSFER_READ,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        );
        if !self.uses(&[
            src,
            Self::buffer_use(dst.raw(), Stage::COPY, Access::TRANSFER_WRITE),
        ]) {
            return;
        }
        self.commands += 1;
        let region = [vk::BufferImageCopy::default()
            .image_subresource(Self::image_layers(image))
            .image_extent(image.extent())];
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
    }

    /// Copies a tightly packed buffer (layer after layer) into every layer of `image`.
    pub fn copy_buffer_to_image<T: Pod>(&mut self, src: &Buffer<T>, image: &Image) {
        let dst = self.image_use(
            image,
            Stage::COPY,
            Access::TRANSFER_WRITE,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
        );
        if !self.uses(&[
            Self::buffer_use(src.raw(), Stage::COPY, Access::TRANSFER_READ),
            dst,
        ]) {
            return;
        }
        self.commands += 1;
        let region = [vk::BufferImageCopy::default()
            .image_subresource(Self::image_layers(image))
            .image_extent(image.extent())];
        // SAFETY: the image is in TRANSFER_DST_OPTIMAL and has TRANSFER_DST usage.
        unsafe {
            self.ctx.device.cmd_copy_buffer_to_image(
                self.cmd,
                src.raw(),
                image.raw(),
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &region,
            )
        };
    }

    /// Blits every layer of `src` onto `dst` (same layer count), scaling with `filter`.
    pub fn blit(&mut self, src: &Image, dst: &Image, filter: vk::Filter) {
        if src.layers != dst.layers || src.raw() == dst.raw() {
            self.error.get_or_insert(Error::Internal(format!(
                "blit of {} layers onto {} (or onto itself)",
                src.layers, dst.layers
            )));
            return;
        }
        let s = self.image_use(
            src,
            Stage::BLIT,
            Access::TRANSFER_READ,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        );
        let d = self.image_use(
            dst,
            Stage::BLIT,
            Access::TRANSFER_WRITE,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
        );
        if !self.uses(&[s, d]) {
            return;
        }
        self.commands += 1;
        let corner = |i: &Image| {
            [
                vk::Offset3D::default(),
                vk::Offset3D {
                    x: i.width as i32,
                    y: i.height as i32,
                    z: 1,
                },
            ]
        };
        let region = [vk::ImageBlit::default()
            .src_subresource(Self::image_layers(src))
            .src_offsets(corner(src))
            .dst_subresource(Self::image_layers(dst))
            .dst_offsets(corner(dst))];
        // SAFETY: both images are in the layouts named, with TRANSFER usage.
        unsafe {
            self.ctx.device.cmd_blit_image(
                self.cmd,
                src.raw(),
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                dst.raw(),
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &region,
                filter,
            )
        };
    }

    /// Opens the profiler scope `name` (a stage name): its GPU time is measured by timestamps.
    /// A scope opened inside another is counted in the outer one (a stage that another stage
    /// calls, as `views` calls `objects` per view, is timed as part of its caller).
    pub fn begin_scope(&mut self, name: &'static str) {
        if matches!(self.group, Some(Group::Declare { .. })) {
            return;
        }
        self.scopes.push(name);
        let nested = !self.nested.is_empty() || self.open_in_profiler();
        self.nested.push(nested);
        if nested {
            return;
        }
        if let Some(p) = self.profiler.as_deref_mut() {
            if let Err(e) = p.begin(&self.ctx.device, self.cmd, name) {
                self.error.get_or_insert(e);
            }
        }
    }

    /// Closes the open profiler scope.
    pub fn end_scope(&mut self) {
        if matches!(self.group, Some(Group::Declare { .. })) {
            return;
        }
        if self.nested.pop().unwrap_or(false) {
            return;
        }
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

#[cfg(test)]
mod tests {
    //! The hazard rules alone (no device): which uses get a barrier, with which scopes.
    use super::*;
    use ash::vk::Handle;

    fn buffer(n: u64) -> Resource {
        Resource::Buffer(vk::Buffer::from_raw(n))
    }

    fn buf(stage: Stage, access: Access) -> Use {
        Use {
            stage,
            access,
            layout: vk::ImageLayout::UNDEFINED,
        }
    }

    const CS: Stage = Stage::COMPUTE_SHADER;
    const R: Access = Access::SHADER_STORAGE_READ;
    const W: Access = Access::SHADER_STORAGE_WRITE;

    #[test]
    fn reads_after_a_read_write_use_wait_for_it() {
        let mut t = HashMap::new();
        let a = buffer(1);
        let fill = buf(Stage::ALL_TRANSFER, Access::TRANSFER_WRITE);
        assert!(hazards(&mut t, &[(a, fill)]).is_empty());
        let p = hazards(&mut t, &[(a, buf(CS, R | W))]);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].src_stage, Stage::ALL_TRANSFER);
        assert_eq!(p[0].src_access, Access::TRANSFER_WRITE);
        // The barrier before the read-write use does not cover what it wrote.
        let p = hazards(&mut t, &[(a, buf(CS, R))]);
        assert_eq!(p.len(), 1);
        assert_eq!((p[0].src_stage, p[0].src_access), (CS, W));
        assert_eq!((p[0].dst_stage, p[0].dst_access), (CS, R));
        // A second read at the same stage is covered by that barrier.
        assert!(hazards(&mut t, &[(a, buf(CS, R))]).is_empty());
        // A copy reads at another stage: its own barrier.
        assert_eq!(
            hazards(&mut t, &[(a, buf(Stage::COPY, Access::TRANSFER_READ))]).len(),
            1
        );
    }

    #[test]
    fn write_after_read_waits_for_the_readers_only() {
        let mut t = HashMap::new();
        let a = buffer(1);
        assert!(hazards(&mut t, &[(a, buf(CS, R))]).is_empty());
        assert!(hazards(&mut t, &[(a, buf(Stage::COPY, Access::TRANSFER_READ))]).is_empty());
        let p = hazards(&mut t, &[(a, buf(CS, W))]);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].src_stage, CS | Stage::COPY);
        assert_eq!(p[0].src_access, Access::NONE);
    }

    #[test]
    fn independent_resources_need_nothing_and_one_command_merges_its_bindings() {
        let mut t = HashMap::new();
        let (a, b, c) = (buffer(1), buffer(2), buffer(3));
        assert!(hazards(&mut t, &[(a, buf(CS, R)), (b, buf(CS, W))]).is_empty());
        assert!(hazards(&mut t, &[(a, buf(CS, R)), (c, buf(CS, W))]).is_empty());
        // b bound twice, read and written: one read-write use, one barrier (after b's write).
        let p = hazards(&mut t, &[(b, buf(CS, R)), (b, buf(CS, W))]);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].dst_access, R | W);
    }

    #[test]
    fn layout_changes_are_barriers_and_tracked() {
        let mut t = HashMap::new();
        let raw = vk::Image::from_raw(9);
        let info = ImageInfo {
            raw,
            layers: 6,
            levels: 1,
            rest: vk::ImageLayout::GENERAL,
        };
        t.insert(
            Resource::Image(raw),
            Track::new(vk::ImageLayout::GENERAL, Some(info)),
        );
        let i = Resource::Image(raw);
        let use_in = |layout, stage, access| Use {
            stage,
            access,
            layout,
        };
        let general_read = use_in(vk::ImageLayout::GENERAL, CS, R);
        assert!(hazards(&mut t, &[(i, general_read)]).is_empty());
        let src = use_in(
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            Stage::COPY,
            Access::TRANSFER_READ,
        );
        let p = hazards(&mut t, &[(i, src)]);
        assert_eq!(p.len(), 1, "a read in another layout is a transition");
        assert_eq!(p[0].old_layout, vk::ImageLayout::GENERAL);
        assert_eq!(p[0].new_layout, vk::ImageLayout::TRANSFER_SRC_OPTIMAL);
        assert_eq!(p[0].src_stage, CS);
        assert!(
            hazards(&mut t, &[(i, src)]).is_empty(),
            "same layout, same reader"
        );
        let p = hazards(&mut t, &[(i, general_read)]);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].old_layout, vk::ImageLayout::TRANSFER_SRC_OPTIMAL);
        assert_eq!(t[&i].layout, vk::ImageLayout::GENERAL);
    }
}
