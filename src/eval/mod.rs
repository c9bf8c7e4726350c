//! `arlight eval`: absolute trajectory error (ATE) and relative pose error (RPE) of an estimated
//! trajectory against ground truth, as TUM's `evaluate_ate.py` and `evaluate_rpe.py` define
//! them, and a PNG plot of both trajectories and of the ATE over time.
//!
//! - **Association** ([`associate`]): as TUM's `associate.py` with `max_difference` 0.02 s:
//!   every (estimate, ground truth) pair with `|dt| < 20 ms` is a candidate, and the
//!   candidates are taken greedily by the smallest `|dt|`, each sample at most once. No time
//!   offset by default; `--offset` adds one to the ground truth's timestamps, as
//!   `evaluate_ate.py --offset` does (to study a sensor's latency against the motion capture).
//! - **ATE**: the matched estimated positions are aligned rigidly (rotation and translation, no
//!   scale: Horn's closed form, [`align`]) onto the ground-truth positions; the statistics are
//!   those of the remaining position residuals, in metres. DESIGN.md: a tracked run's world is
//!   the first camera's frame, so the alignment is what makes it comparable.
//! - **RPE over 1 s**: for each matched frame i, the matched frame j whose timestamp is nearest
//!   to `t_i + 1 s` (pairs whose target lies past the last matched frame are skipped); the
//!   error is `E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)` with ground truth `Q` and estimate `P` (both
//!   `T_wc`); the translational error is `|t(E)|` in metres, the rotational error the angle of
//!   `R(E)`, reported in degrees. When the matched frames span less than 1 s, the longest span
//!   they have is used instead, with a warning; `rpe_1s.interval_s` says which.
//!   This `E` is the definition of Sturm et al. (IROS 2012, eq. 2). TUM's `evaluate_rpe.py`
//!   script computes `(P_i^-1 P_j) (Q_i^-1 Q_j)^-1` instead, which has the same rotation angle
//!   but a translation that differs when the rotation is wrong; it also pairs frames with
//!   ground truth by nearest timestamp within twice the ground truth's period rather than by
//!   the 20 ms association used here.
//! - Lost frames count too: the tracker writes their held poses (DESIGN.md).

use std::path::Path;

use glam::{DMat3, DMat4, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::trajectory::Trajectory;
use crate::pose::{self, rigid, rigid_inverse, rotation_angle};

mod plot;
pub use plot::{plot, ATE_COLOUR, EST_COLOUR, GT_COLOUR, PLOT_HEIGHT, PLOT_WIDTH};

/// The largest timestamp difference, in seconds, at which an estimated pose is matched to a
/// ground-truth pose (strictly less than this, as TUM's `associate.py`).
pub const MAX_MATCH_DT: f64 = 0.02;

/// The nominal RPE interval, in seconds.
pub const RPE_INTERVAL: f64 = 1.0;

/// The fewest matched frames `evaluate` accepts.
pub const MIN_MATCHED: usize = 3;

/// Summary statistics of a set of non-negative errors, in metres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Root mean square.
    pub rmse: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Median (the mean of the two middle values for an even count).
    pub median: f64,
    /// Maximum.
    pub max: f64,
}

impl Stats {
    /// The statistics of `errors`; all zero for an empty slice.
    pub fn of(errors: &[f64]) -> Stats {
        if errors.is_empty() {
            return Stats::default();
        }
        let n = errors.len() as f64;
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let m = sorted.len();
        let median = if m % 2 == 1 {
            sorted[m / 2]
        } else {
            0.5 * (sorted[m / 2 - 1] + sorted[m / 2])
        };
        Stats {
            rmse: (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
            mean: errors.iter().sum::<f64>() / n,
            median,
            max: sorted[m - 1],
        }
    }
}

/// The relative pose error over [`RPE_INTERVAL`] (or the shorter `interval_s`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Rpe {
    /// RMSE of the translational error `|t(E)|`, in metres.
    pub trans_rmse: f64,
    /// RMSE of the rotational error, the angle of `R(E)`, in degrees.
    pub rot_rmse_deg: f64,
    /// The interval the pairs were chosen for, in seconds: 1.0, or the matched frames' whole
    /// span when that is shorter.
    pub interval_s: f64,
    /// How many pairs the RMSEs are over (not in the JSON).
    #[serde(skip)]
    pub pairs: usize,
}

/// What `arlight eval --json` prints:
/// `{ "frames", "matched", "ate": { "rmse", "mean", "median", "max" },
///    "rpe_1s": { "trans_rmse", "rot_rmse_deg", "interval_s" } }`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// The number of estimated poses.
    pub frames: usize,
    /// How many of them were matched to ground truth.
    pub matched: usize,
    /// Position residuals after rigid alignment, in metres.
    pub ate: Stats,
    /// Relative pose error over 1 s.
    pub rpe_1s: Rpe,
    /// The offset added to the ground truth's timestamps before matching, in seconds (in the
    /// JSON only when not 0, so that the default report keeps DESIGN.md's keys).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub offset_s: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Matches estimated samples to ground-truth samples by timestamp, as TUM's `associate.py`:
/// the candidates are all pairs with `|t_est - t_gt| < max_dt` (seconds), taken greedily by
/// the smallest difference (ties by ground-truth then estimated timestamp), each sample used
/// at most once. Returns `(est index, gt index)` pairs sorted by the estimated index. Both
/// trajectories must be sorted by timestamp (as [`Trajectory::read`] leaves them).
pub fn associate(est: &Trajectory, gt: &Trajectory, max_dt: f64) -> Vec<(usize, usize)> {
    let mut matches: Vec<(usize, usize)> =
        crate::io::pairing::associate(&gt.stamps, &est.stamps, max_dt)
            .into_iter()
            .map(|(j, i)| (i, j))
            .collect();
    matches.sort_unstable();
    matches
}

/// The rigid transform `T` (rotation and translation, no scale) that minimises
/// `sum |T est_i - gt_i|^2`: Horn's closed-form absolute orientation with unit quaternions
/// (the top eigenvector of his symmetric 4x4 matrix, by Jacobi iterations). The result is
/// always a proper rotation (never a reflection). Positions are in metres; `T` maps the
/// estimate's world frame into the ground truth's.
///
/// Uses the first `min(len)` points of each slice; fewer than one point gives the identity.
/// For collinear points the rotation about their line is arbitrary (any such rotation is
/// optimal).
pub fn align(est_positions: &[DVec3], gt_positions: &[DVec3]) -> DMat4 {
    let n = est_positions.len().min(gt_positions.len());
    if n == 0 {
        return DMat4::IDENTITY;
    }
    let (a, b) = (&est_positions[..n], &gt_positions[..n]);
    let mean = |p: &[DVec3]| p.iter().fold(DVec3::ZERO, |s, &x| s + x) / n as f64;
    let (ma, mb) = (mean(a), mean(b));
    // s[r][c] = sum (a - ma)_r (b - mb)_c
    let mut s = [[0.0f64; 3]; 3];
    for (pa, pb) in a.iter().zip(b) {
        let (da, db) = ((*pa - ma).to_array(), (*pb - mb).to_array());
        for r in 0..3 {
            for c in 0..3 {
                s[r][c] += da[r] * db[c];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let m = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (values, vectors) = pose::symmetric_eigen(m);
    let mut best = 0;
    for k in 1..4 {
        if values[k] > values[best] {
            best = k;
        }
    }
    let v = [
        vectors[0][best],
        vectors[1][best],
        vectors[2][best],
        vectors[3][best],
    ];
    // Horn's quaternion is (q0, qx, qy, qz), scalar first.
    let q = DQuat::from_xyzw(v[1], v[2], v[3], v[0]);
    let q = if q.length() > 0.0 {
        q.normalize()
    } else {
        DQuat::IDENTITY
    };
    let r = DMat3::from_quat(q);
    let t = mb - r * ma;
    rigid(r, t)
}

/// Everything `evaluate` derives, kept for the plot.
struct Evaluation {
    report: EvalReport,
    /// (est index, gt index), sorted by est index.
    matches: Vec<(usize, usize)>,
    /// Maps the estimate's world into the ground truth's.
    alignment: DMat4,
    /// ATE residual per match, in metres.
    errors: Vec<f64>,
}

fn check_sorted(traj: &Trajectory, which: &str) -> Result<()> {
    if traj.stamps.len() != traj.poses.len() {
        return Err(Error::input(format!(
            "the {which} trajectory has {} timestamps but {} poses",
            traj.stamps.len(),
            traj.poses.len()
        )));
    }
    if traj.stamps.iter().any(|t| !t.is_finite()) || traj.poses.iter().any(|p| !p.is_finite()) {
        return Err(Error::input(format!(
            "the {which} trajectory holds a non-finite value"
        )));
    }
    if traj.stamps.windows(2).any(|w| w[0] >= w[1]) {
        return Err(Error::input(format!(
            "the {which} trajectory's timestamps are not strictly increasing"
        )));
    }
    Ok(())
}

fn time_range(traj: &Trajectory) -> String {
    match (traj.stamps.first(), traj.stamps.last()) {
        (Some(a), Some(b)) => format!("{} poses, {a:.6}..{b:.6} s", traj.len()),
        _ => "no poses".into(),
    }
}

fn run_evaluation(est: &Trajectory, gt: &Trajectory) -> Result<Evaluation> {
    check_sorted(est, "estimated")?;
    check_sorted(gt, "ground-truth")?;
    let matches = associate(est, gt, MAX_MATCH_DT);
    if matches.len() < MIN_MATCHED {
        return Err(Error::input(format!(
            "only {} estimated poses match ground truth within {} ms (need at least {MIN_MATCHED}); \
             estimate: {}; ground truth: {}",
            matches.len(),
            MAX_MATCH_DT * 1e3,
            time_range(est),
            time_range(gt)
        )));
    }
    // ATE.
    let pe: Vec<DVec3> = matches
        .iter()
        .map(|&(i, _)| est.poses[i].w_axis.truncate())
        .collect();
    let pg: Vec<DVec3> = matches
        .iter()
        .map(|&(_, j)| gt.poses[j].w_axis.truncate())
        .collect();
    let alignment = align(&pe, &pg);
    let errors: Vec<f64> = pe
        .iter()
        .zip(&pg)
        .map(|(a, b)| (alignment.transform_point3(*a) - *b).length())
        .collect();
    let ate = Stats::of(&errors);

    // RPE.
    let te: Vec<f64> = matches.iter().map(|&(i, _)| est.stamps[i]).collect();
    let span = te[te.len() - 1] - te[0];
    let mut interval = RPE_INTERVAL;
    if span < RPE_INTERVAL {
        log::warn!(
            "the matched frames span only {span:.3} s: RPE is over {span:.3} s instead of {RPE_INTERVAL} s"
        );
        interval = span;
    }
    let last = te[te.len() - 1];
    let (mut sum_t2, mut sum_r2, mut pairs) = (0.0f64, 0.0f64, 0usize);
    for k in 0..te.len() {
        let target = te[k] + interval;
        if target > last + 1e-9 {
            continue;
        }
        let hi = te.partition_point(|&s| s < target).min(te.len() - 1);
        let j = if hi > 0 && (te[hi - 1] - target).abs() <= (te[hi] - target).abs() {
            hi - 1
        } else {
            hi
        };
        if j <= k {
            continue;
        }
        let (ei, gi) = matches[k];
        let (ej, gj) = matches[j];
        let p_rel = rigid_inverse(&est.poses[ei]) * est.poses[ej];
        let q_rel = rigid_inverse(&gt.poses[gi]) * gt.poses[gj];
        let e = rigid_inverse(&q_rel) * p_rel;
        let trans = e.w_axis.truncate().length();
        let rot = rotation_angle(&e);
        sum_t2 += trans * trans;
        sum_r2 += rot * rot;
        pairs += 1;
    }
    let rpe = if pairs == 0 {
        log::warn!("no frame pair spans {interval:.3} s: RPE is reported as 0");
        Rpe {
            trans_rmse: 0.0,
            rot_rmse_deg: 0.0,
            interval_s: interval,
            pairs: 0,
        }
    } else {
        Rpe {
            trans_rmse: (sum_t2 / pairs as f64).sqrt(),
            rot_rmse_deg: (sum_r2 / pairs as f64).sqrt().to_degrees(),
            interval_s: interval,
            pairs,
        }
    };
    Ok(Evaluation {
        report: EvalReport {
            frames: est.len(),
            matched: matches.len(),
            ate,
            rpe_1s: rpe,
            offset_s: 0.0,
        },
        matches,
        alignment,
        errors,
    })
}

/// ATE and RPE of `est` against `gt` (both `T_wc`, timestamps in seconds, sorted). Errors
/// with [`Error::Input`] when fewer than [`MIN_MATCHED`] poses match, or a trajectory is not
/// sorted or holds a non-finite value.
pub fn evaluate(est: &Trajectory, gt: &Trajectory) -> Result<EvalReport> {
    Ok(run_evaluation(est, gt)?.report)
}

/// Reads both TUM files, adds `offset_s` seconds to the ground truth's timestamps, evaluates
/// them, and writes the plot to `plot_path` when given. Errors name the files.
pub fn evaluate_files(
    est_path: &Path,
    gt_path: &Path,
    offset_s: f64,
    plot_path: Option<&Path>,
) -> Result<EvalReport> {
    if !offset_s.is_finite() || offset_s.abs() > 1.0 {
        return Err(Error::input(format!(
            "--offset {offset_s}: expected a time offset in seconds within [-1, 1]"
        )));
    }
    let est = Trajectory::read(est_path)?;
    let mut gt = Trajectory::read(gt_path)?;
    for s in &mut gt.stamps {
        *s += offset_s;
    }
    let evaluation = run_evaluation(&est, &gt).map_err(|e| match e {
        Error::Input(msg) => Error::input(format!(
            "{} against {}: {msg}",
            est_path.display(),
            gt_path.display()
        )),
        other => other,
    })?;
    if let Some(path) = plot_path {
        plot::draw(&est, &gt, &evaluation, path)?;
    }
    Ok(EvalReport {
        offset_s,
        ..evaluation.report
    })
}

// ---------------------------------------------------------------------------------------------
// The plot.
