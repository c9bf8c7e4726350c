//! `arlight run` and `arlight bench`: open the input, run the engine frame by frame, and write
//! the outputs or the timing statistics.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use glam::{DMat4, DVec3};

use crate::camera::Intrinsics;
use crate::capture::Capture;
use crate::config::{Config, Material, ObjectKind, VirtualObject};
use crate::error::{Error, Result};
use crate::frame::Engine;
use crate::gpu::{Context, ContextOptions, DeviceInfo};
use crate::io::synthetic::SyntheticSource;
use crate::io::trajectory::Trajectory;
use crate::io::tum::TumSource;
use crate::io::FrameSource;
use crate::report::{percentile, write_json, FrameCounts, RunRecorder};
use crate::stages::lights::{Coverage, Light, ObjectLights};
use crate::stages::tracking::TrackingState;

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
            Some(("openni", uri)) => Ok(Input::OpenNi(
                Some(uri.to_string()).filter(|u| !u.is_empty()),
            )),
            _ => Err(format!("'{s}': {expected}")),
        }
    }
}

/// Opens an OpenNI2 source (`oni:FILE` or `openni[:URI]`), which needs no GPU.
pub fn open_openni(input: &Input, intrinsics: Option<Intrinsics>) -> Result<Box<dyn FrameSource>> {
    match input {
        #[cfg(feature = "openni")]
        Input::Oni(file) => Ok(Box::new(crate::io::oni::OniSource::open_file(
            file, intrinsics,
        )?)),
        #[cfg(feature = "openni")]
        Input::OpenNi(uri) => Ok(Box::new(crate::io::oni::OniSource::open_live(
            uri.as_deref(),
            intrinsics,
        )?)),
        #[cfg(not(feature = "openni"))]
        Input::Oni(_) | Input::OpenNi(_) => {
            let _ = intrinsics;
            Err(Error::input("--input oni:/openni: this build has no OpenNI2 support (it was built with --no-default-features)"))
        }
        _ => Err(Error::input(
            "expected an OpenNI2 input: openni, openni:URI or oni:FILE",
        )),
    }
}

/// Opens the frame source for `input`. `intrinsics` is the user's `--intrinsics`.
pub fn open_source(
    ctx: &Arc<Context>,
    input: &Input,
    config: &Config,
    intrinsics: Option<Intrinsics>,
) -> Result<Box<dyn FrameSource>> {
    let source: Box<dyn FrameSource> = match input {
        Input::Synthetic => Box::new(SyntheticSource::new(ctx, &config.synthetic, intrinsics)?),
        Input::Tum(dir) => Box::new(TumSource::open(dir, &config.source, intrinsics)?),
        Input::Oni(_) | Input::OpenNi(_) => open_openni(input, intrinsics)?,
    };
    let (lens, from) = config.source.colour_lens(source.colour_distortion());
    if let Some(d) = lens {
        let (w, h) = source.size();
        d.check(&source.intrinsics(), w, h).map_err(|e| {
            Error::input(format!(
                "the colour lens distortion from {from} cannot be undone: {e}"
            ))
        })?;
        log::info!(
            "colour lens distortion from {from}: k1 {} k2 {} p1 {} p2 {} k3 {}",
            d.k1,
            d.k2,
            d.p1,
            d.p2,
            d.k3
        );
    }
    Ok(source)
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
    /// `--poses FILE`: camera poses (TUM format) that replace tracking.
    pub poses: Option<PathBuf>,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub out: PathBuf,
    pub frames: FrameCounts,
    pub device: DeviceInfo,
    /// Lights detected at the last frame, over all objects.
    pub lights: usize,
}

fn create_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path)
        .map_err(|e| Error::file(path, format!("cannot create output folder: {e}")))
}

/// Writes the synthetic room's ground truth (TUM) and `scene.json` into `out`.
fn write_synthetic_truth(config: &Config, out: &Path) -> Result<()> {
    let text: String = crate::io::synthetic::ground_truth(config.synthetic.frames)
        .iter()
        .map(|(t, pose)| crate::io::trajectory::format_line(*t, pose) + "\n")
        .collect();
    let path = out.join("groundtruth.txt");
    std::fs::write(
        &path,
        format!("# ground truth of the synthetic room: timestamp tx ty tz qx qy qz qw\n{text}"),
    )
    .map_err(|e| Error::file(&path, format!("cannot write: {e}")))?;
    write_json(
        &out.join("scene.json"),
        &crate::io::synthetic::Scene::room(),
    )
}

/// Largest gap between two samples of a `--poses` file to interpolate across, seconds.
const MAX_POSE_GAP: f64 = 0.1;
/// How far from a `--poses` sample a frame may lie beyond the file's ends, seconds.
const MAX_POSE_DT: f64 = 0.005;

/// `--poses FILE`: camera poses that replace tracking; the world is the file's frame.
struct GivenPoses {
    path: PathBuf,
    trajectory: Trajectory,
    skip_uncovered: bool,
}

impl GivenPoses {
    fn open(file: Option<&Path>, config: &Config) -> Result<Option<GivenPoses>> {
        file.map(|path| {
            Ok(GivenPoses {
                path: path.to_path_buf(),
                trajectory: Trajectory::read(path)?,
                skip_uncovered: config.poses.skip_uncovered,
            })
        })
        .transpose()
    }

    /// The pose of `frame`, or `None` to skip a frame the file does not cover (with
    /// `poses.skip_uncovered`; otherwise that is an error naming the frame).
    fn pose(&self, frame: &Capture) -> Result<Option<DMat4>> {
        let t = frame.timestamp;
        let tr = &self.trajectory;
        let pose = tr
            .at(t, MAX_POSE_GAP)
            .or_else(|| tr.nearest(t, MAX_POSE_DT).map(|(i, _)| tr.poses[i]));
        match pose {
            Some(p) => Ok(Some(p)),
            None if self.skip_uncovered => Ok(None),
            None => Err(Error::file(
                self.path.as_path(),
                format!(
                    "does not cover frame {} (timestamp {t:.6}); --set poses.skip_uncovered=true skips such frames",
                    frame.index
                ),
            )),
        }
    }
}

/// A frame's pose: given (`Some(Some)`), to be tracked (`Some(None)`), or skipped (`None`).
fn frame_pose(given: &Option<GivenPoses>, frame: &Capture) -> Result<Option<Option<DMat4>>> {
    match given {
        Some(g) => Ok(g.pose(frame)?.map(Some)),
        None => Ok(Some(None)),
    }
}

/// The default virtual object (DESIGN.md, Interface): the synthetic room's own, on its table;
/// otherwise a phong sphere of radius 0.05 m on the first camera's optical axis, 0.1 m in front
/// of the median depth of the central 21x21 pixels and at most 1.0 m away (1.0 m without depth).
pub fn default_object(input: &Input, frame: &Capture, t_wc: &DMat4) -> VirtualObject {
    if *input == Input::Synthetic {
        let (centre, radius) = crate::io::synthetic::Scene::room().default_object;
        return VirtualObject {
            kind: ObjectKind::Sphere,
            centre,
            radius,
            material: Material::Phong,
        };
    }
    let (w, h) = (frame.width as i64, frame.height as i64);
    let mut depths: Vec<f32> = Vec::new();
    for y in (h / 2 - 10)..=(h / 2 + 10) {
        for x in (w / 2 - 10)..=(w / 2 + 10) {
            if x >= 0 && y >= 0 && x < w && y < h {
                let d = frame.depth[(y * w + x) as usize];
                if d > 0.0 {
                    depths.push(d);
                }
            }
        }
    }
    let distance = if depths.is_empty() {
        1.0
    } else {
        depths.sort_by(f32::total_cmp);
        (depths[depths.len() / 2] as f64 - 0.1).clamp(0.0, 1.0)
    };
    let centre = t_wc.transform_point3(DVec3::new(0.0, 0.0, distance));
    VirtualObject {
        kind: ObjectKind::Sphere,
        centre: centre.to_array(),
        radius: 0.05,
        material: Material::Phong,
    }
}

/// Before the first processed frame: places the objects (the default one when none is given).
fn place_objects(
    engine: &mut Engine,
    objects: &mut Vec<VirtualObject>,
    input: &Input,
    frame: &Capture,
    t_wc: &DMat4,
) -> Result<()> {
    if engine.envbox().is_some() {
        return Ok(());
    }
    if objects.is_empty() {
        objects.push(default_object(input, frame, t_wc));
    }
    for (i, o) in objects.iter().enumerate() {
        log::info!("{} at {:?}, radius {} m", o.name(i), o.centre, o.radius);
    }
    engine.set_objects(objects)
}

/// Runs every stage on the input and writes the outputs under `options.out`. Outputs written
/// before an error stay valid: the reports are written for the frames processed so far.
pub fn run(options: &RunOptions) -> Result<RunSummary> {
    let out = &options.out;
    create_dir(out)?;
    let config = &options.config;
    let given = GivenPoses::open(options.poses.as_deref(), config)?;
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
    let mut trajectory =
        crate::io::trajectory::TrajectoryWriter::create(out.join("trajectory.txt"))?;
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
    let mut objects = config.objects.clone();
    let mut last = LastFrame::default();
    let result = (|| -> Result<()> {
        loop {
            if options
                .frames
                .is_some_and(|m| counts.processed + counts.skipped >= m)
            {
                return Ok(());
            }
            let t0 = recorder.now_us();
            let Some(frame) = source.next_frame()? else {
                return Ok(());
            };
            recorder.host_span("read frame", t0);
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
            let t1 = recorder.now_us();
            let output = engine.process(&frame, pose.as_ref(), config.output.depth_png)?;
            recorder.host_span("record + submit + wait", t1);
            recorder.frame(frame.index, &output.timings, t1)?;
            let mean_coverage = output
                .lights
                .iter()
                .map(|l| l.coverage.overall)
                .sum::<f64>()
                / output.lights.len().max(1) as f64;
            recorder.frame_row(
                frame.index,
                frame.timestamp,
                &output.tracking,
                mean_coverage,
            )?;
            trajectory.write(frame.timestamp, &output.pose())?;
            if output.tracking.state == TrackingState::Lost {
                counts.lost += 1;
            }
            if let Some(filtered) = &output.readback.filtered_depth {
                let t2 = recorder.now_us();
                let path = depth_dir.join(format!("{:06}.png", frame.index));
                crate::io::png::write_depth_side_by_side(
                    &path,
                    &[&frame.depth, filtered],
                    width,
                    height,
                    config.output.depth_png_max,
                )?;
                recorder.host_span("write depth png", t2);
            }
            if live && frame.index % 30 == 0 {
                for (i, l) in output.lights.iter().enumerate() {
                    if let Some(d) = l.coverage.look_here_next {
                        eprintln!(
                            "{}: coverage {:.0} %, look here next: direction ({:.2}, {:.2}, {:.2})",
                            objects[i].name(i),
                            100.0 * l.coverage.overall,
                            d[0],
                            d[1],
                            d[2]
                        );
                    }
                }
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
    let written = recorder.finish(&source.describe(), &ctx.info, &counts, lights.len(), &coverage).and_then(|()| {
        if counts.processed == 0 {
            return Ok(());
        }
        write_json(
            &out.join("lights.json"),
            &serde_json::json!({"frame": last.index, "frame_of_reference": "world", "lights": lights}),
        )?;
        if let Some(envbox) = engine.envbox() {
            for (i, b) in envbox.boxes.iter().enumerate() {
                let contents = envbox.read(i)?;
                let directions: Vec<glam::Vec3> = lights
                    .iter()
                    .filter(|l| l.object == b.name)
                    .map(|l| (DVec3::from(l.position) - b.centre).normalize().as_vec3())
                    .collect();
                crate::io::png::write_envbox(
                    &out.join("envbox").join(&b.name),
                    &contents.texels,
                    &contents.counts,
                    envbox.config().face_size,
                    &directions,
                )?;
            }
        }
        Ok(())
    });
    let messages = ctx.validation_messages();
    result?;
    written?;
    if !messages.is_empty() {
        return Err(Error::Internal(format!(
            "{} validation messages, the first: {}",
            messages.len(),
            messages[0]
        )));
    }
    Ok(RunSummary {
        out: out.clone(),
        frames: counts,
        device: ctx.info.clone(),
        lights: lights.len(),
    })
}

/// The last processed frame's index and lights.
#[derive(Default)]
struct LastFrame {
    index: usize,
    lights: Vec<ObjectLights>,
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
    /// Mean Gauss-Newton iterations per tracked frame, over all levels and at full size (each
    /// is one associate + reduce; the early stop makes them vary).
    pub tracking_iterations_mean: f64,
    pub tracking_full_iterations_mean: f64,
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
    let mut iterations = (0u64, 0u64, 0u64);
    let mut objects = options.config.objects.clone();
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
    })
}
