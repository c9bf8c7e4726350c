//! `arlight run` and `arlight bench`: open the input, run the engine frame by frame, and write
//! the outputs or the timing statistics.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::frame::Engine;
use crate::gpu::{Context, ContextOptions, DeviceInfo};
use crate::io::synthetic::SyntheticSource;
use crate::io::tum::TumSource;
use crate::io::{FrameSource, Intrinsics};
use crate::report::{percentile, write_json, FrameCounts, RunRecorder};

/// Where frames come from (`--input`).
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// The built-in synthetic room.
    Synthetic,
    /// A TUM RGB-D folder.
    Tum(PathBuf),
    /// An OpenNI recording.
    Oni(PathBuf),
    /// A live OpenNI2 sensor: the first, or the one with this URI.
    OpenNi(Option<String>),
}

impl std::str::FromStr for Input {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let expected = "expected synthetic, tum:DIR, oni:FILE, openni or openni:URI";
        match s.split_once(':') {
            None if s == "synthetic" => Ok(Input::Synthetic),
            None if s == "openni" => Ok(Input::OpenNi(None)),
            Some(("tum", dir)) if !dir.is_empty() => Ok(Input::Tum(dir.into())),
            Some(("oni", file)) if !file.is_empty() => Ok(Input::Oni(file.into())),
            Some(("openni", uri)) => Ok(Input::OpenNi(Some(uri.to_string()).filter(|u| !u.is_empty()))),
            _ => Err(format!("'{s}': {expected}")),
        }
    }
}

/// Opens the frame source for `input`. `intrinsics` is the user's `--intrinsics`.
pub fn open_source(ctx: &Arc<Context>, input: &Input, config: &Config, intrinsics: Option<Intrinsics>) -> Result<Box<dyn FrameSource>> {
    match input {
        Input::Synthetic => Ok(Box::new(SyntheticSource::new(ctx, &config.synthetic, intrinsics)?)),
        Input::Tum(dir) => Ok(Box::new(TumSource::open(dir, &config.source, intrinsics)?)),
        #[cfg(feature = "openni")]
        Input::Oni(file) => Ok(Box::new(crate::io::oni::OniSource::open_file(file, intrinsics)?)),
        #[cfg(feature = "openni")]
        Input::OpenNi(uri) => Ok(Box::new(crate::io::oni::OniSource::open_live(uri.as_deref(), intrinsics)?)),
        #[cfg(not(feature = "openni"))]
        Input::Oni(_) | Input::OpenNi(_) => Err(Error::input(
            "--input oni:/openni: this build has no OpenNI2 support (it was built with --no-default-features)",
        )),
    }
}

/// Options of `arlight run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub input: Input,
    pub out: PathBuf,
    /// Stop after this many frames.
    pub frames: Option<usize>,
    pub config: Config,
    pub intrinsics: Option<Intrinsics>,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub out: PathBuf,
    pub frames: FrameCounts,
    pub device: DeviceInfo,
}

fn create_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|e| Error::file(path, format!("cannot create output folder: {e}")))
}

/// Writes the synthetic room's ground truth (TUM) and `scene.json` into `out`.
fn write_synthetic_truth(config: &Config, out: &Path) -> Result<()> {
    let text: String = crate::io::synthetic::ground_truth(config.synthetic.frames)
        .iter()
        .map(|(t, pose)| crate::io::trajectory::format_line(*t, pose) + "\n")
        .collect();
    let path = out.join("groundtruth.txt");
    std::fs::write(&path, format!("# ground truth of the synthetic room: timestamp tx ty tz qx qy qz qw\n{text}"))
        .map_err(|e| Error::file(&path, format!("cannot write: {e}")))?;
    write_json(&out.join("scene.json"), &crate::io::synthetic::Scene::room())
}

/// Runs every stage on the input and writes the outputs under `options.out`. Outputs written
/// before an error stay valid: the reports are written for the frames processed so far.
pub fn run(options: &RunOptions) -> Result<RunSummary> {
    let out = &options.out;
    create_dir(out)?;
    let config = &options.config;
    let ctx = Context::new(&ContextOptions::from_env())?;
    let mut source = open_source(&ctx, &options.input, config, options.intrinsics)?;
    if options.input == Input::Synthetic {
        write_synthetic_truth(config, out)?;
    }
    let (width, height) = source.size();
    let mut engine = Engine::new(&ctx, config, width, height)?;
    let depth_dir = out.join("depth");
    if config.output.depth_png {
        create_dir(&depth_dir)?;
    }
    let mut recorder = RunRecorder::new(out)?;
    let mut trajectory = crate::io::trajectory::TrajectoryWriter::create(out.join("trajectory.txt"))?;
    let mut frames_csv = FramesCsv::create(&out.join("frames.csv"))?;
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
    let result = (|| -> Result<()> {
        loop {
            if options.frames.is_some_and(|m| counts.processed >= m) {
                return Ok(());
            }
            let t0 = recorder.now_us();
            let Some(frame) = source.next_frame()? else { return Ok(()) };
            recorder.host_span("read frame", t0);
            let t1 = recorder.now_us();
            let output = engine.process(&frame, config.output.depth_png)?;
            recorder.host_span("record + submit + wait", t1);
            recorder.frame(frame.index, &output.timings, t1)?;
            recorder.tracking(&output.tracking);
            trajectory.write(frame.timestamp, &output.pose())?;
            frames_csv.write(frame.index, frame.timestamp, &output.tracking)?;
            if output.tracking.state == crate::stages::tracking::TrackingState::Lost {
                counts.lost += 1;
            }
            if let Some((raw, filtered)) = &output.readback.depth {
                let t2 = recorder.now_us();
                let path = depth_dir.join(format!("{:06}.png", frame.index));
                crate::io::png::write_depth_side_by_side(&path, &[raw, filtered], width, height, config.output.depth_png_max)?;
                recorder.host_span("write depth png", t2);
            }
            counts.processed += 1;
            bar.inc(1);
        }
    })();
    bar.finish_and_clear();
    recorder.finish(&source.describe(), &ctx.info, &counts)?;
    let messages = ctx.validation_messages();
    result?;
    if !messages.is_empty() {
        return Err(Error::Internal(format!("{} validation messages, the first: {}", messages.len(), messages[0])));
    }
    Ok(RunSummary { out: out.clone(), frames: counts, device: ctx.info.clone() })
}

/// `frames.csv`: `frame,timestamp,state,inlier_share,residual,condition,coverage`, flushed
/// per frame. The health fields are empty for a frame that started the model; coverage is
/// empty until the environment box exists.
struct FramesCsv {
    file: std::fs::File,
    path: PathBuf,
}

impl FramesCsv {
    fn create(path: &Path) -> Result<Self> {
        let file = std::fs::File::create(path).map_err(|e| Error::file(path, format!("cannot create: {e}")))?;
        let mut f = FramesCsv { file, path: path.to_path_buf() };
        f.line("frame,timestamp,state,inlier_share,residual,condition,coverage\n")?;
        Ok(f)
    }

    fn write(&mut self, index: usize, timestamp: f64, t: &crate::stages::tracking::TrackingResult) -> Result<()> {
        let health = match &t.health {
            Some(h) => {
                // An infinite condition (a singular system) is written as "inf".
                let cond = if h.condition.is_finite() { format!("{:.3e}", h.condition) } else { "inf".into() };
                format!("{:.6},{:.6},{cond}", h.inlier_share, h.residual)
            }
            None => ",,".into(),
        };
        self.line(&format!("{index},{timestamp:.6},{},{health},\n", t.state.name()))
    }

    fn line(&mut self, text: &str) -> Result<()> {
        use std::io::Write;
        self.file.write_all(text.as_bytes()).and_then(|_| self.file.flush()).map_err(|e| Error::file(&self.path, format!("cannot write: {e}")))
    }
}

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
}

/// Runs the engine over `frames` frames without writing outputs, and returns the median GPU
/// time per stage over the frames after the first `warmup`.
pub fn bench(options: &BenchOptions) -> Result<BenchReport> {
    let ctx = Context::new(&ContextOptions::from_env())?;
    let mut source = open_source(&ctx, &options.input, &options.config, options.intrinsics)?;
    let (width, height) = source.size();
    let mut engine = Engine::new(&ctx, &options.config, width, height)?;
    let mut per_stage: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
    let mut frame_ms = Vec::new();
    let mut processed = 0;
    while processed < options.frames {
        let Some(frame) = source.next_frame()? else { break };
        let output = engine.process(&frame, false)?;
        if processed >= options.warmup {
            let stages = output.timings.per_stage();
            frame_ms.push(stages.iter().map(|(_, ms)| ms).sum());
            for (name, ms) in stages {
                per_stage.entry(name).or_default().push(ms);
            }
        }
        processed += 1;
    }
    if processed <= options.warmup {
        return Err(Error::input(format!(
            "bench: the input gave {processed} frames, more than the {} warm-up frames are needed",
            options.warmup
        )));
    }
    let stats = |v: &Vec<f64>| StageStats { median_ms: percentile(v, 0.5), p10_ms: percentile(v, 0.1), p90_ms: percentile(v, 0.9), samples: v.len() };
    Ok(BenchReport {
        device: ctx.info.clone(),
        input: source.describe(),
        width,
        height,
        frames: processed,
        warmup: options.warmup,
        stages: per_stage.iter().map(|(k, v)| (*k, stats(v))).collect(),
        frame_median_ms: percentile(&frame_ms, 0.5),
    })
}
