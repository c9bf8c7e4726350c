//! `--poses FILE`: camera poses that replace tracking.

use std::path::{Path, PathBuf};

use glam::DMat4;

use crate::capture::Capture;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::io::trajectory::Trajectory;

/// Largest gap between two samples of a `--poses` file to interpolate across, seconds.
const MAX_POSE_GAP: f64 = 0.1;
/// How far from a `--poses` sample a frame may lie beyond the file's ends, seconds.
const MAX_POSE_DT: f64 = 0.005;

/// `--poses FILE`: camera poses that replace tracking; the world is the file's frame.
pub(super) struct GivenPoses {
    path: PathBuf,
    trajectory: Trajectory,
    skip_uncovered: bool,
}

impl GivenPoses {
    pub(super) fn open(file: Option<&Path>, config: &Config) -> Result<Option<GivenPoses>> {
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
pub(super) fn frame_pose(
    given: &Option<GivenPoses>,
    frame: &Capture,
) -> Result<Option<Option<DMat4>>> {
    match given {
        Some(g) => Ok(g.pose(frame)?.map(Some)),
        None => Ok(Some(None)),
    }
}
