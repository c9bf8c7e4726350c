//! TUM trajectories and `arlight eval` (ATE / RPE / plot) against known answers.

mod common;

use std::path::PathBuf;

use arlight::eval::{self, EvalReport};
use arlight::io::trajectory::{format_line, Trajectory, TrajectoryWriter};
use arlight::Error;
use glam::{DMat3, DMat4, DQuat, DVec3};

fn fr1_groundtruth() -> PathBuf {
    let p = common::data_dir().join("tum_fr1_xyz_37/groundtruth.txt");
    assert!(
        p.is_file(),
        "test data missing: {} (see DESIGN.md, Test data)",
        p.display()
    );
    p
}

fn pose(q: DQuat, t: DVec3) -> DMat4 {
    DMat4::from_rotation_translation(q.normalize(), t)
}

/// A smooth, non-planar synthetic trajectory: `n` poses at `hz`, starting at `t0` seconds.
fn synthetic(n: usize, hz: f64, t0: f64) -> Trajectory {
    let mut stamps = Vec::new();
    let mut poses = Vec::new();
    for k in 0..n {
        let t = k as f64 / hz;
        let p = DVec3::new(
            0.8 * (0.7 * t).cos(),
            0.5 * (1.1 * t).sin(),
            0.3 * t + 0.1 * (2.3 * t).sin(),
        );
        let q = DQuat::from_euler(glam::EulerRot::YXZ, 0.4 * t, 0.2 * (0.9 * t).sin(), 0.1 * t);
        stamps.push(t0 + t);
        poses.push(pose(q, p));
    }
    Trajectory { stamps, poses }
}

fn max_abs_diff(a: &DMat4, b: &DMat4) -> f64 {
    a.to_cols_array()
        .iter()
        .zip(b.to_cols_array())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn assert_zero(r: &EvalReport, tol_m: f64, tol_deg: f64) {
    assert!(
        r.ate.rmse < tol_m && r.ate.mean < tol_m && r.ate.median < tol_m && r.ate.max < tol_m,
        "{r:?}"
    );
    assert!(
        r.rpe_1s.trans_rmse < tol_m && r.rpe_1s.rot_rmse_deg < tol_deg,
        "{r:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// Alignment and ATE.

#[test]
fn alignment_recovers_a_known_rigid_transform() {
    let gt = synthetic(150, 30.0, 1000.0);
    for (axis, angle, shift) in [
        (DVec3::new(0.3, -0.8, 0.5), 2.6, DVec3::new(10.0, -5.0, 3.0)),
        (
            DVec3::new(-1.0, 0.2, 0.1),
            std::f64::consts::PI - 1e-4,
            DVec3::new(-0.2, 0.0, 40.0),
        ),
        (DVec3::Z, 0.0, DVec3::new(0.5, 0.5, 0.5)),
    ] {
        // The estimate lives in another world frame: est = T * gt.
        let t = pose(DQuat::from_axis_angle(axis.normalize(), angle), shift);
        let est = Trajectory {
            stamps: gt.stamps.clone(),
            poses: gt.poses.iter().map(|p| t * *p).collect(),
        };
        let a = eval::align(&est.positions(), &gt.positions());
        assert!(
            max_abs_diff(&a, &t.inverse()) < 1e-9,
            "align gave {a:?}, expected {:?}",
            t.inverse()
        );
        let r = eval::evaluate(&est, &gt).unwrap();
        assert_eq!((r.frames, r.matched), (150, 150));
        assert_zero(&r, 1e-9, 1e-7);
    }
}

#[test]
fn alignment_never_reflects() {
    // A mirrored estimate (x -> -x) cannot be aligned by a rotation; the result must still be a
    // proper rotation and the ATE clearly non-zero.
    let gt = synthetic(100, 30.0, 0.0);
    let mirror = DMat4::from_scale(DVec3::new(-1.0, 1.0, 1.0));
    let est_pos: Vec<DVec3> = gt
        .positions()
        .iter()
        .map(|p| mirror.transform_point3(*p))
        .collect();
    let a = eval::align(&est_pos, &gt.positions());
    let r = DMat3::from_mat4(a);
    assert!(
        (r.determinant() - 1.0).abs() < 1e-12,
        "det = {}",
        r.determinant()
    );
    let rtr = r.transpose() * r;
    for (x, y) in rtr
        .to_cols_array()
        .iter()
        .zip(DMat3::IDENTITY.to_cols_array())
    {
        assert!((x - y).abs() < 1e-12);
    }
    let rms = (est_pos
        .iter()
        .zip(gt.positions())
        .map(|(e, g)| (a.transform_point3(*e) - g).length_squared())
        .sum::<f64>()
        / 100.0)
        .sqrt();
    assert!(rms > 0.05, "a reflection was absorbed: rms {rms}");
}

#[test]
fn single_frame_offset_gives_the_closed_form_ate() {
    // Offsetting frame m by d = c (p_m - centroid) leaves the optimal rotation at the identity
    // (the cross-covariance stays symmetric positive definite) and shifts the translation by
    // d/n. The residuals are |d| (n-1)/n for frame m and |d|/n for the others, so
    // RMSE = |d| sqrt(n-1)/n, mean = 2|d|(n-1)/n^2, median = |d|/n, max = |d|(n-1)/n.
    let gt = synthetic(50, 30.0, 0.0);
    let n = gt.len() as f64;
    let m = 10;
    let pos = gt.positions();
    let centroid = pos.iter().fold(DVec3::ZERO, |s, p| s + *p) / n;
    let d = 0.1 * (pos[m] - centroid);
    let mut est = gt.clone();
    est.poses[m].w_axis += d.extend(0.0);
    let r = eval::evaluate(&est, &gt).unwrap();
    let dn = d.length();
    let rel = |got: f64, want: f64| ((got - want) / want).abs();
    assert!(rel(r.ate.rmse, dn * (n - 1.0).sqrt() / n) < 1e-9, "{r:?}");
    assert!(
        rel(r.ate.mean, 2.0 * dn * (n - 1.0) / (n * n)) < 1e-9,
        "{r:?}"
    );
    assert!(rel(r.ate.median, dn / n) < 1e-9, "{r:?}");
    assert!(rel(r.ate.max, dn * (n - 1.0) / n) < 1e-9, "{r:?}");
}

#[test]
fn stats_match_hand_values() {
    let s = eval::Stats::of(&[3.0, 0.0, 4.0, 1.0]);
    assert_eq!(s.max, 4.0);
    assert_eq!(s.mean, 2.0);
    assert_eq!(s.median, 2.0);
    assert!((s.rmse - (26.0f64 / 4.0).sqrt()).abs() < 1e-15);
    assert_eq!(eval::Stats::of(&[5.0, 1.0, 2.0]).median, 2.0);
}

// ---------------------------------------------------------------------------------------------
// RPE.

#[test]
fn rpe_of_a_constant_velocity_drift_is_the_drift_per_second() {
    // est = gt with its position drifting at v in the world frame, same orientation:
    // E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) = [I | R_j^T v dt], so |t(E)| = |v| dt = |v| over 1 s.
    let gt = synthetic(100, 20.0, 500.0);
    let v = DVec3::new(0.02, -0.01, 0.02); // |v| = 0.03 m/s
    let mut est = gt.clone();
    for (p, &t) in est.poses.iter_mut().zip(&gt.stamps) {
        p.w_axis += (v * (t - 500.0)).extend(0.0);
    }
    let r = eval::evaluate(&est, &gt).unwrap();
    assert_eq!(r.rpe_1s.interval_s, 1.0);
    assert_eq!(r.rpe_1s.pairs, 80); // frames 0..79 have a partner 20 frames (1 s) later
    assert!((r.rpe_1s.trans_rmse - 0.03).abs() < 1e-9, "{r:?}");
    assert!(r.rpe_1s.rot_rmse_deg < 1e-7, "{r:?}");
}

#[test]
fn rpe_of_a_constant_rotation_drift_is_the_rate_times_one_second() {
    // A camera turning about its z axis at alpha; the estimate turns at alpha + omega.
    // E = Rz(-alpha dt) Rz((alpha + omega) dt) = Rz(omega dt): 3 deg over 1 s, no translation.
    let (alpha, omega) = (0.5f64, 3.0f64.to_radians());
    let centre = DVec3::new(0.2, -0.4, 1.5);
    let stamps: Vec<f64> = (0..90).map(|k| 10.0 + k as f64 / 30.0).collect();
    let gt = Trajectory {
        stamps: stamps.clone(),
        poses: stamps
            .iter()
            .map(|t| pose(DQuat::from_rotation_z(alpha * (t - 10.0)), centre))
            .collect(),
    };
    let est = Trajectory {
        stamps: stamps.clone(),
        poses: stamps
            .iter()
            .map(|t| pose(DQuat::from_rotation_z((alpha + omega) * (t - 10.0)), centre))
            .collect(),
    };
    let r = eval::evaluate(&est, &gt).unwrap();
    assert!((r.rpe_1s.rot_rmse_deg - 3.0).abs() < 1e-7, "{r:?}");
    assert!(r.rpe_1s.trans_rmse < 1e-12, "{r:?}");
    assert_eq!(r.rpe_1s.pairs, 60);
}

#[test]
fn rpe_error_is_the_papers_ground_truth_relative_form() {
    // Frames at 0, 0.5 and 1 s; the only 1 s pair is (0, 2). Ground truth moves 1 m along x;
    // the estimate moves the same but ends turned 90 deg about z. With
    // E = (Q_0^-1 Q_2)^-1 (P_0^-1 P_2) (Sturm et al. 2012, eq. 2) the translations agree, so
    // |t(E)| = 0 and the angle is 90 deg. (The other order, (P_0^-1 P_2) (Q_0^-1 Q_2)^-1, would
    // give |t| = sqrt(2).)
    let q = |x: f64| pose(DQuat::IDENTITY, DVec3::new(x, 0.0, 0.0));
    let gt = Trajectory {
        stamps: vec![0.0, 0.5, 1.0],
        poses: vec![q(0.0), q(0.5), q(1.0)],
    };
    let turned = pose(
        DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2),
        DVec3::new(1.0, 0.0, 0.0),
    );
    let est = Trajectory {
        stamps: gt.stamps.clone(),
        poses: vec![q(0.0), q(0.5), turned],
    };
    let r = eval::evaluate(&est, &gt).unwrap();
    assert_eq!(r.rpe_1s.pairs, 1);
    assert_eq!(r.rpe_1s.interval_s, 1.0);
    assert!(r.rpe_1s.trans_rmse < 1e-12, "{r:?}");
    assert!((r.rpe_1s.rot_rmse_deg - 90.0).abs() < 1e-9, "{r:?}");
}

#[test]
fn rpe_falls_back_to_the_longest_span_when_shorter_than_one_second() {
    let gt = synthetic(11, 20.0, 0.0); // 0.5 s
    let v = DVec3::new(0.0, 0.04, 0.0);
    let mut est = gt.clone();
    for (p, &t) in est.poses.iter_mut().zip(&gt.stamps) {
        p.w_axis += (v * t).extend(0.0);
    }
    let r = eval::evaluate(&est, &gt).unwrap();
    assert!((r.rpe_1s.interval_s - 0.5).abs() < 1e-12, "{r:?}");
    assert_eq!(r.rpe_1s.pairs, 1);
    assert!((r.rpe_1s.trans_rmse - 0.02).abs() < 1e-9, "{r:?}");
}

// ---------------------------------------------------------------------------------------------
// Association.

#[test]
fn association_is_one_to_one_within_20_ms() {
    let gt = Trajectory {
        stamps: vec![0.0, 1.0, 2.0, 3.0],
        poses: vec![DMat4::IDENTITY; 4],
    };
    let est = Trajectory {
        stamps: vec![0.019, 1.021, 1.995, 2.004, 3.0199],
        poses: vec![DMat4::IDENTITY; 5],
    };
    // 0.019 matches gt 0; 1.021 is too far; gt 2 goes to the nearer 2.004, so 1.995 is left
    // without a partner; 3.0199 matches gt 3.
    assert_eq!(
        eval::associate(&est, &gt, 0.02),
        vec![(0, 0), (3, 2), (4, 3)]
    );
}

#[test]
fn too_few_matches_is_a_bad_input_error_naming_the_files() {
    let gt = synthetic(20, 30.0, 0.0);
    let est = synthetic(20, 30.0, 100.0); // no overlap in time
    let err = eval::evaluate(&est, &gt).unwrap_err();
    assert!(matches!(err, Error::Input(_)), "{err:?}");
    assert_eq!(err.exit_code(), 2);

    let tmp = common::temp_dir("few");

    let dir = tmp.path();
    let (pe, pg) = (dir.join("est.txt"), dir.join("gt.txt"));
    for (path, traj) in [(&pe, &est), (&pg, &gt)] {
        let mut w = TrajectoryWriter::create(path).unwrap();
        for (t, p) in traj.stamps.iter().zip(&traj.poses) {
            w.write(*t, p).unwrap();
        }
    }
    let msg = eval::evaluate_files(&pe, &pg, 0.0, None)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains(&*pe.to_string_lossy()) && msg.contains(&*pg.to_string_lossy()),
        "{msg}"
    );
    assert!(msg.contains("at least 3"), "{msg}");
}

// ---------------------------------------------------------------------------------------------
// The real ground truth.

#[test]
fn reads_the_fr1_xyz_groundtruth() {
    let gt = Trajectory::read(fr1_groundtruth()).unwrap();
    // 3003 lines, 3 of them comments.
    assert_eq!(gt.len(), 3000);
    assert_eq!(gt.stamps[0], 1305031098.6659);
    assert_eq!(*gt.stamps.last().unwrap(), 1305031128.7555);
    let p0 = gt.poses[0].w_axis.truncate();
    assert!((p0 - DVec3::new(1.3563, 0.6305, 1.6380)).length() < 1e-12);
    for p in &gt.poses {
        let r = DMat3::from_mat4(*p);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn interpolation_between_two_fr1_samples_matches_hand_values() {
    let gt = Trajectory::read(fr1_groundtruth()).unwrap();
    // Lines 4 and 5 of the file:
    // 1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986
    // 1305031098.6758 1.3543 0.6306 1.6360 0.6129 0.5966 -0.3316 -0.3980
    let (t0, t1) = (1305031098.6659, 1305031098.6758);
    // A quarter of the way: p0 + (p1 - p0) / 4 = (1.3558, 0.630525, 1.6375).
    let q = gt.at(t0 + 0.25 * (t1 - t0), 0.05).unwrap();
    assert!(
        (q.w_axis.truncate() - DVec3::new(1.3558, 0.630525, 1.6375)).length() < 1e-6,
        "{q:?}"
    );
    // Halfway the slerp of two unit quaternions is their normalised sum.
    let mid = gt.at(0.5 * (t0 + t1), 0.05).unwrap();
    assert!((mid.w_axis.truncate() - DVec3::new(1.3553, 0.63055, 1.6370)).length() < 1e-6);
    let qa = DQuat::from_xyzw(0.6132, 0.5962, -0.3311, -0.3986).normalize();
    let qb = DQuat::from_xyzw(0.6129, 0.5966, -0.3316, -0.3980).normalize();
    let want = DMat3::from_quat((qa + qb).normalize());
    let got = DMat3::from_mat4(mid);
    for (x, y) in got.to_cols_array().iter().zip(want.to_cols_array()) {
        assert!((x - y).abs() < 1e-6, "{got:?} vs {want:?}");
    }
    // An exact hit returns the sample itself.
    assert_eq!(gt.at(gt.stamps[5], 0.05), Some(gt.poses[5]));
    assert_eq!(gt.at(t0, 0.05), Some(gt.poses[0]));
}

#[test]
fn at_returns_none_outside_the_range_and_across_gaps() {
    let gt = Trajectory::read(fr1_groundtruth()).unwrap();
    let (first, last) = (gt.stamps[0], *gt.stamps.last().unwrap());
    assert_eq!(gt.at(first - 0.001, 1.0), None);
    assert_eq!(gt.at(last + 0.001, 1.0), None);
    assert_eq!(gt.at(f64::NAN, 1.0), None);
    assert!(gt.at(last, 1.0).is_some());
    // The samples are ~10 ms apart: a 5 ms limit refuses to bridge them.
    let between = 0.5 * (gt.stamps[0] + gt.stamps[1]);
    assert_eq!(gt.at(between, 0.005), None);
    assert!(gt.at(between, 0.011).is_some());
}

#[test]
fn nearest_picks_the_closest_sample_within_the_limit() {
    let gt = Trajectory::read(fr1_groundtruth()).unwrap();
    let t0 = gt.stamps[0];
    let (i, dt) = gt.nearest(t0 + 0.003, 0.02).unwrap();
    assert_eq!(i, 0);
    assert!((dt - 0.003).abs() < 1e-6);
    assert_eq!(gt.nearest(t0 + 0.007, 0.02).unwrap().0, 1);
    assert_eq!(gt.nearest(t0 - 0.5, 0.02), None);
    assert_eq!(gt.nearest(t0 - 0.01, 0.02).unwrap().0, 0);
    assert_eq!(gt.nearest(t0 + 0.003, 0.001), None);
}

#[test]
fn groundtruth_against_itself_is_zero() {
    let gt = Trajectory::read(fr1_groundtruth()).unwrap();
    let r = eval::evaluate(&gt, &gt).unwrap();
    assert_eq!((r.frames, r.matched), (3000, 3000));
    assert_eq!(r.rpe_1s.interval_s, 1.0);
    assert!(r.rpe_1s.pairs > 2800);
    assert_zero(&r, 1e-12, 1e-9);
}

#[test]
fn report_json_has_the_design_keys() {
    let gt = synthetic(60, 30.0, 0.0);
    let r = eval::evaluate(&gt, &gt).unwrap();
    let v = serde_json::to_value(r).unwrap();
    let keys = |v: &serde_json::Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(keys(&v), ["ate", "frames", "matched", "rpe_1s"]);
    assert_eq!(keys(&v["ate"]), ["max", "mean", "median", "rmse"]);
    assert_eq!(
        keys(&v["rpe_1s"]),
        ["interval_s", "rot_rmse_deg", "trans_rmse"]
    );
    assert_eq!(v["frames"], 60);
    assert_eq!(v["matched"], 60);
}

// ---------------------------------------------------------------------------------------------
// Reading errors and writing.

/// Writes `text` to a trajectory file in a new temporary folder and reads it: the folder (kept
/// while the guard lives), the file and what reading it gave.
fn read_text(name: &str, text: &str) -> (tempfile::TempDir, PathBuf, arlight::Result<Trajectory>) {
    let tmp = common::temp_dir(name);
    let dir = tmp.path();
    let path = dir.join("traj.txt");
    std::fs::write(&path, text).unwrap();
    let r = Trajectory::read(&path);
    (tmp, path, r)
}

#[test]
fn malformed_files_name_the_file_and_line() {
    let cases = [
        (
            "word",
            "# comment\n1 0 0 0 0 0 0 1\n\n2 0 0 zero 0 0 0 1\n",
            "line 4",
        ),
        ("count", "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n", "line 2"),
        ("nan", "1 0 0 0 0 0 0 1\n2 NaN 0 0 0 0 0 1\n", "line 2"),
        ("inf", "1 0 0 0 0 0 0 1\n2 0 inf 0 0 0 0 1\n", "line 2"),
        ("zeroq", "1 0 0 0 0 0 0 0\n", "line 1"),
        ("nonunit", "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 2\n", "line 2"),
        (
            "duplicate",
            "1 0 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n",
            "lines 1 and 3",
        ),
        ("empty", "# only a comment\n\n", "no pose"),
        ("blank", "", "no pose"),
    ];
    for (name, text, want) in cases {
        let (_tmp, path, r) = read_text(name, text);
        let err = r.expect_err(name);
        let msg = err.to_string();
        assert!(matches!(err, Error::File { .. }), "{name}: {err:?}");
        assert_eq!(err.exit_code(), 2);
        assert!(msg.contains(&*path.to_string_lossy()), "{name}: {msg}");
        assert!(msg.contains(want), "{name}: {msg}");
    }
    let missing = Trajectory::read("/nonexistent/arlight/traj.txt").unwrap_err();
    assert!(
        missing
            .to_string()
            .contains("/nonexistent/arlight/traj.txt"),
        "{missing}"
    );
}

#[test]
fn reading_normalises_quaternions_and_sorts() {
    let (_tmp, _, r) = read_text(
        "sort",
        "\u{feff}# header\r\n2.0 1 2 3 0 0 0 1.004\r\n1.0,0,0,0, 0,0.7071,0,0.7071\n",
    );
    let t = r.unwrap();
    assert_eq!(t.stamps, vec![1.0, 2.0]);
    assert!(
        max_abs_diff(
            &t.poses[1],
            &DMat4::from_translation(DVec3::new(1.0, 2.0, 3.0))
        ) < 1e-15
    );
    let want = DMat4::from_rotation_y(std::f64::consts::FRAC_PI_2);
    assert!(max_abs_diff(&t.poses[0], &want) < 1e-12);
}

#[test]
fn format_line_is_tum() {
    assert_eq!(
        format_line(1.0, &DMat4::IDENTITY),
        "1.000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 1.000000000"
    );
    // qw is written non-negative: a half turn about x is (1, 0, 0, 0).
    let half = DMat4::from_rotation_translation(
        DQuat::from_xyzw(-1.0, 0.0, 0.0, 0.0),
        DVec3::new(-0.5, 0.25, 2.0),
    );
    assert_eq!(
        format_line(1305031102.160407, &half),
        "1305031102.160407 -0.500000000 0.250000000 2.000000000 1.000000000 0.000000000 0.000000000 0.000000000"
    );
}

#[test]
fn writer_flushes_every_line_and_round_trips() {
    let tmp = common::temp_dir("writer");
    let dir = tmp.path();
    let path = dir.join("traj.txt");
    let traj = synthetic(40, 30.0, 1305031102.160407);
    let mut w = TrajectoryWriter::create(&path).unwrap();
    for (k, (t, p)) in traj.stamps.iter().zip(&traj.poses).enumerate() {
        w.write(*t, p).unwrap();
        // Readable at once, while the writer is still open.
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().filter(|l| !l.starts_with('#')).count(), k + 1);
    }
    assert!(w
        .write(
            1.0,
            &DMat4::from_translation(DVec3::new(f64::NAN, 0.0, 0.0))
        )
        .is_err());
    drop(w);
    let back = Trajectory::read(&path).unwrap();
    assert_eq!(back.len(), traj.len());
    for k in 0..traj.len() {
        assert!((back.stamps[k] - traj.stamps[k]).abs() < 1e-6);
        assert!(
            max_abs_diff(&back.poses[k], &traj.poses[k]) < 1e-8,
            "pose {k}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// The plot.

#[test]
fn plot_writes_a_png_of_the_stated_size() {
    let gt = Trajectory::read(fr1_groundtruth()).unwrap();
    // An estimate at ~30 Hz over 3 s, in another world frame, with a slow wobble.
    let world = pose(
        DQuat::from_axis_angle(DVec3::new(1.0, 1.0, 0.0).normalize(), 0.7),
        DVec3::new(1.0, -2.0, 0.5),
    );
    let mut est = Trajectory::default();
    for k in (0..300).step_by(3) {
        let wobble = DVec3::new(
            0.01 * (k as f64 * 0.1).sin(),
            0.0,
            0.005 * (k as f64 * 0.05).cos(),
        );
        let mut p = world * gt.poses[k];
        p.w_axis += wobble.extend(0.0);
        est.stamps.push(gt.stamps[k]);
        est.poses.push(p);
    }
    let report = eval::evaluate(&est, &gt).unwrap();
    assert_eq!(report.matched, 100);
    assert!(
        report.ate.rmse > 1e-4 && report.ate.rmse < 0.02,
        "{report:?}"
    );
    let tmp = common::temp_dir("plot");
    let dir = tmp.path();
    let path = dir.join("eval.png");
    eval::plot(&est, &gt, &report, &path).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (eval::PLOT_WIDTH, eval::PLOT_HEIGHT));
    assert_eq!(img.dimensions(), (1200, 800));
    let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    assert!(count(eval::GT_COLOUR) > 500, "ground truth not drawn");
    assert!(count(eval::EST_COLOUR) > 500, "estimate not drawn");
    assert!(count(eval::ATE_COLOUR) > 200, "ATE curve not drawn");
    // evaluate_files writes the same plot from files.
    let (pe, pg) = (dir.join("est.txt"), dir.join("gt.txt"));
    let mut w = TrajectoryWriter::create(&pe).unwrap();
    for (t, p) in est.stamps.iter().zip(&est.poses) {
        w.write(*t, p).unwrap();
    }
    std::fs::copy(fr1_groundtruth(), &pg).unwrap();
    let plot2 = dir.join("eval2.png");
    let r2 = eval::evaluate_files(&pe, &pg, 0.0, Some(&plot2)).unwrap();
    assert_eq!(r2.matched, 100);
    assert!((r2.ate.rmse - report.ate.rmse).abs() < 1e-6);
    assert_eq!(
        image::open(&plot2).unwrap().to_rgb8().dimensions(),
        (1200, 800)
    );
}

#[test]
fn offset_shifts_the_ground_truth_timestamps() {
    // The estimate is the ground truth 15 ms late: its pose stamped t is the one at t - 15 ms
    // (a sensor whose stamps lag the motion capture). `--offset 0.015` matches it exactly.
    let lag = 0.015;
    let gt = synthetic(120, 100.0, 0.0);
    let late = synthetic(120, 100.0, lag);
    let est = Trajectory {
        stamps: late.stamps.iter().step_by(3).copied().collect(),
        poses: late.poses.iter().step_by(3).copied().collect(),
    };
    let tmp = common::temp_dir("offset");
    let dir = tmp.path();
    let (pe, pg) = (dir.join("est.txt"), dir.join("gt.txt"));
    for (path, traj) in [(&pe, &est), (&pg, &gt)] {
        let mut w = TrajectoryWriter::create(path).unwrap();
        for (t, p) in traj.stamps.iter().zip(&traj.poses) {
            w.write(*t, p).unwrap();
        }
    }
    let shifted = eval::evaluate_files(&pe, &pg, lag, None).unwrap();
    assert_eq!(shifted.offset_s, lag);
    let json = serde_json::to_value(shifted).unwrap();
    assert_eq!(json["offset_s"], lag);
    assert_eq!(shifted.matched, est.stamps.len());
    assert!(shifted.ate.max < 1e-6, "{:?}", shifted.ate);
    let plain = eval::evaluate_files(&pe, &pg, 0.0, None).unwrap();
    assert!(plain.ate.rmse > 1e-3, "{:?}", plain.ate);
    for bad in [f64::NAN, 2.0] {
        let err = eval::evaluate_files(&pe, &pg, bad, None).unwrap_err();
        assert_eq!(err.exit_code(), 2);
        assert!(err.to_string().contains("--offset"), "{err}");
    }
}
