//! TUM trajectories: `timestamp tx ty tz qx qy qz qw`, one pose per line.
//!
//! - `timestamp` is in seconds (for a tracked run, the depth frame's timestamp).
//! - `tx ty tz` is the camera centre in the world frame, in metres.
//! - `qx qy qz qw` is the unit quaternion of the camera-to-world rotation (Hamilton convention,
//!   scalar last), so a line is the pose `T_wc` (DESIGN.md, Conventions).
//! - Lines starting with `#` are comments; blank lines are allowed. Fields are separated by
//!   white space (commas are accepted too).

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use glam::{DMat4, DQuat, DVec3};

use crate::error::{Error, Result};
use crate::pose::{interpolate, rotation_of};

/// The largest position coordinate a trajectory may hold, metres (geo-referenced ones fit).
pub const MAX_POSITION: f64 = 1e9;

/// How far `|q|` may be from 1 before a quaternion is rejected. Files written with 4 decimals
/// (TUM's ground truth) are off by up to about 2e-4; anything within this tolerance is
/// normalised.
pub const QUAT_NORM_TOLERANCE: f64 = 1e-2;

/// A trajectory: poses `T_wc` (camera to world, metres) at timestamps in seconds, sorted by
/// timestamp, with no two samples at the same timestamp.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// Timestamps in seconds, strictly increasing.
    pub stamps: Vec<f64>,
    /// Camera-to-world poses `T_wc`, one per timestamp.
    pub poses: Vec<DMat4>,
}

impl Trajectory {
    /// Reads a TUM trajectory file.
    ///
    /// Errors ([`Error::File`], naming the file and, where it applies, the 1-based line) when
    /// the file cannot be read, a line does not hold 8 numbers, a number is not finite, a
    /// quaternion is zero or its norm is more than [`QUAT_NORM_TOLERANCE`] from 1, two lines
    /// share a timestamp, or the file holds no pose. Quaternions are normalised; the samples
    /// are sorted by timestamp.
    pub fn read(path: impl AsRef<Path>) -> Result<Trajectory> {
        let path = path.as_ref();
        let text = super::files::read_text(path, super::files::MAX_LIST_BYTES, "a trajectory")?;
        Self::parse(&text, path)
    }

    /// Parses the text of a TUM trajectory; `path` only names the source in errors.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Trajectory> {
        let path = path.as_ref();
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        // (timestamp, pose, line number)
        let mut samples: Vec<(f64, DMat4, usize)> = Vec::new();
        for (index, raw) in text.lines().enumerate() {
            let line_no = index + 1;
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let bad = |what: String| Error::file(path, format!("line {line_no}: {what}"));
            let fields: Vec<&str> = line
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|s| !s.is_empty())
                .collect();
            if fields.len() != 8 {
                return Err(bad(format!(
                    "expected 8 numbers 'timestamp tx ty tz qx qy qz qw', found {} fields",
                    fields.len()
                )));
            }
            let mut v = [0.0f64; 8];
            for (k, field) in fields.iter().enumerate() {
                let x: f64 = field.parse().map_err(|_| {
                    bad(format!(
                        "'{field}' is not a number (expected 'timestamp tx ty tz qx qy qz qw')"
                    ))
                })?;
                if !x.is_finite() {
                    return Err(bad(format!("'{field}' is not a finite number")));
                }
                if (1..4).contains(&k) && x.abs() > MAX_POSITION {
                    return Err(bad(format!(
                        "position '{field}' is beyond {MAX_POSITION:e} m (its squares would overflow the error sums)"
                    )));
                }
                v[k] = x;
            }
            let q = DQuat::from_xyzw(v[4], v[5], v[6], v[7]);
            let norm = q.length();
            if norm == 0.0 {
                return Err(bad("the quaternion qx qy qz qw is zero".into()));
            }
            if (norm - 1.0).abs() > QUAT_NORM_TOLERANCE {
                return Err(bad(format!(
                    "the quaternion qx qy qz qw has norm {norm}, expected a unit quaternion \
                     (within {QUAT_NORM_TOLERANCE})"
                )));
            }
            let pose = DMat4::from_rotation_translation(q / norm, DVec3::new(v[1], v[2], v[3]));
            samples.push((v[0], pose, line_no));
        }
        if samples.is_empty() {
            return Err(Error::file(
                path,
                "holds no pose (expected lines 'timestamp tx ty tz qx qy qz qw')",
            ));
        }
        samples.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in samples.windows(2) {
            if w[0].0 == w[1].0 {
                let (l0, l1) = (w[0].2.min(w[1].2), w[0].2.max(w[1].2));
                return Err(Error::file(
                    path,
                    format!("lines {l0} and {l1} have the same timestamp {}", w[0].0),
                ));
            }
        }
        Ok(Trajectory {
            stamps: samples.iter().map(|s| s.0).collect(),
            poses: samples.iter().map(|s| s.1).collect(),
        })
    }

    /// The number of samples.
    pub fn len(&self) -> usize {
        self.stamps.len()
    }

    /// Whether the trajectory has no sample.
    pub fn is_empty(&self) -> bool {
        self.stamps.is_empty()
    }

    /// The pose `T_wc` at time `t` (seconds).
    ///
    /// - A sample at exactly `t` is returned as it is.
    /// - Otherwise, when `t` lies strictly between two neighbouring samples that are at most
    ///   `max_gap` seconds apart, their poses are interpolated: the translation linearly and
    ///   the rotation by slerp (the shorter way).
    /// - `None` outside `[first, last]`, across a gap longer than `max_gap`, or for a
    ///   non-finite `t`.
    pub fn at(&self, t: f64, max_gap: f64) -> Option<DMat4> {
        if !t.is_finite() || self.stamps.is_empty() {
            return None;
        }
        let first = self.stamps[0];
        let last = *self.stamps.last()?;
        if t < first || t > last {
            return None;
        }
        // First index with stamp >= t.
        let hi = self.stamps.partition_point(|&s| s < t);
        if self.stamps[hi] == t {
            return Some(self.poses[hi]);
        }
        // t > first, so hi >= 1.
        let lo = hi - 1;
        let (t0, t1) = (self.stamps[lo], self.stamps[hi]);
        if t1 - t0 > max_gap {
            return None;
        }
        let s = (t - t0) / (t1 - t0);
        Some(interpolate(&self.poses[lo], &self.poses[hi], s))
    }

    /// The sample nearest in time to `t` (seconds): its index and `|stamp - t|`, when that is
    /// at most `max_dt` seconds. On a tie the earlier sample wins. `None` for a non-finite `t`.
    pub fn nearest(&self, t: f64, max_dt: f64) -> Option<(usize, f64)> {
        if !t.is_finite() || self.stamps.is_empty() {
            return None;
        }
        let hi = self.stamps.partition_point(|&s| s < t);
        let mut best: Option<(usize, f64)> = None;
        for i in [hi.wrapping_sub(1), hi] {
            if let Some(&s) = self.stamps.get(i) {
                let dt = (s - t).abs();
                if best.is_none_or(|(_, b)| dt < b) {
                    best = Some((i, dt));
                }
            }
        }
        best.filter(|&(_, dt)| dt <= max_dt)
    }

    /// The camera centres (translations of `T_wc`), in metres in the world frame.
    pub fn positions(&self) -> Vec<DVec3> {
        self.poses.iter().map(|p| p.w_axis.truncate()).collect()
    }
}

/// One TUM line for pose `T_wc` at `timestamp` (seconds), without the newline: the timestamp
/// with 6 decimals (microseconds), the translation in metres and the quaternion
/// `qx qy qz qw` with 9 decimals. The quaternion is normalised, with `qw >= 0`.
pub fn format_line(timestamp: f64, pose: &DMat4) -> String {
    let t = pose.w_axis.truncate();
    let mut q = rotation_of(pose);
    if q.w < 0.0 {
        q = -q;
    }
    // `+ 0.0` turns -0.0 into 0.0, so that no "-0.000000000" is printed for an exact zero.
    let f = |x: f64| x + 0.0;
    format!(
        "{:.6} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
        f(timestamp),
        f(t.x),
        f(t.y),
        f(t.z),
        f(q.x),
        f(q.y),
        f(q.z),
        f(q.w)
    )
}

/// Writes a TUM trajectory line by line. Each [`TrajectoryWriter::write`] hands its line to
/// the operating system at once (one `write` call, no user-space buffer), so a crash keeps
/// every pose written before it.
#[derive(Debug)]
pub struct TrajectoryWriter {
    file: File,
    path: PathBuf,
}

impl TrajectoryWriter {
    /// Creates (or truncates) `path` and writes the header comment
    /// `# timestamp tx ty tz qx qy qz qw`.
    pub fn create(path: impl AsRef<Path>) -> Result<TrajectoryWriter> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path)
            .map_err(|e| Error::file(&path, format!("cannot create trajectory file: {e}")))?;
        let mut writer = TrajectoryWriter { file, path };
        writer.write_raw("# timestamp tx ty tz qx qy qz qw\n")?;
        Ok(writer)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one line for pose `T_wc` at `timestamp` (seconds) and flushes it. A non-finite
    /// timestamp or pose is an [`Error::Internal`]: the tracker must never produce one.
    pub fn write(&mut self, timestamp: f64, pose: &DMat4) -> Result<()> {
        if !timestamp.is_finite() || !pose.is_finite() {
            return Err(Error::Internal(format!(
                "{}: refusing to write a non-finite pose at timestamp {timestamp}",
                self.path.display()
            )));
        }
        let mut line = format_line(timestamp, pose);
        line.push('\n');
        self.write_raw(&line)
    }

    fn write_raw(&mut self, text: &str) -> Result<()> {
        self.file
            .write_all(text.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|e| Error::file(&self.path, format!("cannot write trajectory: {e}")))
    }
}
