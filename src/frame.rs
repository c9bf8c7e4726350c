//! The per-frame schedule: runs the stages in DESIGN.md's order on the one queue.

use std::sync::Arc;

use crate::config::Config;
use crate::error::Result;
use crate::gpu::{Buffer, Context, FrameTimings, Memory, Profiler};
use crate::io::Frame;
use crate::stages::bilateral::Bilateral;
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
        })
    }

    /// The Vulkan context.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Runs every stage on `frame`; reads back the depth maps when `read_depth`.
    pub fn process(&mut self, frame: &Frame, read_depth: bool) -> Result<FrameOutput> {
        self.source.stage(frame)?;
        self.profiler.begin_frame();
        let (w, h) = (self.width, self.height);
        let Engine {
            ctx,
            profiler,
            source,
            bilateral,
            filtered,
            raw_read,
            filtered_read,
            ..
        } = self;
        ctx.submit(Some(profiler), |rec| {
            source.record(rec);
            bilateral.record(rec, &source.depth, filtered, w, h);
            if read_depth {
                rec.copy(&source.depth, raw_read);
                rec.copy(filtered, filtered_read);
            }
            Ok(())
        })?;
        let timings = self.profiler.end_frame()?;
        let depth = if read_depth {
            Some((
                self.raw_read.read()?.to_vec(),
                self.filtered_read.read()?.to_vec(),
            ))
        } else {
            None
        };
        Ok(FrameOutput {
            timings,
            readback: Readback { depth },
        })
    }
}
