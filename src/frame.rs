//! The per-frame schedule: runs the stages in DESIGN.md's order on the one queue.
//!
//! Submits per frame: one for source, bilateral and maps; one per Gauss-Newton iteration of
//! tracking; one for accumulate. The profiler adds up each stage's scopes across them.

use std::sync::Arc;

use glam::DMat4;

use crate::config::Config;
use crate::error::Result;
use crate::gpu::{Buffer, Context, FrameTimings, Memory, Profiler};
use crate::io::Frame;
use crate::stages::accumulate::Accumulate;
use crate::stages::bilateral::Bilateral;
use crate::stages::maps::{MapSet, Maps};
use crate::stages::source::Source;
use crate::stages::tracking::{Tracking, TrackingResult};

/// Most profiler scopes in one frame.
const MAX_SCOPES: u32 = 256;

/// What the host reads back of a frame.
#[derive(Clone, Debug, Default)]
pub struct Readback {
    /// Raw and filtered depth (metres), when asked for.
    pub depth: Option<(Vec<f32>, Vec<f32>)>,
}

/// Everything a frame produced.
#[derive(Clone, Debug)]
pub struct FrameOutput {
    pub timings: FrameTimings,
    pub readback: Readback,
    /// The frame's pose and tracking health.
    pub tracking: TrackingResult,
}

impl FrameOutput {
    /// The camera-to-world pose `T_wc` of the frame.
    pub fn pose(&self) -> DMat4 {
        self.tracking.pose
    }
}

/// The engine: every stage's kernels and persistent state for one image size.
pub struct Engine {
    ctx: Arc<Context>,
    profiler: Profiler,
    width: u32,
    height: u32,
    source: Source,
    bilateral: Bilateral,
    maps: Maps,
    tracking: Tracking,
    accumulate: Accumulate,
    /// The current frame's maps; level 0's depth is the bilateral output.
    frame_maps: MapSet,
    /// The model's maps (the accumulated map at the model camera).
    model_maps: MapSet,
    raw_read: Buffer<f32>,
    filtered_read: Buffer<f32>,
}

impl Engine {
    /// Creates every stage for `width` x `height` frames.
    pub fn new(ctx: &Arc<Context>, config: &Config, width: u32, height: u32) -> Result<Self> {
        let n = (width * height) as usize;
        let levels = config.maps.levels;
        Ok(Engine {
            ctx: ctx.clone(),
            profiler: Profiler::new(ctx, MAX_SCOPES)?,
            width,
            height,
            source: Source::new(ctx, width, height)?,
            bilateral: Bilateral::new(ctx, &config.bilateral)?,
            maps: Maps::new(ctx, &config.maps)?,
            tracking: Tracking::new(ctx, &config.tracking, width, height)?,
            accumulate: Accumulate::new(ctx, &config.accumulate, width, height)?,
            frame_maps: MapSet::new(ctx, "maps.frame", width, height, levels)?,
            model_maps: MapSet::new(ctx, "maps.model", width, height, levels)?,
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
        let k = frame.intrinsics;
        let has_model = self.tracking.has_model();
        let Engine { ctx, profiler, source, bilateral, maps, frame_maps, model_maps, accumulate, raw_read, filtered_read, .. } = self;
        ctx.submit(Some(profiler), |rec| {
            source.record(rec);
            let filtered = &frame_maps.levels[0].depth;
            bilateral.record(rec, &source.depth, filtered, w, h);
            rec.scope("maps", |rec| {
                maps.record_intensity(rec, &source.colour, frame_maps);
                maps.record(rec, frame_maps, &k);
                if has_model {
                    rec.copy(accumulate.depth(), &model_maps.levels[0].depth);
                    rec.copy(accumulate.intensity(), &model_maps.levels[0].intensity);
                    maps.record(rec, model_maps, &k);
                }
            });
            if read_depth {
                rec.copy(&source.depth, raw_read);
                rec.copy(filtered, filtered_read);
            }
            Ok(())
        })?;
        let model_pose = self.tracking.model_pose();
        let result = self.tracking.track(&mut self.profiler, &self.frame_maps, &self.model_maps, &k)?;
        let merge = match (result.state, result.reinitialised) {
            (_, true) => Some(None),
            (crate::stages::tracking::TrackingState::Ok, false) => Some(Some(result.pose.inverse() * model_pose)),
            _ => None,
        };
        if let Some(t_cm) = merge {
            let Engine { ctx, profiler, accumulate, frame_maps, .. } = self;
            let l0 = &frame_maps.levels[0];
            ctx.submit(Some(profiler), |rec| {
                accumulate.record(rec, &l0.depth, &l0.intensity, t_cm.as_ref(), &k);
                Ok(())
            })?;
        }
        let timings = self.profiler.end_frame()?;
        let depth = if read_depth {
            Some((self.raw_read.read()?.to_vec(), self.filtered_read.read()?.to_vec()))
        } else {
            None
        };
        Ok(FrameOutput { timings, readback: Readback { depth }, tracking: result })
    }
}
