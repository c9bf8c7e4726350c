//! `arlight bench`: median GPU milliseconds per stage, no outputs written.

use std::collections::BTreeMap;

use glam::DMat4;
use serde::Serialize;

use super::objects::place_objects;
use super::{open_source, Input};
use crate::camera::Intrinsics;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::frame::Engine;
use crate::gpu::{Context, ContextOptions, DeviceInfo};
use crate::report::percentile;

/// Options of `arlight bench`.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub input: Input,
    pub frames: usize,
    pub warmup: usize,
    pub config: Config,
    pub intrinsics: Option<Intrinsics>,
}

/// Timing statistics of one stage, in GPU milliseconds.
#[derive(Clone, Debug, Serialize)]
pub struct StageStats {
    pub median_ms: f64,
    pub p10_ms: f64,
    pub p90_ms: f64,
    pub samples: usize,
}

/// The result of `arlight bench` (DESIGN.md's JSON shape).
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub device: DeviceInfo,
    pub input: String,
    pub width: u32,
    pub height: u32,
    pub frames: usize,
    pub warmup: usize,
    pub stages: BTreeMap<&'static str, StageStats>,
    pub frame_median_ms: f64,
    /// Mean Gauss-Newton iterations per tracked frame, over all levels and at full size (each
    /// is one associate + reduce; the early stop makes them vary).
    pub tracking_iterations_mean: f64,
    pub tracking_full_iterations_mean: f64,
    /// The odometry's cost per frame: the median over the timed frames of the sum of `maps`,
    /// `tracking` and `keyframes` (0 where a frame ran no keyframe alignment), GPU ms; the
    /// keyframes' alignments per timed frame on average, and their samples (frames that ran
    /// one).
    pub odometry_median_ms: f64,
    pub keyframes_mean_ms: f64,
    pub keyframes_samples: usize,
}

/// The stages whose sum per frame is the odometry's cost (`odometry_median_ms`).
pub const ODOMETRY_STAGES: [&str; 3] = ["maps", "tracking", "keyframes"];

/// Runs the engine over `frames` frames without writing outputs, and returns the median GPU
/// time per stage over the frames after the first `warmup`.
pub fn bench(options: &BenchOptions) -> Result<BenchReport> {
    let ctx = Context::new(&ContextOptions::from_env())?;
    let mut source = open_source(&ctx, &options.input, &options.config, options.intrinsics)?;
    let (width, height) = source.size();
    let mut engine = Engine::new(&ctx, &options.config, width, height)?;
    let mut per_stage: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
    let mut frame_ms = Vec::new();
    let mut odometry_ms = Vec::new();
    let mut iterations = (0u64, 0u64, 0u64);
    let mut objects = options.config.object_list.clone();
    let mut processed = 0;
    while processed < options.frames {
        let Some(frame) = source.next_frame()? else {
            break;
        };
        place_objects(
            &mut engine,
            &mut objects,
            &options.input,
            &frame,
            &DMat4::IDENTITY,
        )?;
        let output = engine.process(&frame, None, false)?;
        if processed >= options.warmup {
            let stages = output.timings.per_stage();
            frame_ms.push(stages.iter().map(|(_, ms)| ms).sum());
            odometry_ms.push(
                stages
                    .iter()
                    .filter(|(name, _)| ODOMETRY_STAGES.contains(name))
                    .map(|(_, ms)| ms)
                    .sum(),
            );
            if let Some(h) = output.tracking.health {
                iterations.0 += 1;
                iterations.1 += u64::from(h.iterations);
                iterations.2 += u64::from(h.full_iterations);
            }
            for (name, ms) in stages {
                per_stage.entry(name).or_default().push(ms);
            }
        }
        processed += 1;
    }
    if processed <= options.warmup {
        return Err(Error::input(format!(
            "bench: the input ended after {processed} frames; at least {} are needed ({} warm-up \
             frames, then one or more to time)",
            options.warmup + 1,
            options.warmup
        )));
    }
    let stats = |v: &Vec<f64>| StageStats {
        median_ms: percentile(v, 0.5),
        p10_ms: percentile(v, 0.1),
        p90_ms: percentile(v, 0.9),
        samples: v.len(),
    };
    Ok(BenchReport {
        device: ctx.info.clone(),
        input: source.describe(),
        width,
        height,
        frames: processed,
        warmup: options.warmup,
        stages: per_stage.iter().map(|(k, v)| (*k, stats(v))).collect(),
        frame_median_ms: percentile(&frame_ms, 0.5),
        tracking_iterations_mean: iterations.1 as f64 / iterations.0.max(1) as f64,
        tracking_full_iterations_mean: iterations.2 as f64 / iterations.0.max(1) as f64,
        odometry_median_ms: percentile(&odometry_ms, 0.5),
        keyframes_mean_ms: per_stage
            .get("keyframes")
            .map_or(0.0, |v| v.iter().sum::<f64>() / frame_ms.len() as f64),
        keyframes_samples: per_stage.get("keyframes").map_or(0, Vec::len),
    })
}
