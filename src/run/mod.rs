//! `arlight run` and `arlight bench`: open the input, run the engine frame by frame, and write
//! the outputs or the timing statistics.
//!
//! - `input`: `--input` and opening its source;
//! - `poses`: `--poses FILE`, poses that replace tracking;
//! - `objects`: the virtual objects, the default one among them;
//! - `outputs`: the depth PNGs, lights.json, the environment boxes and the coverage prints
//!   (the reports are report.rs's);
//! - `bench`: `arlight bench`.
//!
//! This file holds the frame loop of `arlight run`, and its status: report.json says
//! `running` from the start, then `complete`, `interrupted` or `error`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use glam::DMat4;

use crate::camera::Intrinsics;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::frame::Engine;
use crate::gpu::{ContextOptions, DeviceInfo};
use crate::present::{Frame, PresentOptions};
use crate::report::{clear_outputs, write_bare_report, FrameCounts, RunOutputs, RunStatus};
use crate::stages::lights::{Coverage, Light, ObjectLights};
use crate::stages::tracking::TrackingState;

mod bench;
mod input;
mod objects;
mod outputs;
mod poses;

pub use bench::{bench, BenchOptions, BenchReport, StageStats};
pub use input::{open_openni, open_source, Input};
pub use objects::default_object;

use objects::place_objects;
use poses::{frame_pose, GivenPoses};

/// Options of `arlight run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub input: Input,
    pub out: PathBuf,
    /// Stop after this many frames.
    pub frames: Option<usize>,
    pub config: Config,
    pub intrinsics: Option<Intrinsics>,
    /// `--poses FILE`: camera poses (TUM format) that replace tracking.
    pub poses: Option<PathBuf>,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Once set (the CLI sets it on SIGINT or SIGTERM), the run stops before its next frame,
    /// finishes its outputs and reports the status `interrupted`. During `present.linger` it
    /// ends the linger (the status stays `complete`).
    pub stop: Option<Arc<AtomicBool>>,
    /// Whether to show the frames in a window (`--present`, `--headless`, the environment).
    pub present: crate::present::Mode,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub out: PathBuf,
    pub frames: FrameCounts,
    pub device: DeviceInfo,
    /// Lights detected at the last frame, over all objects.
    pub lights: usize,
    /// Whether [`RunOptions::stop`] ended the run before its input or `--frames` did.
    pub interrupted: bool,
}

fn create_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path)
        .map_err(|e| Error::file(path, format!("cannot create output folder: {e}")))
}

/// An error as report.json's `"error"` line (as the CLI prints it).
fn error_line(e: &Error) -> String {
    e.to_string().replace('\n', " ")
}

/// Runs every stage on the input and writes the outputs under `options.out`, after removing
/// an earlier run's (only the files arlight writes: [`crate::report::RUN_OUTPUTS`]).
/// report.json says `running` from the start, and then how the run ended; outputs written
/// before an error or an interrupt stay valid: the reports are written for the frames
/// processed so far.
pub fn run(options: &RunOptions) -> Result<RunSummary> {
    let out = &options.out;
    create_dir(out)?;
    clear_outputs(out)?;
    let input = options.input.to_string();
    write_bare_report(out, &input, &RunStatus::Running)?;
    let mut reported = false;
    let result = run_frames(options, &mut reported);
    if let Err(e) = &result {
        if !reported {
            // Failed before the reports started: say so, keeping the first error.
            let _ = write_bare_report(out, &input, &RunStatus::Error(error_line(e)));
        }
    }
    result
}

/// [`run`] once its folder is ready; sets `reported` once report.json holds the run's final
/// status (from the moment the reports exist, whatever happens).
fn run_frames(options: &RunOptions, reported: &mut bool) -> Result<RunSummary> {
    let out = &options.out;
    let config = &options.config;
    let given = GivenPoses::open(options.poses.as_deref(), config)?;
    // The presenter's window and surface come before the device (which must present to it).
    let fit = match config.views.layout {
        crate::config::Layout::Interleaved => crate::gpu::Fit::OneToOne,
        _ => crate::gpu::Fit::Scale,
    };
    let present_options = PresentOptions {
        stop: options.stop.clone(),
        ..PresentOptions::new(
            &config.present,
            fit,
            matches!(options.input, Input::OpenNi(_)),
        )
    };
    let (ctx, mut presenter) = crate::present::start(
        options.present,
        present_options,
        &ContextOptions::from_env(),
    )?;
    let mut source = open_source(&ctx, &options.input, config, options.intrinsics)?;
    if options.input == Input::Synthetic {
        outputs::write_synthetic_truth(config, out)?;
    }
    let (width, height) = source.size();
    let mut engine = Engine::new(&ctx, config, width, height)?;
    let depth_dir = out.join("depth");
    if config.output.depth_png {
        create_dir(&depth_dir)?;
    }
    let composite_dir = out.join("composite");
    if config.output.composite_png {
        create_dir(&composite_dir)?;
    }
    let stereo_dir = out.join(match config.views.layout {
        crate::config::Layout::PerView => "views",
        _ => "stereo",
    });
    if config.output.stereo_png {
        create_dir(&stereo_dir)?;
    }
    let mut hole_shares = Vec::new();
    let mut trajectory =
        crate::io::trajectory::TrajectoryWriter::create(out.join("trajectory.txt"))?;
    let mut reports = RunOutputs::new(out)?;
    let mut counts = FrameCounts::from_pairing(source.pairing());
    let total = match (source.len(), options.frames) {
        (Some(n), Some(m)) => Some(n.min(m)),
        (n, m) => n.or(m),
    };
    let bar = if options.progress {
        indicatif::ProgressBar::new(total.unwrap_or(0) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames {elapsed} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let live = matches!(options.input, Input::OpenNi(_));
    let stopped = || {
        options
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::SeqCst))
    };
    let mut interrupted = false;
    let mut objects = config.object_list.clone();
    let mut last = LastFrame::default();
    let result = (|| -> Result<()> {
        loop {
            if options
                .frames
                .is_some_and(|m| counts.processed + counts.skipped >= m)
            {
                return Ok(());
            }
            if stopped() {
                interrupted = true;
                return Ok(());
            }
            // A closed window ends the run as if its input had ended.
            if presenter.as_ref().is_some_and(|p| p.closed()) {
                return Ok(());
            }
            let t0 = reports.now_us();
            let Some(frame) = source.next_frame()? else {
                return Ok(());
            };
            reports.host_span("read frame", t0);
            let Some(pose) = frame_pose(&given, &frame)? else {
                counts.skipped += 1;
                bar.inc(1);
                continue;
            };
            // A tracked run's world is the first camera's frame.
            place_objects(
                &mut engine,
                &mut objects,
                &options.input,
                &frame,
                &pose.unwrap_or(DMat4::IDENTITY),
            )?;
            let t1 = reports.now_us();
            let output = engine.process(&frame, pose.as_ref(), config.output.depth_png)?;
            reports.host_span("record + submit + wait", t1);
            reports.frame(frame.index, &output.timings, t1)?;
            let mean_coverage = output
                .lights
                .iter()
                .map(|l| l.coverage.overall)
                .sum::<f64>()
                / output.lights.len().max(1) as f64;
            reports.frame_row(
                frame.index,
                frame.timestamp,
                &output.tracking,
                mean_coverage,
                output.lights_used,
            )?;
            trajectory.write(frame.timestamp, &output.pose())?;
            if output.tracking.state == TrackingState::Lost {
                counts.lost += 1;
            }
            if let Some(filtered) = &output.readback.filtered_depth {
                let t2 = reports.now_us();
                outputs::write_depth_png(&depth_dir, &frame, filtered, config)?;
                reports.host_span("write depth png", t2);
            }
            if let Some(composite) = output
                .readback
                .composite
                .as_ref()
                .filter(|_| config.output.composite_png)
            {
                let t2 = reports.now_us();
                outputs::write_composite_png(&composite_dir, &frame, composite)?;
                reports.host_span("write composite png", t2);
            }
            hole_shares.push(engine.views().hole_share()?);
            if config.output.stereo_png {
                let t2 = reports.now_us();
                outputs::write_views(&stereo_dir, &engine, &frame, &output.readback)?;
                reports.host_span("write stereo png", t2);
            }
            if live && frame.index % 30 == 0 {
                outputs::print_coverage(&objects, &output.lights);
            }
            if let Some(p) = presenter.as_mut() {
                let t3 = reports.now_us();
                let (image, w, h) = engine.shown_image();
                p.show(Frame::Device(image), w, h, frame.timestamp)?;
                reports.host_span("present", t3);
            }
            last = LastFrame {
                index: frame.index,
                lights: output.lights,
            };
            counts.processed += 1;
            bar.inc(1);
        }
    })();
    bar.finish_and_clear();
    // Whatever happened, write what the processed frames produced.
    let names: Vec<String> = objects.iter().enumerate().map(|(i, o)| o.name(i)).collect();
    let lights: Vec<&Light> = last.lights.iter().flat_map(|l| &l.lights).collect();
    let coverage: BTreeMap<String, &Coverage> = names
        .iter()
        .cloned()
        .zip(last.lights.iter().map(|l| &l.coverage))
        .collect();
    let written = if counts.processed == 0 {
        Ok(())
    } else {
        outputs::write_lights_and_boxes(out, &engine, last.index, &lights)
    };
    let written = written.and_then(|()| {
        if let Some(stats) = outputs::write_keyframes(out, &engine)? {
            reports.set_keyframes(stats);
        }
        Ok(())
    });
    let messages = ctx.validation_messages();
    let result = result.and(written).and_then(|()| {
        if messages.is_empty() {
            Ok(())
        } else {
            Err(Error::Internal(format!(
                "{} validation messages, the first: {}",
                messages.len(),
                messages[0]
            )))
        }
    });
    let status = match &result {
        Err(e) => RunStatus::Error(error_line(e)),
        Ok(()) if interrupted => RunStatus::Interrupted,
        Ok(()) => RunStatus::Complete,
    };
    if let Some(p) = &presenter {
        reports.section("present", serde_json::json!(p.stats()));
    }
    let views = &config.views;
    reports.section(
        "views",
        serde_json::json!({
            "count": views.count,
            "baseline_m": views.baseline,
            "layout": views.layout,
            "hole_share": crate::report::mean(&hole_shares),
        }),
    );
    if let Some((max, now)) = crate::report::rss_mb() {
        reports.section(
            "memory",
            serde_json::json!({ "max_rss_mb": max, "final_rss_mb": now }),
        );
    }
    let finished = reports.finish(
        &status,
        &source.describe(),
        &ctx.info,
        &counts,
        lights.len(),
        &coverage,
    );
    *reported = finished.is_ok();
    result?;
    finished?;
    // The outputs are complete: keep the last frame shown for present.linger.
    if let Some(p) = presenter.as_mut().filter(|_| !interrupted) {
        p.linger(&stopped)?;
    }
    Ok(RunSummary {
        out: out.clone(),
        frames: counts,
        device: ctx.info.clone(),
        lights: lights.len(),
        interrupted,
    })
}

/// The last processed frame's index and lights.
#[derive(Default)]
struct LastFrame {
    index: usize,
    lights: Vec<ObjectLights>,
}
