//! The arlight command line: run, devices, bench, eval, record.
//!
//! Everything printed on stdout goes through [`out!`]: a closed stdout (`| true`,
//! `> /dev/full`) is not an error of the command, whose outputs are finished all the same.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clap::{Args, Parser, Subcommand};

use arlight::camera::Intrinsics;
use arlight::config::{Config, Layout, VirtualObject};
use arlight::run::{BenchOptions, Input, RunOptions};
use arlight::{Error, Result};

/// Writes one line to stdout, ignoring a stdout that is closed or full: the command's work
/// does not depend on anyone reading it.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// The exit code of a run stopped by SIGINT or SIGTERM (128 + SIGINT, as shells report it).
const EXIT_INTERRUPTED: u8 = 130;

#[derive(Parser)]
#[command(
    name = "arlight",
    version,
    about = "Stereoscopic AR with pseudo-realistic global illumination (headless Vulkan compute)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args, Clone)]
struct Common {
    /// Frame source: synthetic, tum:DIR, oni:FILE, openni or openni:URI.
    #[arg(long, default_value = "synthetic")]
    input: Input,
    /// A TOML config file (absent keys keep their defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one config value: section.key=value (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// Camera intrinsics in pixels of the depth image: fx,fy,cx,cy.
    #[arg(long, value_parser = Intrinsics::parse, allow_hyphen_values = true)]
    intrinsics: Option<Intrinsics>,
    /// TUM depth PNG units per metre (default 5000).
    #[arg(long, value_parser = depth_scale, allow_hyphen_values = true)]
    depth_scale: Option<f64>,
    /// Number of views, 1..16 (views.count; 1 = the camera's only).
    #[arg(long, value_parser = view_count, allow_hyphen_values = true)]
    views: Option<u32>,
    /// Distance between neighbouring views along the camera's x, metres (views.baseline).
    #[arg(long, value_parser = baseline, allow_hyphen_values = true)]
    baseline: Option<f32>,
    /// How the views are laid out (views.layout): side-by-side, top-bottom, per-view,
    /// interleaved or anaglyph.
    #[arg(long, value_parser = layout, allow_hyphen_values = true)]
    layout: Option<Layout>,
}

#[derive(Subcommand)]
enum Command {
    /// Run every stage on the input and write the outputs.
    Run {
        #[command(flatten)]
        common: Common,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Stop after N frames.
        #[arg(long, value_parser = frame_count, allow_hyphen_values = true)]
        frames: Option<usize>,
        /// Print the effective config as TOML and exit.
        #[arg(long)]
        print_config: bool,
        /// Camera poses (TUM format, world = the file's frame) that replace tracking.
        #[arg(long)]
        poses: Option<PathBuf>,
        /// A virtual object, KIND@X,Y,Z[:RADIUS][:MATERIAL] in world metres (repeatable).
        #[arg(long = "object", value_parser = VirtualObject::parse)]
        objects: Vec<VirtualObject>,
        /// Present the views in a window (needs a display).
        #[arg(long, conflicts_with = "headless")]
        present: bool,
        /// Never present, even when a display is available.
        #[arg(long)]
        headless: bool,
    },
    /// List the Vulkan devices (and OpenNI2 sensors).
    Devices,
    /// ATE and RPE of an estimated trajectory against ground truth (TUM format).
    Eval {
        /// The estimated trajectory (TUM format).
        #[arg(long)]
        trajectory: PathBuf,
        /// The ground-truth trajectory (TUM format).
        #[arg(long)]
        groundtruth: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Write a plot of both trajectories and of the error over time (PNG).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Seconds added to the ground truth's timestamps before matching (as TUM's
        /// evaluate_ate.py --offset)
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        offset: f64,
    },
    /// Record an OpenNI2 sensor or recording into a TUM folder that `--input tum:DIR` replays.
    Record {
        /// openni, openni:URI or oni:FILE.
        #[arg(long)]
        input: Input,
        /// The TUM folder to write (rgb/, depth/, rgb.txt, depth.txt, intrinsics.txt).
        #[arg(long)]
        out: PathBuf,
        /// Stop after N frames.
        #[arg(long, value_parser = frame_count, allow_hyphen_values = true)]
        frames: Option<usize>,
        /// Camera intrinsics fx,fy,cx,cy (written to intrinsics.txt).
        #[arg(long, value_parser = Intrinsics::parse, allow_hyphen_values = true)]
        intrinsics: Option<Intrinsics>,
    },
    /// Median GPU milliseconds per stage.
    Bench {
        #[command(flatten)]
        common: Common,
        /// Frames to run (the first 5 are warm-up).
        #[arg(long, default_value_t = 60, value_parser = bench_frame_count, allow_hyphen_values = true)]
        frames: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// A `--frames` value: a whole number of at least 1.
fn frame_count(text: &str) -> std::result::Result<usize, String> {
    at_least(text, 1, "")
}

/// Frames `bench` skips before it times any.
const BENCH_WARMUP: usize = 5;

/// `bench --frames`: more than the warm-up frames.
fn bench_frame_count(text: &str) -> std::result::Result<usize, String> {
    at_least(
        text,
        BENCH_WARMUP + 1,
        &format!(" ({BENCH_WARMUP} warm-up frames, then one or more to time)"),
    )
}

fn at_least(text: &str, min: usize, why: &str) -> std::result::Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if n >= min => Ok(n),
        _ => Err(format!(
            "expected a number of frames of at least {min}{why}, got '{text}'"
        )),
    }
}

/// `--depth-scale`: a positive, finite number of units per metre.
fn depth_scale(text: &str) -> std::result::Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 => Ok(s),
        _ => Err(format!(
            "expected a positive number of depth PNG units per metre, got '{text}'"
        )),
    }
}

/// `--views`: a whole number of views, 1..16.
fn view_count(text: &str) -> std::result::Result<u32, String> {
    let max = arlight::config::MAX_VIEWS;
    match text.parse::<u32>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("expected 1..{max} views, got '{text}'")),
    }
}

/// `--baseline`: a finite distance >= 0 in metres.
fn baseline(text: &str) -> std::result::Result<f32, String> {
    match text.parse::<f32>() {
        Ok(b) if b.is_finite() && b >= 0.0 => Ok(b),
        _ => Err(format!(
            "expected a baseline of 0 or more metres, got '{text}'"
        )),
    }
}

/// `--layout`: one of the layout names (as in the config).
fn layout(text: &str) -> std::result::Result<Layout, String> {
    let value = toml::Value::String(text.to_string());
    value.try_into::<Layout>().map_err(|_| {
        format!(
            "expected side-by-side, top-bottom, per-view, interleaved or anaglyph, got '{text}'"
        )
    })
}

fn load_config(common: &Common) -> Result<Config> {
    let mut config = match &common.config {
        Some(path) => Config::from_toml(
            &arlight::io::files::read_text(path, arlight::io::files::MAX_SMALL_BYTES, "a config")?,
            path,
        )?,
        None => Config::default(),
    };
    for s in &common.set {
        config.set(s)?;
    }
    if let Some(scale) = common.depth_scale {
        config.source.depth_scale = scale;
    }
    if let Some(n) = common.views {
        config.views.count = n;
    }
    if let Some(b) = common.baseline {
        config.views.baseline = b;
    }
    if let Some(l) = common.layout {
        config.views.layout = l;
    }
    config.validate()?;
    Ok(config)
}

#[cfg(feature = "openni")]
fn openni_devices() {
    match arlight::io::list_sensors() {
        Ok(list) if list.is_empty() => {
            out!("OpenNI2 sensors: none (check lsusb and the device's permissions)")
        }
        Ok(list) => {
            out!("OpenNI2 sensors:");
            for d in list {
                out!(
                    "  {} ({}, USB {:04x}:{:04x}) uri {}",
                    d.name,
                    d.vendor,
                    d.usb_vendor_id,
                    d.usb_product_id,
                    d.uri
                );
            }
        }
        Err(e) => out!("OpenNI2 sensors: {e}"),
    }
}

#[cfg(not(feature = "openni"))]
fn openni_devices() {
    out!("OpenNI2 sensors: not built in (built with --no-default-features)");
}

fn record(
    input: &Input,
    out: &std::path::Path,
    frames: Option<usize>,
    intrinsics: Option<Intrinsics>,
) -> Result<()> {
    if !matches!(input, Input::Oni(_) | Input::OpenNi(_)) {
        return Err(Error::input(
            "arlight record --input: expected openni, openni:URI or oni:FILE",
        ));
    }
    let mut source = arlight::run::open_openni(input, intrinsics)?;
    let n = arlight::io::record::record(source.as_mut(), out, frames)?;
    out!(
        "arlight: recorded {n} frames -> {} (replay with --input tum:{})",
        out.display(),
        out.display()
    );
    Ok(())
}

fn devices() -> Result<()> {
    // OpenNI2 first: once a recording is open it stays in OpenNI2's device list.
    openni_devices();
    let list = arlight::gpu::list_devices()?;
    out!("Vulkan devices:");
    for d in &list {
        let usable = match &d.usable {
            Ok(()) => "usable".to_string(),
            Err(why) => format!("not usable: {why}"),
        };
        out!(
            "  {} ({}, Vulkan {}, {}) - {usable}",
            d.name,
            d.kind,
            d.api,
            d.driver
        );
    }
    if list.is_empty() {
        out!("  none");
    }
    Ok(())
}

/// How a command ended, when it did not fail.
enum Outcome {
    Done,
    /// `run` stopped by SIGINT or SIGTERM, its outputs finished.
    Interrupted,
}

/// A flag that SIGINT and SIGTERM set (a second signal ends the process at once, exit 130).
fn stop_on_signal() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let handler = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(EXIT_INTERRUPTED as i32);
        }
    });
    if let Err(e) = handler {
        log::warn!(
            "cannot catch SIGINT/SIGTERM ({e}): an interrupted run leaves its outputs unfinished"
        );
    }
    stop
}

fn run(cli: Cli) -> Result<Outcome> {
    match cli.command {
        Command::Run {
            common,
            out,
            frames,
            print_config,
            poses,
            objects,
            present,
            headless,
        } => {
            let mut config = load_config(&common)?;
            config.object_list.extend(objects);
            if print_config {
                {
                    use std::io::Write as _;
                    let _ = write!(std::io::stdout(), "{}", config.to_toml());
                }
                return Ok(Outcome::Done);
            }
            let present = arlight::present::Mode::from_flags(present, headless)?;
            let options = RunOptions {
                input: common.input,
                out,
                frames,
                config,
                intrinsics: common.intrinsics,
                poses,
                progress: true,
                stop: Some(stop_on_signal()),
                present,
            };
            let summary = arlight::run::run(&options)?;
            if summary.interrupted {
                eprintln!(
                    "arlight: interrupted after {} frames; the outputs in {} hold them (report.json status \"interrupted\")",
                    summary.frames.processed,
                    summary.out.display()
                );
                return Ok(Outcome::Interrupted);
            }
            out!(
                "arlight: {} frames on {}, {} lights -> {} (report.json, frames.csv, timings.csv, trace.json, lights.json, envbox/, depth/, composite/)",
                summary.frames.processed,
                summary.device.name,
                summary.lights,
                summary.out.display()
            );
            if summary.lights == 0 && summary.frames.processed > 0 {
                out!("arlight: no lights found: the objects are lit by the box's ambient colour and reflect the box; nothing is darkened");
            }
            Ok(Outcome::Done)
        }
        Command::Devices => devices().map(|()| Outcome::Done),
        Command::Record {
            input,
            out,
            frames,
            intrinsics,
        } => record(&input, &out, frames, intrinsics).map(|()| Outcome::Done),
        Command::Eval {
            trajectory,
            groundtruth,
            json,
            plot,
            offset,
        } => {
            let r =
                arlight::eval::evaluate_files(&trajectory, &groundtruth, offset, plot.as_deref())?;
            if json {
                out!(
                    "{}",
                    serde_json::to_string_pretty(&r).map_err(|e| Error::Internal(e.to_string()))?
                );
            } else {
                if r.offset_s != 0.0 {
                    out!("ground truth shifted by {:+.4} s", r.offset_s);
                }
                out!("frames {}, matched {}", r.frames, r.matched);
                out!(
                    "ATE  rmse {:.4} m  mean {:.4} m  median {:.4} m  max {:.4} m",
                    r.ate.rmse,
                    r.ate.mean,
                    r.ate.median,
                    r.ate.max
                );
                out!(
                    "RPE over {:.2} s  trans rmse {:.4} m  rot rmse {:.3} deg",
                    r.rpe_1s.interval_s,
                    r.rpe_1s.trans_rmse,
                    r.rpe_1s.rot_rmse_deg
                );
            }
            if let Some(p) = plot {
                out!("plot: {}", p.display());
            }
            Ok(Outcome::Done)
        }
        Command::Bench {
            common,
            frames,
            json,
        } => {
            let config = load_config(&common)?;
            let options = BenchOptions {
                input: common.input,
                frames,
                warmup: BENCH_WARMUP,
                config,
                intrinsics: common.intrinsics,
            };
            let report = arlight::run::bench(&options)?;
            if json {
                out!(
                    "{}",
                    serde_json::to_string_pretty(&report)
                        .map_err(|e| Error::Internal(e.to_string()))?
                );
            } else {
                out!(
                    "{} ({}), {} {}x{}, {} frames after {} warm-up:",
                    report.device.name,
                    report.device.driver,
                    report.input,
                    report.width,
                    report.height,
                    report.frames - report.warmup,
                    report.warmup
                );
                for (name, s) in &report.stages {
                    out!(
                        "  {name:<12} median {:8.3} ms   p10 {:8.3}   p90 {:8.3}",
                        s.median_ms,
                        s.p10_ms,
                        s.p90_ms
                    );
                }
                out!("  {:<12} median {:8.3} ms", "frame", report.frame_median_ms);
                out!(
                    "  tracking: {:.1} Gauss-Newton iterations per frame, {:.1} at full size",
                    report.tracking_iterations_mean,
                    report.tracking_full_iterations_mean
                );
            }
            Ok(Outcome::Done)
        }
    }
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            eprintln!(
                "arlight: expected a command: run, devices, eval, record or bench (arlight --help)"
            );
            return ExitCode::from(2);
        }
        Err(e) if e.use_stderr() => {
            // One line: clap's first paragraph names the values and what was expected (a
            // missing option's name is on the paragraph's next line).
            let text = e.render().to_string();
            let paragraph: Vec<&str> = text
                .lines()
                .map(str::trim)
                .skip_while(|l| l.is_empty())
                .take_while(|l| !l.is_empty())
                .collect();
            let line = paragraph.join(" ");
            let line = line.trim_start_matches("error: ");
            eprintln!(
                "arlight: {}",
                if line.is_empty() {
                    "bad arguments"
                } else {
                    line
                }
            );
            return ExitCode::from(2);
        }
        Err(e) => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
    };
    match run(cli) {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::Interrupted) => ExitCode::from(EXIT_INTERRUPTED),
        Err(e) => {
            eprintln!("arlight: {}", e.to_string().replace('\n', " "));
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
