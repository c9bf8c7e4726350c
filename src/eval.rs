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
use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::trajectory::Trajectory;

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
    let mut m = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (values, vectors) = jacobi_eigen4(&mut m);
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

/// Eigen decomposition of a symmetric 4x4 matrix by cyclic Jacobi rotations. Returns the
/// eigenvalues and the matrix whose columns are the matching unit eigenvectors. `m` is
/// destroyed.
fn jacobi_eigen4(m: &mut [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0f64; 4]; 4];
    for (k, row) in v.iter_mut().enumerate() {
        row[k] = 1.0;
    }
    let scale: f64 = m.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _sweep in 0..64 {
        let off: f64 = (0..4)
            .flat_map(|p| (0..4).filter(move |&q| q != p).map(move |q| (p, q)))
            .map(|(p, q)| m[p][q] * m[p][q])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-300 || off <= 1e-18 * scale {
            break;
        }
        for p in 0..3 {
            for q in (p + 1)..4 {
                let apq = m[p][q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (m[q][q] - m[p][p]) / (2.0 * apq);
                // The smaller root of t^2 + 2 theta t - 1 = 0 (signum(0) is 1 here).
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // m <- J^T m J, with J the rotation in the (p, q) plane.
                for row in m.iter_mut() {
                    let (mkp, mkq) = (row[p], row[q]);
                    row[p] = c * mkp - s * mkq;
                    row[q] = s * mkp + c * mkq;
                }
                let (row_p, row_q) = (m[p], m[q]);
                for k in 0..4 {
                    m[p][k] = c * row_p[k] - s * row_q[k];
                    m[q][k] = s * row_p[k] + c * row_q[k];
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ([m[0][0], m[1][1], m[2][2], m[3][3]], v)
}

/// The angle of the rotation block of a rigid transform, in radians, in [0, pi]. Computed
/// with atan2 of the sine and cosine, so that it stays accurate near 0.
pub fn rotation_angle(m: &DMat4) -> f64 {
    let r = DMat3::from_mat4(*m);
    let cos = 0.5 * (r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0);
    // The axis vector (R32 - R23, R13 - R31, R21 - R12) / 2 has length sin(angle).
    let axis = DVec3::new(
        r.y_axis.z - r.z_axis.y,
        r.z_axis.x - r.x_axis.z,
        r.x_axis.y - r.y_axis.x,
    ) * 0.5;
    axis.length().atan2(cos)
}

/// The 4x4 transform with rotation block `r` and translation `t`.
fn rigid(r: DMat3, t: DVec3) -> DMat4 {
    let mut m = DMat4::from_mat3(r);
    m.w_axis = t.extend(1.0);
    m
}

/// The inverse of a rigid transform (rotation transposed), exact to rounding.
fn rigid_inverse(m: &DMat4) -> DMat4 {
    let r = DMat3::from_mat4(*m).transpose();
    rigid(r, -(r * m.w_axis.truncate()))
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
        draw(&est, &gt, &evaluation, path)?;
    }
    Ok(EvalReport {
        offset_s,
        ..evaluation.report
    })
}

// ---------------------------------------------------------------------------------------------
// The plot.

/// The plot's size in pixels.
pub const PLOT_WIDTH: u32 = 1200;
/// The plot's size in pixels.
pub const PLOT_HEIGHT: u32 = 800;

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];
const GREY: [u8; 3] = [150, 150, 150];
/// Ground truth.
pub const GT_COLOUR: [u8; 3] = [31, 119, 180];
/// The aligned estimate.
pub const EST_COLOUR: [u8; 3] = [255, 127, 14];
/// The ATE curve.
pub const ATE_COLOUR: [u8; 3] = [214, 39, 40];

/// Writes a PNG of [`PLOT_WIDTH`] x [`PLOT_HEIGHT`] pixels to `path`: a top view (x right, z
/// up) and a side view (x right, y up) of the ground truth (blue) and of the rigidly aligned
/// estimate (orange), each at equal scale on both axes and labelled with its ranges in metres,
/// and below them the ATE residual (red, metres) over time since the first matched frame
/// (seconds), with its RMSE as a grey line. `report` supplies the figures in the title.
pub fn plot(est: &Trajectory, gt: &Trajectory, report: &EvalReport, path: &Path) -> Result<()> {
    let mut evaluation = run_evaluation(est, gt)?;
    evaluation.report = *report;
    draw(est, gt, &evaluation, path)
}

/// A rectangle of pixels: x0..x1, y0..y1 (exclusive ends).
#[derive(Clone, Copy)]
struct Rect {
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
}

impl Rect {
    fn w(&self) -> f64 {
        (self.x1 - self.x0) as f64
    }
    fn h(&self) -> f64 {
        (self.y1 - self.y0) as f64
    }
}

struct Canvas {
    img: RgbImage,
    /// Scratch coverage, one per pixel, for the polyline being drawn.
    cover: Vec<f32>,
}

impl Canvas {
    fn new(w: u32, h: u32) -> Canvas {
        Canvas {
            img: RgbImage::from_pixel(w, h, Rgb(WHITE)),
            cover: vec![0.0; (w * h) as usize],
        }
    }

    fn blend(&mut self, x: i64, y: i64, colour: [u8; 3], alpha: f32) {
        if x < 0 || y < 0 || x >= self.img.width() as i64 || y >= self.img.height() as i64 {
            return;
        }
        let p = self.img.get_pixel_mut(x as u32, y as u32);
        for (dst, &src) in p.0.iter_mut().zip(&colour) {
            let v = *dst as f32 * (1.0 - alpha) + src as f32 * alpha;
            *dst = v.round().clamp(0.0, 255.0) as u8;
        }
    }

    fn fill(&mut self, r: Rect, colour: [u8; 3]) {
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                self.blend(x, y, colour, 1.0);
            }
        }
    }

    /// A one-pixel rectangle outline.
    fn frame(&mut self, r: Rect, colour: [u8; 3]) {
        for x in r.x0..r.x1 {
            self.blend(x, r.y0, colour, 1.0);
            self.blend(x, r.y1 - 1, colour, 1.0);
        }
        for y in r.y0..r.y1 {
            self.blend(r.x0, y, colour, 1.0);
            self.blend(r.x1 - 1, y, colour, 1.0);
        }
    }

    /// An anti-aliased polyline of half-width `radius` pixels through `points` (pixel
    /// coordinates, pixel centres at +0.5), clipped to `clip`. Overlapping segments do not
    /// darken each other: coverage is the maximum over the segments.
    fn polyline(&mut self, points: &[(f64, f64)], radius: f64, colour: [u8; 3], clip: Rect) {
        if points.is_empty() {
            return;
        }
        let width = self.img.width() as i64;
        let (mut bx0, mut by0, mut bx1, mut by1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        let segments: Vec<((f64, f64), (f64, f64))> = if points.len() == 1 {
            vec![(points[0], points[0])]
        } else {
            points.windows(2).map(|w| (w[0], w[1])).collect()
        };
        for ((ax, ay), (bx, by)) in segments {
            let pad = radius + 1.0;
            let x0 = ((ax.min(bx) - pad).floor() as i64).max(clip.x0);
            let x1 = ((ax.max(bx) + pad).ceil() as i64).min(clip.x1);
            let y0 = ((ay.min(by) - pad).floor() as i64).max(clip.y0);
            let y1 = ((ay.max(by) + pad).ceil() as i64).min(clip.y1);
            let (dx, dy) = (bx - ax, by - ay);
            let len2 = dx * dx + dy * dy;
            for y in y0..y1 {
                for x in x0..x1 {
                    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                    let s = if len2 > 0.0 {
                        (((px - ax) * dx + (py - ay) * dy) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let d = ((px - ax - s * dx).powi(2) + (py - ay - s * dy).powi(2)).sqrt();
                    let c = (radius + 0.5 - d).clamp(0.0, 1.0) as f32;
                    if c > 0.0 {
                        let k = (y * width + x) as usize;
                        self.cover[k] = self.cover[k].max(c);
                    }
                }
            }
            if x0 < x1 && y0 < y1 {
                bx0 = bx0.min(x0);
                by0 = by0.min(y0);
                bx1 = bx1.max(x1);
                by1 = by1.max(y1);
            }
        }
        for y in by0.max(0)..by1 {
            for x in bx0.max(0)..bx1 {
                let k = (y * width + x) as usize;
                let c = self.cover[k];
                if c > 0.0 {
                    self.blend(x, y, colour, c);
                    self.cover[k] = 0.0;
                }
            }
        }
    }

    /// Text in the 5x7 font at `scale` pixels per font pixel; (x, y) is the top left.
    fn text(&mut self, x: i64, y: i64, s: &str, scale: i64, colour: [u8; 3]) {
        let mut cx = x;
        for ch in s.chars() {
            let rows = glyph(ch.to_ascii_uppercase());
            for (r, bits) in rows.iter().enumerate() {
                for c in 0..5 {
                    if bits & (0x10 >> c) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.blend(
                                    cx + c * scale + dx,
                                    y + r as i64 * scale + dy,
                                    colour,
                                    1.0,
                                );
                            }
                        }
                    }
                }
            }
            cx += 6 * scale;
        }
    }
}

/// The width in pixels of `s` in the 5x7 font at `scale`.
fn text_width(s: &str, scale: i64) -> i64 {
    s.chars().count() as i64 * 6 * scale - scale
}

/// 5x7 glyphs, one byte per row, bit 4 the leftmost column. Unknown characters are blank.
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        _ => [0; 7],
    }
}

/// Draws the two trajectories' (u, v) projections into `r` at one scale for both axes.
fn trajectory_panel(
    canvas: &mut Canvas,
    r: Rect,
    title: &str,
    axes: (&str, &str),
    gt: &[(f64, f64)],
    est: &[(f64, f64)],
) {
    canvas.frame(r, BLACK);
    canvas.text(r.x0, r.y0 - 22, title, 2, BLACK);
    let all = gt.iter().chain(est);
    let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(u, v) in all {
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    if u0 > u1 {
        return;
    }
    let margin = 12.0;
    let (du, dv) = ((u1 - u0).max(1e-6), (v1 - v0).max(1e-6));
    let scale = ((r.w() - 2.0 * margin) / du).min((r.h() - 2.0 * margin) / dv);
    let (cu, cv) = (0.5 * (u0 + u1), 0.5 * (v0 + v1));
    let (cx, cy) = (r.x0 as f64 + 0.5 * r.w(), r.y0 as f64 + 0.5 * r.h());
    let map = |&(u, v): &(f64, f64)| (cx + (u - cu) * scale, cy - (v - cv) * scale);
    // The visible ranges of both axes, for the labels.
    let (vu0, vu1) = (cu - 0.5 * r.w() / scale, cu + 0.5 * r.w() / scale);
    let (vv0, vv1) = (cv - 0.5 * r.h() / scale, cv + 0.5 * r.h() / scale);
    let gt_px: Vec<(f64, f64)> = gt.iter().map(map).collect();
    let est_px: Vec<(f64, f64)> = est.iter().map(map).collect();
    let inner = Rect {
        x0: r.x0 + 1,
        y0: r.y0 + 1,
        x1: r.x1 - 1,
        y1: r.y1 - 1,
    };
    canvas.polyline(&gt_px, 1.5, GT_COLOUR, inner);
    canvas.polyline(&est_px, 1.0, EST_COLOUR, inner);
    // Start markers.
    if let Some(&p) = gt_px.first() {
        canvas.polyline(&[p], 4.0, GT_COLOUR, inner);
    }
    if let Some(&p) = est_px.first() {
        canvas.polyline(&[p], 2.5, EST_COLOUR, inner);
    }
    let lo = format!("{vu0:.3}");
    let hi = format!("{vu1:.3}");
    canvas.text(r.x0, r.y1 + 6, &lo, 2, BLACK);
    canvas.text(r.x1 - text_width(&hi, 2), r.y1 + 6, &hi, 2, BLACK);
    let label = format!("{} (M)", axes.0);
    canvas.text(
        (r.x0 + r.x1) / 2 - text_width(&label, 2) / 2,
        r.y1 + 6,
        &label,
        2,
        BLACK,
    );
    let top = format!("{}={vv1:.3}", axes.1);
    let bottom = format!("{}={vv0:.3}", axes.1);
    canvas.text(r.x0 + 6, r.y0 + 6, &top, 1, GREY);
    canvas.text(r.x0 + 6, r.y1 - 14, &bottom, 1, GREY);
}

fn draw(est: &Trajectory, gt: &Trajectory, evaluation: &Evaluation, path: &Path) -> Result<()> {
    let mut canvas = Canvas::new(PLOT_WIDTH, PLOT_HEIGHT);
    let report = &evaluation.report;
    let t_align = evaluation.alignment;

    // The aligned estimate (every pose) and the ground truth over the estimate's time span.
    let est_pos: Vec<DVec3> = est
        .poses
        .iter()
        .map(|p| t_align.transform_point3(p.w_axis.truncate()))
        .collect();
    let (t0, t1) = (
        est.stamps[0] - MAX_MATCH_DT,
        est.stamps[est.len() - 1] + MAX_MATCH_DT,
    );
    let gt_pos: Vec<DVec3> = gt
        .stamps
        .iter()
        .zip(&gt.poses)
        .filter(|(t, _)| **t >= t0 && **t <= t1)
        .map(|(_, p)| p.w_axis.truncate())
        .collect();

    // Title and legend.
    let title = format!(
        "ATE RMSE {:.4} M   RPE {:.2} S: {:.4} M {:.3} DEG   MATCHED {}/{}",
        report.ate.rmse,
        report.rpe_1s.interval_s,
        report.rpe_1s.trans_rmse,
        report.rpe_1s.rot_rmse_deg,
        report.matched,
        report.frames
    );
    canvas.text(20, 12, &title, 2, BLACK);
    let lx = PLOT_WIDTH as i64 - 330;
    canvas.fill(
        Rect {
            x0: lx,
            y0: 12,
            x1: lx + 28,
            y1: 26,
        },
        GT_COLOUR,
    );
    canvas.text(lx + 34, 12, "GT", 2, BLACK);
    canvas.fill(
        Rect {
            x0: lx + 80,
            y0: 12,
            x1: lx + 108,
            y1: 26,
        },
        EST_COLOUR,
    );
    canvas.text(lx + 114, 12, "EST (ALIGNED)", 2, BLACK);

    let top = Rect {
        x0: 40,
        y0: 70,
        x1: 580,
        y1: 490,
    };
    let side = Rect {
        x0: 640,
        y0: 70,
        x1: 1180,
        y1: 490,
    };
    let xz = |p: &DVec3| (p.x, p.z);
    let xy = |p: &DVec3| (p.x, p.y);
    trajectory_panel(
        &mut canvas,
        top,
        "TOP VIEW (X, Z)",
        ("X", "Z"),
        &gt_pos.iter().map(xz).collect::<Vec<_>>(),
        &est_pos.iter().map(xz).collect::<Vec<_>>(),
    );
    trajectory_panel(
        &mut canvas,
        side,
        "SIDE VIEW (X, Y)",
        ("X", "Y"),
        &gt_pos.iter().map(xy).collect::<Vec<_>>(),
        &est_pos.iter().map(xy).collect::<Vec<_>>(),
    );

    // ATE over time.
    let r = Rect {
        x0: 40,
        y0: 560,
        x1: 1180,
        y1: 760,
    };
    canvas.frame(r, BLACK);
    canvas.text(r.x0, r.y0 - 22, "ATE (M) OVER TIME (S)", 2, BLACK);
    let times: Vec<f64> = evaluation
        .matches
        .iter()
        .map(|&(i, _)| est.stamps[i])
        .collect();
    let (ts, te) = (times[0], times[times.len() - 1]);
    let dt = (te - ts).max(1e-6);
    let emax = report
        .ate
        .max
        .max(evaluation.errors.iter().cloned().fold(0.0, f64::max));
    let emax = if emax > 0.0 { emax * 1.1 } else { 1e-3 };
    let margin = 8.0;
    let map = |t: f64, e: f64| {
        (
            r.x0 as f64 + margin + (t - ts) / dt * (r.w() - 2.0 * margin),
            r.y1 as f64 - margin - e / emax * (r.h() - 2.0 * margin),
        )
    };
    let inner = Rect {
        x0: r.x0 + 1,
        y0: r.y0 + 1,
        x1: r.x1 - 1,
        y1: r.y1 - 1,
    };
    // RMSE as a dashed grey line.
    let (_, yr) = map(ts, report.ate.rmse);
    let mut x = r.x0 as f64 + margin;
    while x < r.x1 as f64 - margin {
        canvas.polyline(
            &[(x, yr), ((x + 8.0).min(r.x1 as f64 - margin), yr)],
            0.5,
            GREY,
            inner,
        );
        x += 14.0;
    }
    let curve: Vec<(f64, f64)> = times
        .iter()
        .zip(&evaluation.errors)
        .map(|(&t, &e)| map(t, e))
        .collect();
    canvas.polyline(&curve, 1.0, ATE_COLOUR, inner);
    canvas.text(r.x0 + 6, r.y0 + 6, &format!("{emax:.4}"), 1, GREY);
    canvas.text(r.x0 + 6, r.y1 - 14, "0", 1, GREY);
    let rmse_label = format!("RMSE {:.4}", report.ate.rmse);
    canvas.text(
        r.x1 - 8 - text_width(&rmse_label, 1),
        (yr as i64 - 12).max(r.y0 + 4),
        &rmse_label,
        1,
        GREY,
    );
    canvas.text(r.x0, r.y1 + 6, "0", 2, BLACK);
    let end = format!("{dt:.2}");
    canvas.text(r.x1 - text_width(&end, 2), r.y1 + 6, &end, 2, BLACK);

    canvas
        .img
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("cannot write the plot: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_diagonalises() {
        let mut m = [
            [4.0, 1.0, -2.0, 2.0],
            [1.0, 2.0, 0.0, 1.0],
            [-2.0, 0.0, 3.0, -2.0],
            [2.0, 1.0, -2.0, -1.0],
        ];
        let orig = m;
        let (vals, vecs) = jacobi_eigen4(&mut m);
        for k in 0..4 {
            for r in 0..4 {
                let av: f64 = (0..4).map(|c| orig[r][c] * vecs[c][k]).sum();
                assert!((av - vals[k] * vecs[r][k]).abs() < 1e-12);
            }
        }
    }
}
