//! Run outputs: report.json (with the run's status), timings.csv and frames.csv (flushed per
//! frame) and trace.json (Chrome trace-event format, opens in Perfetto: GPU stages on one
//! track, host work on another; streamed to disk as the frames go, and closed into valid JSON
//! at the end of any run, an interrupted or failed one too).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::gpu::{DeviceInfo, FrameTimings};
use crate::io::PairingStats;
use crate::stages::keyframes::KeyframeStats;
use crate::stages::lights::Coverage;
use crate::stages::tracking::TrackingResult;

/// Median of `v` (NaN-free); 0 for an empty slice.
pub fn median(v: &[f64]) -> f64 {
    percentile(v, 0.5)
}

/// Mean of `v`; 0 for an empty slice.
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The `q` quantile of `v` by linear interpolation between order statistics.
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    s[lo] + (s[hi] - s[lo]) * (pos - lo as f64)
}

/// Frame counts of `report.json`.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FrameCounts {
    pub depth: usize,
    pub colour: usize,
    pub paired: usize,
    pub unpaired_depth: usize,
    pub unpaired_colour: usize,
    pub processed: usize,
    pub lost: usize,
    pub skipped: usize,
}

impl FrameCounts {
    /// Counts from the source's pairing, before any frame is processed.
    pub fn from_pairing(p: PairingStats) -> Self {
        FrameCounts {
            depth: p.depth,
            colour: p.colour,
            paired: p.paired,
            unpaired_depth: p.unpaired_depth,
            unpaired_colour: p.unpaired_colour,
            ..Default::default()
        }
    }
}

#[derive(Serialize)]
struct StageSummary {
    median_ms: f64,
}

/// Pairs rejected by tracking, summed over the run (the last iteration of each frame).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Rejected {
    pub distance: u64,
    pub angle: u64,
    pub invalid: u64,
}

#[derive(Serialize)]
struct TrackingSummary {
    rejected: Rejected,
}

/// Where a run stands, in `report.json`'s `"status"` (and `"error"`).
#[derive(Clone, Debug, PartialEq)]
pub enum RunStatus {
    /// Written at the start: a report that still says this is from a run that did not end
    /// (killed, or still going).
    Running,
    Complete,
    /// Stopped by SIGINT or SIGTERM; the outputs hold the frames processed until then.
    Interrupted,
    /// Stopped by an error (its one line).
    Error(String),
}

impl RunStatus {
    /// The `"status"` value.
    pub fn name(&self) -> &'static str {
        match self {
            RunStatus::Running => "running",
            RunStatus::Complete => "complete",
            RunStatus::Interrupted => "interrupted",
            RunStatus::Error(_) => "error",
        }
    }

    fn error(&self) -> Option<&str> {
        match self {
            RunStatus::Error(e) => Some(e),
            _ => None,
        }
    }
}

/// Every file and folder `arlight run` writes into its `--out` folder: the ones cleared at the
/// start of a run (nothing else there is touched).
pub const RUN_OUTPUTS: &[&str] = &[
    "report.json",
    "frames.csv",
    "timings.csv",
    "trace.json",
    "lights.json",
    "trajectory.txt",
    "keyframes.txt",
    "groundtruth.txt",
    "scene.json",
    "envbox",
    "depth",
    "composite",
    "stereo",
    "views",
];

/// Removes the outputs of an earlier run from `out` ([`RUN_OUTPUTS`] and the temporary files
/// of [`write_json`]), so that none of them can be read as this run's.
pub fn clear_outputs(out: &Path) -> Result<()> {
    for name in RUN_OUTPUTS {
        let path = out.join(name);
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        let removed = if meta.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        removed.map_err(|e| {
            Error::file(
                &path,
                format!("cannot remove the earlier run's output: {e}"),
            )
        })?;
        let tmp = temp_path(&path);
        if tmp.is_file() {
            let _ = std::fs::remove_file(tmp);
        }
    }
    Ok(())
}

/// Writes a report.json holding only `status` and `input`: the report of a run before its
/// outputs start (at the start, and after an error before them).
pub fn write_bare_report(out: &Path, input: &str, status: &RunStatus) -> Result<()> {
    let mut report = serde_json::json!({"status": status.name(), "input": input});
    if let Some(e) = status.error() {
        report["error"] = e.into();
    }
    write_json(&out.join("report.json"), &report)
}

#[derive(Serialize)]
struct Report<'a> {
    status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<&'a str>,
    input: &'a str,
    device: &'a DeviceInfo,
    frames: &'a FrameCounts,
    stages: BTreeMap<&'static str, StageSummary>,
    tracking: TrackingSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    keyframes: Option<KeyframeStats>,
    lights: usize,
    coverage: &'a BTreeMap<String, &'a Coverage>,
    #[serde(flatten)]
    sections: &'a BTreeMap<&'static str, serde_json::Value>,
}

/// trace.json, streamed: the header now, one event per line as they come (flushed with each
/// frame), the closing brackets at [`TraceWriter::close`].
struct TraceWriter {
    path: PathBuf,
    file: BufWriter<File>,
}

impl TraceWriter {
    fn create(path: PathBuf) -> Result<TraceWriter> {
        let file =
            File::create(&path).map_err(|e| Error::file(&path, format!("cannot create: {e}")))?;
        let mut t = TraceWriter {
            path,
            file: BufWriter::new(file),
        };
        t.write_raw("{\"displayTimeUnit\": \"ms\", \"traceEvents\": [\n")?;
        let tracks = [(1, "GPU stages"), (2, "host")];
        for (k, (tid, name)) in tracks.iter().enumerate() {
            let event = serde_json::json!({"name": "thread_name", "ph": "M", "pid": 1, "tid": tid, "args": {"name": name}});
            t.write_raw(&format!("{}{event}", if k == 0 { "" } else { ",\n" }))?;
        }
        Ok(t)
    }

    fn event(&mut self, name: &str, track: u32, start_us: f64, dur_us: f64) -> Result<()> {
        let event = serde_json::json!({"name": name, "ph": "X", "pid": 1, "tid": track, "ts": start_us, "dur": dur_us});
        self.write_raw(&format!(",\n{event}"))
    }

    fn write_raw(&mut self, text: &str) -> Result<()> {
        self.file
            .write_all(text.as_bytes())
            .map_err(|e| Error::file(&self.path, format!("cannot write: {e}")))
    }

    fn flush(&mut self) -> Result<()> {
        self.file
            .flush()
            .map_err(|e| Error::file(&self.path, format!("cannot write: {e}")))
    }

    fn close(&mut self) -> Result<()> {
        self.write_raw("\n]}\n")?;
        self.flush()
    }
}

/// A run's outputs in its `--out` folder: report.json, timings.csv, frames.csv and trace.json,
/// written as the frames go.
pub struct RunOutputs {
    out: PathBuf,
    timings_csv: BufWriter<File>,
    frames_csv: BufWriter<File>,
    per_stage: BTreeMap<&'static str, Vec<f64>>,
    trace: TraceWriter,
    /// A host span that failed to reach trace.json (reported with the next frame).
    trace_error: Option<Error>,
    start: std::time::Instant,
    rejected: Rejected,
    /// Sections report.json gains from the parts of a run that have one (`"present"`).
    sections: BTreeMap<&'static str, serde_json::Value>,
    keyframes: Option<KeyframeStats>,
}

impl RunOutputs {
    /// Starts the outputs in `out` (timings.csv, frames.csv and trace.json get their headers
    /// now). The caller has cleared the earlier run's ([`clear_outputs`]).
    pub fn new(out: &Path) -> Result<Self> {
        let path = out.join("timings.csv");
        let file =
            File::create(&path).map_err(|e| Error::file(&path, format!("cannot create: {e}")))?;
        let mut timings_csv = BufWriter::new(file);
        writeln!(timings_csv, "frame,stage,gpu_ms")
            .map_err(|e| Error::file(&path, e.to_string()))?;
        let path = out.join("frames.csv");
        let file =
            File::create(&path).map_err(|e| Error::file(&path, format!("cannot create: {e}")))?;
        let mut frames_csv = BufWriter::new(file);
        writeln!(
            frames_csv,
            "frame,timestamp,state,inlier_share,residual,condition,signal_condition,coverage,lights,keyframe"
        )
        .map_err(|e| Error::file(&path, e.to_string()))?;
        Ok(RunOutputs {
            out: out.to_path_buf(),
            timings_csv,
            frames_csv,
            per_stage: BTreeMap::new(),
            trace: TraceWriter::create(out.join("trace.json"))?,
            trace_error: None,
            start: std::time::Instant::now(),
            rejected: Rejected::default(),
            sections: BTreeMap::new(),
            keyframes: None,
        })
    }

    /// Microseconds since the run started (host clock, for the trace's host track).
    pub fn now_us(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * 1e6
    }

    /// A span of host work (`name`) from `start_us` to now, on the trace's host track.
    pub fn host_span(&mut self, name: &str, start_us: f64) {
        let end = self.now_us();
        if let Err(e) = self.trace.event(name, 2, start_us, end - start_us) {
            self.trace_error.get_or_insert(e);
        }
    }

    /// Records frame `index`'s GPU timings; `submit_us` is when its work was submitted.
    pub fn frame(&mut self, index: usize, timings: &FrameTimings, submit_us: f64) -> Result<()> {
        let path = self.out.join("timings.csv");
        for (stage, ms) in timings.per_stage() {
            writeln!(self.timings_csv, "{index},{stage},{ms:.6}")
                .map_err(|e| Error::file(&path, e.to_string()))?;
            self.per_stage.entry(stage).or_default().push(ms);
        }
        self.timings_csv
            .flush()
            .map_err(|e| Error::file(&path, e.to_string()))?;
        if let Some(e) = self.trace_error.take() {
            return Err(e);
        }
        for s in &timings.scopes {
            self.trace.event(
                s.name,
                1,
                submit_us + s.start_ns / 1e3,
                (s.end_ns - s.start_ns) / 1e3,
            )?;
        }
        self.trace.flush()
    }

    /// One row of frames.csv (flushed): the state (ok, lost or given), the tracking health
    /// (empty where the frame was not tracked against a model), and the coverage (the mean over
    /// objects) and the lights the frame's shading and shadows used. Also adds the frame's
    /// rejections to the run's totals.
    pub fn frame_row(
        &mut self,
        index: usize,
        timestamp: f64,
        t: &TrackingResult,
        coverage: f64,
        lights: usize,
    ) -> Result<()> {
        // A value that is not finite (the condition of a lost frame's singular system) is left
        // empty, as a missing one.
        let finite = |x: f64| {
            if x.is_finite() {
                format!("{x:.6e}")
            } else {
                String::new()
            }
        };
        let health = match &t.health {
            Some(h) => {
                self.rejected.distance += h.rejected_distance;
                self.rejected.angle += h.rejected_angle;
                self.rejected.invalid += h.rejected_invalid;
                format!(
                    "{:.6},{},{},{}",
                    h.inlier_share,
                    finite(h.residual),
                    finite(h.condition),
                    h.signal_condition.map(finite).unwrap_or_default()
                )
            }
            None => ",,,".to_string(),
        };
        let path = self.out.join("frames.csv");
        let keyframe = t.keyframe.map_or(String::new(), |k| k.to_string());
        writeln!(
            self.frames_csv,
            "{index},{timestamp:.6},{},{health},{coverage:.6},{lights},{keyframe}",
            t.state.name()
        )
        .and_then(|()| self.frames_csv.flush())
        .map_err(|e| Error::file(&path, e.to_string()))
    }

    /// Adds the section `name` to report.json (written by [`RunOutputs::finish`]).
    pub fn section(&mut self, name: &'static str, value: serde_json::Value) {
        self.sections.insert(name, value);
    }

    /// The keyframes' figures for report.json (set before [`RunOutputs::finish`]).
    pub fn set_keyframes(&mut self, stats: KeyframeStats) {
        self.keyframes = Some(stats);
    }

    /// Per-stage GPU ms of every frame so far.
    pub fn per_stage(&self) -> &BTreeMap<&'static str, Vec<f64>> {
        &self.per_stage
    }

    /// Closes trace.json and writes report.json with `status` (both whatever the status).
    pub fn finish(
        &mut self,
        status: &RunStatus,
        input: &str,
        device: &DeviceInfo,
        frames: &FrameCounts,
        lights: usize,
        coverage: &BTreeMap<String, &Coverage>,
    ) -> Result<()> {
        let trace = self.trace.close();
        let stages = self
            .per_stage
            .iter()
            .map(|(k, v)| {
                (
                    *k,
                    StageSummary {
                        median_ms: median(v),
                    },
                )
            })
            .collect();
        let report = Report {
            status: status.name(),
            error: status.error(),
            input,
            device,
            frames,
            stages,
            tracking: TrackingSummary {
                rejected: self.rejected,
            },
            keyframes: self.keyframes,
            lights,
            coverage,
            sections: &self.sections,
        };
        write_json(&self.out.join("report.json"), &report)?;
        trace
    }
}

/// The process's resident set in MB (10^6 bytes), from `/proc/self/status`: its peak
/// (`VmHWM`) and its current size (`VmRSS`); `None` where the file or the line is missing
/// (not Linux).
pub fn rss_mb() -> Option<(f64, f64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb = |key: &str| -> Option<f64> {
        let line = status.lines().find(|l| l.starts_with(key))?;
        line[key.len()..]
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()
    };
    // kB -> MB, to 0.1 MB.
    let mb = |kb: f64| (kb / 100.0).round() / 10.0;
    Some((mb(kb("VmHWM:")?), mb(kb("VmRSS:")?)))
}

/// The temporary file [`write_json`] writes before renaming it to `path`.
fn temp_path(path: &Path) -> PathBuf {
    let mut name = std::ffi::OsString::from(".");
    name.push(path.file_name().unwrap_or_default());
    name.push(".tmp");
    path.with_file_name(name)
}

/// Writes `value` as pretty JSON to `path`, through a temporary file beside it and a rename,
/// so that `path` holds either its earlier contents or all of the new ones (never a part, as
/// a full disk would leave).
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::Internal(e.to_string()))?;
    let tmp = temp_path(path);
    let written = File::create(&tmp).and_then(|mut f| {
        f.write_all(text.as_bytes())?;
        f.write_all(b"\n")?;
        f.sync_all()
    });
    match written.and_then(|()| std::fs::rename(&tmp, path)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(Error::file(path, format!("cannot write: {e}")))
        }
    }
}
