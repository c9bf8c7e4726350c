//! Run outputs: report.json, timings.csv (flushed per frame) and trace.json (Chrome
//! trace-event format, opens in Perfetto: GPU stages on one track, host work on another).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::gpu::{DeviceInfo, FrameTimings};
use crate::io::PairingStats;
use crate::stages::lights::Coverage;
use crate::stages::tracking::TrackingResult;

/// Median of `v` (NaN-free); 0 for an empty slice.
pub fn median(v: &[f64]) -> f64 {
    percentile(v, 0.5)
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

#[derive(Serialize)]
struct Report<'a> {
    input: &'a str,
    device: &'a DeviceInfo,
    frames: &'a FrameCounts,
    stages: BTreeMap<&'static str, StageSummary>,
    tracking: TrackingSummary,
    lights: usize,
    coverage: &'a BTreeMap<String, &'a Coverage>,
}

struct TraceEvent {
    name: String,
    track: u32,
    start_us: f64,
    dur_us: f64,
}

/// Collects a run's timings and writes its reports.
pub struct RunRecorder {
    out: PathBuf,
    timings_csv: BufWriter<File>,
    frames_csv: BufWriter<File>,
    per_stage: BTreeMap<&'static str, Vec<f64>>,
    trace: Vec<TraceEvent>,
    start: std::time::Instant,
    rejected: Rejected,
}

impl RunRecorder {
    /// Starts the reports in `out` (timings.csv gets its header now).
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
            "frame,timestamp,state,inlier_share,residual,condition,coverage"
        )
        .map_err(|e| Error::file(&path, e.to_string()))?;
        Ok(RunRecorder {
            out: out.to_path_buf(),
            timings_csv,
            frames_csv,
            per_stage: BTreeMap::new(),
            trace: Vec::new(),
            start: std::time::Instant::now(),
            rejected: Rejected::default(),
        })
    }

    /// Microseconds since the run started (host clock, for the trace's host track).
    pub fn now_us(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * 1e6
    }

    /// A span of host work (`name`) from `start_us` to now, on the trace's host track.
    pub fn host_span(&mut self, name: &str, start_us: f64) {
        let end = self.now_us();
        self.trace.push(TraceEvent {
            name: name.to_string(),
            track: 2,
            start_us,
            dur_us: end - start_us,
        });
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
        for s in &timings.scopes {
            self.trace.push(TraceEvent {
                name: s.name.to_string(),
                track: 1,
                start_us: submit_us + s.start_ns / 1e3,
                dur_us: (s.end_ns - s.start_ns) / 1e3,
            });
        }
        Ok(())
    }

    /// One row of frames.csv (flushed): the state (ok, lost or given), the tracking health
    /// (empty where the frame was not tracked against a model), and the coverage (the mean over
    /// objects). Also adds the frame's rejections to the run's totals.
    pub fn frame_row(
        &mut self,
        index: usize,
        timestamp: f64,
        t: &TrackingResult,
        coverage: f64,
    ) -> Result<()> {
        let health = match &t.health {
            Some(h) => {
                self.rejected.distance += h.rejected_distance;
                self.rejected.angle += h.rejected_angle;
                self.rejected.invalid += h.rejected_invalid;
                format!(
                    "{:.6},{:.6e},{:.6e}",
                    h.inlier_share, h.residual, h.condition
                )
            }
            None => ",,".to_string(),
        };
        let path = self.out.join("frames.csv");
        writeln!(
            self.frames_csv,
            "{index},{timestamp:.6},{},{health},{coverage:.6}",
            t.state.name()
        )
        .and_then(|()| self.frames_csv.flush())
        .map_err(|e| Error::file(&path, e.to_string()))
    }

    /// Per-stage GPU ms of every frame so far.
    pub fn per_stage(&self) -> &BTreeMap<&'static str, Vec<f64>> {
        &self.per_stage
    }

    /// Writes report.json and trace.json.
    pub fn finish(
        &self,
        input: &str,
        device: &DeviceInfo,
        frames: &FrameCounts,
        lights: usize,
        coverage: &BTreeMap<String, &Coverage>,
    ) -> Result<()> {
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
            input,
            device,
            frames,
            stages,
            tracking: TrackingSummary {
                rejected: self.rejected,
            },
            lights,
            coverage,
        };
        write_json(&self.out.join("report.json"), &report)?;
        let events: Vec<serde_json::Value> = [(1, "GPU stages"), (2, "host")]
            .iter()
            .map(|(tid, name)| serde_json::json!({"name": "thread_name", "ph": "M", "pid": 1, "tid": tid, "args": {"name": name}}))
            .chain(self.trace.iter().map(|e| {
                serde_json::json!({"name": e.name, "ph": "X", "pid": 1, "tid": e.track, "ts": e.start_us, "dur": e.dur_us})
            }))
            .collect();
        write_json(
            &self.out.join("trace.json"),
            &serde_json::json!({ "traceEvents": events, "displayTimeUnit": "ms" }),
        )
    }
}

/// Writes `value` as pretty JSON to `path`.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::Internal(e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| Error::file(path, format!("cannot write: {e}")))
}
