//! The per-frame schedule: runs the stages in DESIGN.md's order on the one queue.

use std::sync::Arc;

use glam::DMat4;

use crate::config::{Config, VirtualObject};
use crate::error::Result;
use crate::gpu::{Buffer, Context, FrameTimings, Memory, Profiler};
use crate::io::Frame;
use crate::stages::bilateral::Bilateral;
use crate::stages::envbox::Envbox;
use crate::stages::lights::{Lights, ObjectLights};
use crate::stages::source::Source;

/// Most profiler scopes in one frame.
const MAX_SCOPES: u32 = 256;

/// What the host reads back of a frame.
#[derive(Clone, Debug, Default)]
pub struct Readback {
    /// Raw and filtered depth (metres), when asked for.
    pub depth: Option<(Vec<f32>, Vec<f32>)>,
}

/// Everything a frame produced.
#[derive(Clone, Debug, Default)]
pub struct FrameOutput {
    pub timings: FrameTimings,
    pub readback: Readback,
    /// Per object: its lights after this frame, and its box's coverage.
    pub lights: Vec<ObjectLights>,
}

/// The engine: every stage's kernels and persistent state for one image size.
pub struct Engine {
    ctx: Arc<Context>,
    profiler: Profiler,
    width: u32,
    height: u32,
    source: Source,
    bilateral: Bilateral,
    filtered: Buffer<f32>,
    raw_read: Buffer<f32>,
    filtered_read: Buffer<f32>,
    config: Config,
    /// The environment boxes and their lights, once the objects are placed.
    boxes: Option<(Envbox, Lights)>,
}

impl Engine {
    /// Creates every stage for `width` x `height` frames.
    pub fn new(ctx: &Arc<Context>, config: &Config, width: u32, height: u32) -> Result<Self> {
        let n = (width * height) as usize;
        Ok(Engine {
            ctx: ctx.clone(),
            profiler: Profiler::new(ctx, MAX_SCOPES)?,
            width,
            height,
            source: Source::new(ctx, width, height)?,
            bilateral: Bilateral::new(ctx, &config.bilateral)?,
            filtered: Buffer::new(ctx, "bilateral.filtered", n, Memory::Device)?,
            raw_read: Buffer::new(ctx, "readback.raw_depth", n, Memory::Readback)?,
            filtered_read: Buffer::new(ctx, "readback.filtered_depth", n, Memory::Readback)?,
            config: config.clone(),
            boxes: None,
        })
    }

    /// Places the virtual objects: from now on every frame updates their environment boxes
    /// and lights.
    pub fn set_objects(&mut self, objects: &[VirtualObject]) -> Result<()> {
        let points = (self.width * self.height) as usize;
        let envbox = Envbox::new(&self.ctx, &self.config.envbox, objects, points)?;
        let lights = Lights::new(&self.ctx, &self.config.lights, &envbox)?;
        self.boxes = Some((envbox, lights));
        Ok(())
    }

    /// The environment boxes, once the objects are placed.
    pub fn envbox(&self) -> Option<&Envbox> {
        self.boxes.as_ref().map(|b| &b.0)
    }

    /// The Vulkan context.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Runs every stage on `frame`, seen from `t_wc` (camera to world); reads back the depth
    /// maps when `read_depth`.
    pub fn process(&mut self, frame: &Frame, t_wc: &DMat4, read_depth: bool) -> Result<FrameOutput> {
        self.source.stage(frame)?;
        self.profiler.begin_frame();
        let (w, h) = (self.width, self.height);
        let Engine { ctx, profiler, source, bilateral, filtered, raw_read, filtered_read, boxes, .. } = self;
        ctx.submit(Some(profiler), |rec| {
            source.record(rec);
            bilateral.record(rec, &source.depth, filtered, w, h);
            if let Some((envbox, lights)) = boxes.as_ref() {
                envbox.record(rec, filtered, &source.colour, t_wc, &frame.intrinsics, (w, h));
                lights.record(rec, envbox);
            }
            if read_depth {
                rec.copy(&source.depth, raw_read);
                rec.copy(filtered, filtered_read);
            }
            Ok(())
        })?;
        let timings = self.profiler.end_frame()?;
        let depth = if read_depth {
            Some((self.raw_read.read()?.to_vec(), self.filtered_read.read()?.to_vec()))
        } else {
            None
        };
        let lights = match self.boxes.as_mut() {
            Some((envbox, lights)) => lights.update(frame.index, envbox)?,
            None => Vec::new(),
        };
        Ok(FrameOutput { timings, readback: Readback { depth }, lights })
    }
}
