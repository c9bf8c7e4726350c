//! Tracking: the normal equations against the CPU reference, the photometric Jacobian against
//! finite differences, the recovery of a known rigid motion, degenerate input, the motion
//! model and Anderson acceleration, and the ATE on the recorded sequences and the synthetic
//! room.

mod common;

use std::sync::Arc;

use arlight::abi::tracking::TERMS;
use arlight::capture::Capture;
use arlight::config::{Config, MapsConfig, TrackingConfig};
use arlight::cpu;
use arlight::frame::Engine;
use arlight::gpu::{Buffer, Context};
use arlight::pose::update_matrix;
use arlight::stages::maps::MapSet;
use arlight::stages::tracking::{ColourWarp, System, Tracking, TrackingState};
use common::scene::{cpu_maps, intrinsics, pose, render, rough_frame, CpuLevel, Scene};
use glam::{DMat3, DMat4, DQuat, DVec3};

/// Uploads CPU maps of one level into a one-level GPU set.
fn upload_level(ctx: &Arc<Context>, c: &CpuLevel) -> MapSet {
    let set = MapSet::new(ctx, "test", c.3 as u32, c.4 as u32, 1).unwrap();
    let l = &set.levels[0];
    let (a, b, n) = (
        Buffer::from_slice(ctx, "u", &c.0).unwrap(),
        Buffer::from_slice(ctx, "u", &c.1).unwrap(),
        Buffer::from_slice(ctx, "u", &c.2).unwrap(),
    );
    ctx.submit(None, |rec| {
        rec.copy(&a, &l.depth);
        rec.copy(&b, &l.intensity);
        rec.copy(&n, &l.normal);
        Ok(())
    })
    .unwrap();
    set
}

#[test]
fn tracking_system_matches_cpu_reference() {
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let model_pose = DMat4::IDENTITY;
    let frame_pose = pose([1.0, -1.5, 0.5], [0.02, -0.01, 0.03]);
    let maps_cfg = MapsConfig {
        levels: 1,
        ..Default::default()
    };
    let mk = |t: &DMat4| {
        let f = rough_frame(w, h, t);
        let c = cpu_maps(
            &f.depth,
            &cpu::maps::intensity(&f.colour),
            w as usize,
            h as usize,
            &k,
            &maps_cfg,
        );
        c.into_iter().next().unwrap()
    };
    let (fm, mm) = (mk(&frame_pose), mk(&model_pose));
    let (fg, mg) = (upload_level(&ctx, &fm), upload_level(&ctx, &mm));
    // An estimate off the truth, so that the residuals and b are not near zero.
    let t_mc = pose([0.3, 0.2, -0.2], [0.005, 0.0, -0.004]) * model_pose.inverse() * frame_pose;
    // Depth only; with the photometric term; and with it through a colour taken at another
    // time (the frame's intensity sampled where a depth -> colour camera transform moves the
    // points).
    let colour = ColourWarp {
        from_depth: pose([0.2, -0.3, 0.1], [0.004, -0.002, 0.003]),
        scale: -0.45,
    };
    // With the depth-noise weight of the point-to-plane rows (the default), and once without.
    let cases = [
        (0.0f32, None, true),
        (0.1, None, true),
        (0.1, Some(colour), true),
        (0.1, Some(colour), false),
    ];
    for (weight, colour, depth_noise) in cases {
        let cfg = TrackingConfig {
            photometric_weight: weight,
            depth_noise,
            ..TrackingConfig::default()
        };
        let tracking = Tracking::new(&ctx, &cfg, w, h).unwrap();
        let run = || {
            ctx.submit(None, |rec| {
                tracking.record_compact(rec, &fg.levels[0], &k);
                let (f, m) = (&fg.levels[0], &mg.levels[0]);
                tracking.record_system(rec, f, m, &t_mc, colour.as_ref(), &k, true);
                Ok(())
            })
            .unwrap();
            let raw: Vec<u32> = tracking_raw(&tracking);
            (tracking.read_system().unwrap(), raw)
        };
        let (gpu, bits_a) = run();
        let (_, bits_b) = run();
        assert_eq!(
            bits_a, bits_b,
            "the reduction must give the same bits for the same input"
        );
        let c32 = colour.map(|c| (c.from_depth.as_mat4(), c.scale as f32));
        let c32 = c32.as_ref().map(|(m, s)| (m, *s));
        let (f, m) = (level(&fm), level(&mm));
        let cpu_terms = cpu::tracking::system(&f, &m, &t_mc.as_mat4(), c32, &k, &cfg);
        let cpu = System::from_terms(&cpu_terms);
        println!("weight {weight}, colour {colour:?}, depth noise {depth_noise}: gpu {gpu:?}\ncpu {cpu:?}");
        // Counts: a pixel whose projection lands within rounding of a pixel boundary may pair
        // differently; allow 0.1 % of the source pixels.
        let slack = 1e-3 * cpu.source + 2.0;
        assert_eq!(gpu.source, cpu.source);
        for (name, g, c) in [
            ("inliers", gpu.inliers, cpu.inliers),
            ("distance", gpu.rejected_distance, cpu.rejected_distance),
            ("angle", gpu.rejected_angle, cpu.rejected_angle),
            ("invalid", gpu.rejected_invalid, cpu.rejected_invalid),
            ("photo pairs", gpu.photo_pairs, cpu.photo_pairs),
        ] {
            assert!((g - c).abs() <= slack, "{name}: gpu {g}, cpu {c}");
        }
        assert!(
            cpu.inliers > 0.5 * cpu.source,
            "the test pose should pair most pixels"
        );
        // Sums: f32 partial sums against f64, plus those few pixels: 0.5 % of the largest term.
        let hmax = cpu.h.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let bmax = cpu.b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for a in 0..6 {
            for b in 0..6 {
                assert!(
                    (gpu.h[a][b] - cpu.h[a][b]).abs() <= 5e-3 * hmax,
                    "H[{a}][{b}]: gpu {} cpu {}",
                    gpu.h[a][b],
                    cpu.h[a][b]
                );
            }
            assert!(
                (gpu.b[a] - cpu.b[a]).abs() <= 5e-3 * bmax,
                "b[{a}]: gpu {} cpu {}",
                gpu.b[a],
                cpu.b[a]
            );
        }
        assert!(
            (gpu.residual_depth - cpu.residual_depth).abs()
                <= 5e-3 * cpu.residual_depth.abs() + 1e-9
        );
        assert!(
            (gpu.residual_photo - cpu.residual_photo).abs()
                <= 5e-3 * cpu.residual_photo.abs() + 1e-9
        );
        assert!((gpu.depth_sum - cpu.depth_sum).abs() <= 5e-3 * cpu.depth_sum);
        // The cross information, against the largest term of H (X is no larger).
        for a in 0..6 {
            for b in 0..6 {
                assert!(
                    (gpu.x[a][b] - cpu.x[a][b]).abs() <= 5e-3 * hmax,
                    "X[{a}][{b}]: gpu {} cpu {}",
                    gpu.x[a][b],
                    cpu.x[a][b]
                );
            }
        }
        let xmax = cpu.x.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(xmax > 0.1 * hmax, "X {:?} against H {:?}", cpu.x, cpu.h);
    }
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn photometric_jacobian_matches_finite_differences() {
    // The photometric row's Jacobian against central differences of the residual itself, the
    // colour warp recomputed from each perturbed pose as tracking does: an independent check
    // of the derivation (the GPU kernel is checked against this reference above). The colour
    // is 15 ms before the depth of a 33 ms motion (s = -0.45).
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let frame_pose = pose([1.0, -1.5, 0.5], [0.02, -0.01, 0.03]);
    let maps_cfg = MapsConfig {
        levels: 1,
        ..Default::default()
    };
    let mk = |t: &DMat4| {
        let f = render(Scene::Corner, t, w, h, &k, 0);
        let intensity = cpu::maps::intensity(&f.colour);
        let c = cpu_maps(&f.depth, &intensity, w as usize, h as usize, &k, &maps_cfg);
        c.into_iter().next().unwrap()
    };
    let (fm, mm) = (mk(&frame_pose), mk(&DMat4::IDENTITY));
    let (frame, model) = (level(&fm), level(&mm));
    let t_mc = pose([0.3, 0.2, -0.2], [0.005, 0.0, -0.004]) * frame_pose;
    let (model_dt, colour_dt) = (0.033, -0.015);
    let row = |t: &DMat4, i: usize, keep_scale: bool| {
        let c = ColourWarp::new(t, model_dt, colour_dt).unwrap();
        let (m, s) = (
            c.from_depth.as_mat4(),
            if keep_scale { c.scale as f32 } else { 0.0 },
        );
        // No occlusion test (infinite distance): the derivative is what is checked.
        cpu::tracking::photometric(
            &frame,
            &model,
            i,
            &t.as_mat4(),
            Some((&m, s)),
            &k,
            f32::INFINITY,
        )
    };
    let eps = [1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4];
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for i in (0..(w * h) as usize)
        .step_by(29)
        .filter(|&i| frame.depth[i] > 0.0)
    {
        let (Some((_, j)), Some((_, j0))) = (row(&t_mc, i, true), row(&t_mc, i, false)) else {
            continue;
        };
        let mut fd = [0.0f64; 6];
        let mut ok = true;
        for a in 0..6 {
            let mut x = [0.0f64; 6];
            x[a] = eps[a];
            let plus = row(&(update_matrix(&x) * t_mc), i, true);
            x[a] = -eps[a];
            let minus = row(&(update_matrix(&x) * t_mc), i, true);
            match (plus, minus) {
                (Some((rp, _)), Some((rm, _))) => fd[a] = (rp - rm) as f64 / (2.0 * eps[a]),
                _ => ok = false,
            }
        }
        let norm = fd.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !ok || norm < 1e-3 {
            continue; // leaves an image, or no texture to differentiate
        }
        let err = |j: &[f32; 6]| {
            let e: f64 = (0..6).map(|a| (j[a] as f64 - fd[a]).powi(2)).sum();
            e.sqrt() / norm
        };
        with.push(err(&j));
        without.push(err(&j0));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let n = with.len();
    let (mw, mo) = (median(&mut with), median(&mut without));
    println!(
        "photometric Jacobian against finite differences, {n} pixels: median relative error \
         {mw:.4}, {mo:.4} without the colour warp's term"
    );
    assert!(n > 500, "{n} pixels compared");
    // Measured on lavapipe (a8debe3): 2519 pixels, median 0.0083 with the colour warp's term,
    // 0.7310 without. Bounds: +30 %, and a gain of at least 60 (measured 88).
    assert!(mw < 0.011, "median relative error {mw}");
    assert!(mo > 60.0 * mw, "without the colour term: {mo}, with: {mw}");
}

fn level(c: &CpuLevel) -> cpu::tracking::LevelMaps<'_> {
    cpu::tracking::LevelMaps {
        width: c.3,
        height: c.4,
        depth: &c.0,
        normal: &c.2,
        intensity: &c.1,
    }
}

fn tracking_raw(t: &Tracking) -> Vec<u32> {
    let s = t.read_system().unwrap();
    // The f64 unpacking is exact, so comparing the unpacked floats' bits compares the buffer's.
    let mut v: Vec<u32> =
        s.h.iter()
            .flatten()
            .chain(&s.b)
            .map(|x| (*x as f32).to_bits())
            .collect();
    v.extend(
        [s.residual_depth, s.residual_photo, s.inliers, s.depth_sum].map(|x| (x as f32).to_bits()),
    );
    v.extend(s.x.iter().flatten().map(|x| (*x as f32).to_bits()));
    assert_eq!(TERMS, 57);
    v
}

// ---------------------------------------------------------------------------------------------
// The tracker end to end.

fn rotation_deg(m: &DMat4) -> f64 {
    let r = DMat3::from_mat4(*m);
    (((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0))
        .acos()
        .to_degrees()
}

#[test]
fn recovers_a_known_rigid_motion() {
    let ctx = common::context();
    let (w, h) = (640u32, 480u32);
    let k = intrinsics(w);
    let a = pose([2.0, -3.0, 1.0], [0.1, -0.05, 0.0]);
    let motion = pose([0.8, -1.2, 0.6], [0.02, -0.015, 0.025]);
    let b = a * motion;
    let weights = [0.0f32, Config::default().tracking.photometric_weight];
    for (weight, anderson) in weights.into_iter().flat_map(|w| [(w, true), (w, false)]) {
        let mut config = Config::default();
        config.tracking.photometric_weight = weight;
        config.tracking.anderson = anderson;
        let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
        let f0 = render(Scene::Corner, &a, w, h, &k, 0);
        let f1 = render(Scene::Corner, &b, w, h, &k, 1);
        let o0 = engine.process(&f0, None, false).unwrap();
        let o1 = engine.process(&f1, None, false).unwrap();
        assert_eq!(
            o0.pose(),
            DMat4::IDENTITY,
            "the first frame defines the world"
        );
        assert_eq!(o1.tracking.state, TrackingState::Ok);
        // The estimate is T_w1 with the world at camera 0: it should equal the motion.
        let err = motion.inverse() * o1.pose();
        let (dt, dr) = (err.w_axis.truncate().length(), rotation_deg(&err));
        println!(
            "photometric weight {weight}, Anderson {anderson}: error {:.3} mm, {dr:.4} deg; health {:?}",
            dt * 1e3,
            o1.tracking.health
        );
        // Measured on lavapipe: depth only 0.030 mm, 0.0005 deg (f32 rounding: a floor, not a
        // margin, for another device); with the photometric term the same, with or without
        // Anderson, since no photometric row is sampled across an occluding edge (0.695 mm,
        // 0.0103 deg before, at a8debe3: the corner's edges pulled the pose). Bound: the
        // depth-only floor for both.
        let (max_dt, max_dr) = (0.1e-3, 0.002);
        assert!(
            dt < max_dt && dr < max_dr,
            "weight {weight}: {dt} m, {dr} deg"
        );
    }
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn tracks_a_colour_taken_at_another_time() {
    // A camera moving at a constant 0.37 m/s and 27 deg/s (12 mm and 0.9 deg per 33 ms frame,
    // as fr1 at its fastest), whose colour is taken 15 ms before its depth from frame 1 on:
    // each colour is ray-cast at the camera's true pose at its own time. Tracked with the
    // colours' timestamps, the poses at the depth's times must be recovered; taking each colour
    // as if it were at its depth's time must do worse.
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let axis = DVec3::new(0.3, -1.0, 0.2).normalize();
    let (omega, v) = (27f64.to_radians(), DVec3::new(0.2, -0.1, 0.3));
    let at =
        |t: f64| DMat4::from_rotation_translation(DQuat::from_axis_angle(axis, omega * t), v * t);
    let colour_dt = -0.015;
    let frames: Vec<Capture> = (0..6)
        .map(|i| {
            let t = i as f64 / 30.0;
            let tc = if i == 0 { t } else { t + colour_dt };
            let mut f = render(Scene::Corner, &at(t), w, h, &k, i);
            f.colour = render(Scene::Corner, &at(tc), w, h, &k, i).colour;
            f.colour_timestamp = tc;
            f
        })
        .collect();
    let mut worst = Vec::new();
    for warp in [true, false] {
        let mut config = Config::default();
        config.maps.colour_time_warp = warp;
        let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
        let mut e_max = (0.0f64, 0.0f64);
        for f in &frames {
            let o = engine.process(f, None, false).unwrap();
            assert_eq!(o.tracking.state, TrackingState::Ok, "frame {}", f.index);
            let e = at(f.timestamp).inverse() * o.pose();
            e_max.0 = e_max.0.max(e.w_axis.truncate().length());
            e_max.1 = e_max.1.max(rotation_deg(&e));
        }
        println!(
            "colour time warp {warp}: worst pose error {:.3} mm, {:.4} deg",
            e_max.0 * 1e3,
            e_max.1
        );
        worst.push(e_max);
    }
    let (with, without) = (worst[0], worst[1]);
    // Measured on lavapipe, since the photometric rows take the depth-noise factor as the
    // point-to-plane rows do and none is sampled across an occluding edge (the colour, which
    // the warp is about, weighs less against the depth beyond 1 m than before): with the warp
    // 0.503 mm, 0.0096 deg; without 0.520 mm, 0.0185 deg (before: 0.800 mm, 0.0228 deg with,
    // 2.634 mm, 0.2508 deg without). Bounds: with the warp the earlier +25 % and +30 %; without
    // it worse in both, its rotation error (0.52 of it with the warp) + 35 %.
    assert!(with.0 < 1e-3 && with.1 < 0.03, "with the warp: {with:?}");
    assert!(
        with.0 < without.0 && with.1 < 0.7 * without.1,
        "with {with:?}, without {without:?}"
    );
    common::assert_no_validation_messages(&ctx);
}

fn assert_finite(o: &arlight::frame::FrameOutput) {
    assert!(o.pose().is_finite(), "pose {:?}", o.pose());
    if let Some(hl) = &o.tracking.health {
        assert!(
            hl.inlier_share.is_finite() && hl.residual.is_finite() && !hl.condition.is_nan(),
            "{hl:?}"
        );
    }
}

#[test]
fn degenerate_input_is_lost_without_nan() {
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let config = Config::default();
    // One untextured plane: rotation about and translation along it are unconstrained.
    let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
    for i in 0..3 {
        let f = render(
            Scene::Plane,
            &pose([0.0, 0.0, 0.0], [0.005 * i as f64, 0.0, 0.0]),
            w,
            h,
            &k,
            i,
        );
        let o = engine.process(&f, None, false).unwrap();
        assert_finite(&o);
        if i > 0 {
            assert_eq!(
                o.tracking.state,
                TrackingState::Lost,
                "plane frame {i}: {:?}",
                o.tracking.health
            );
            assert_eq!(o.pose(), DMat4::IDENTITY, "a lost frame holds the pose");
        }
    }
    // A frame with no valid depth, after a good one.
    let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
    engine
        .process(
            &render(Scene::Corner, &DMat4::IDENTITY, w, h, &k, 0),
            None,
            false,
        )
        .unwrap();
    let o = engine
        .process(
            &render(Scene::Empty, &DMat4::IDENTITY, w, h, &k, 1),
            None,
            false,
        )
        .unwrap();
    assert_finite(&o);
    assert_eq!(o.tracking.state, TrackingState::Lost);
    assert_eq!(o.tracking.health.unwrap().inlier_share, 0.0);
    // ... and tracking goes on against the model when depth comes back.
    let back = pose([0.2, 0.3, 0.0], [0.005, 0.0, 0.0]);
    let o = engine
        .process(&render(Scene::Corner, &back, w, h, &k, 2), None, false)
        .unwrap();
    assert_eq!(o.tracking.state, TrackingState::Ok);
    let e = (o.pose().w_axis.truncate() - back.w_axis.truncate()).length();
    println!(
        "depth back after a frame without: position error {:.4} mm",
        e * 1e3
    );
    // Lavapipe (6ad9f34): 0.556 mm; bound +35 %.
    assert!(e < 0.75e-3, "position error {e} m");
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_sudden_jump_is_lost_then_tracking_resumes() {
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    // The tracker's own rule, without keyframes (with them, see below).
    let mut config = Config::default();
    config.keyframes.enabled = false;
    let reinit = config.tracking.reinit_after as usize;
    let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
    // 4 frames of slow motion, then 1 m forward (every depth 1 m nearer: far outside the
    // 0.10 m gate), where the camera then moves slowly on.
    let path = |i: usize| {
        let jump = if i >= 4 { 1.0 } else { 0.0 };
        pose(
            [0.0, 0.2 * i as f64, 0.0],
            [0.004 * i as f64, 0.0, jump + 0.003 * i as f64],
        )
    };
    let mut states = Vec::new();
    for i in 0..4 + reinit + 4 {
        let o = engine
            .process(&render(Scene::Corner, &path(i), w, h, &k, i), None, false)
            .unwrap();
        assert_finite(&o);
        states.push(o.tracking.state);
        if i >= 4 + reinit {
            // After re-initialisation the world continues from the held pose: the motion since
            // the re-initialising frame is tracked.
            let rel_est = o.pose();
            assert_eq!(
                o.tracking.state,
                TrackingState::Ok,
                "frame {i} after re-initialisation: {:?}",
                o.tracking.health
            );
            assert!(rel_est.is_finite());
        }
    }
    println!("states: {states:?}");
    assert!(states[1..4].iter().all(|s| *s == TrackingState::Ok));
    assert!(
        states[4..4 + reinit]
            .iter()
            .all(|s| *s == TrackingState::Lost),
        "lost from the jump until the re-initialisation"
    );
    // With keyframes, the jump's view overlaps no keyframe: its frames stay lost with the
    // held pose instead of starting an unrelated world.
    let config = Config::default();
    let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
    let mut held = DMat4::IDENTITY;
    for i in 0..4 + reinit + 4 {
        let o = engine
            .process(&render(Scene::Corner, &path(i), w, h, &k, i), None, false)
            .unwrap();
        assert_finite(&o);
        if i == 3 {
            held = o.pose();
        }
        if i >= 4 {
            assert_eq!(o.tracking.state, TrackingState::Lost, "frame {i}");
            assert_eq!(o.pose(), held, "frame {i} holds the pose");
        }
    }
    common::assert_no_validation_messages(&ctx);
}

// ---------------------------------------------------------------------------------------------
// ATE on the recorded sequences and the synthetic room (the arlight binary, validation on).

fn ate_of_run(input: &str, groundtruth: Option<&std::path::Path>, extra: &[&str]) -> f64 {
    let out_tmp = common::temp_dir("ate");
    let out = out_tmp.path();
    let out_s = out.to_str().unwrap().to_string();
    let mut args = vec![
        "run",
        "--headless",
        "--input",
        input,
        "--out",
        &out_s,
        "--set",
        "output.depth_png=false",
    ];
    args.extend_from_slice(extra);
    let (code, stdout, stderr) = common::arlight(&args);
    assert_eq!(code, 0, "arlight run failed:\n{stdout}\n{stderr}");
    let gt = groundtruth
        .map(|p| p.to_path_buf())
        .unwrap_or_else(|| out.join("groundtruth.txt"));
    let report =
        arlight::eval::evaluate_files(&out.join("trajectory.txt"), &gt, 0.0, None).unwrap();
    let frames = std::fs::read_to_string(out.join("frames.csv")).unwrap();
    let lost = frames.lines().filter(|l| l.contains(",lost,")).count();
    let json: serde_json::Value = common::read_json(&out.join("report.json"));
    assert_eq!(json["frames"]["lost"].as_u64(), Some(lost as u64));
    assert!(json["tracking"]["rejected"]["distance"].is_u64());
    println!(
        "{input}: ATE RMSE {:.6} m over {} matched frames, {lost} lost",
        report.ate.rmse, report.matched
    );
    report.ate.rmse
}

#[test]
fn tum_fr1_xyz_trajectory_ate() {
    let dir = common::data_dir().join("tum_fr1_xyz_37");
    let ate = ate_of_run(
        &format!("tum:{}", dir.display()),
        Some(&dir.join("groundtruth.txt")),
        &[],
    );
    assert!(ate <= ATE_FR1, "fr1/xyz ATE {ate} m");
}

#[test]
fn tum_fr3_teddy_trajectory_ate() {
    let dir = common::data_dir().join("tum_fr3_teddy_48");
    let ate = ate_of_run(
        &format!("tum:{}", dir.display()),
        Some(&dir.join("groundtruth.txt")),
        &[],
    );
    assert!(ate <= ATE_FR3, "fr3/teddy ATE {ate} m");
}

/// A TUM folder (named `name`, which gives the camera preset) of every `step`-th depth frame of
/// the recorded sequence `seq`, with all its colour frames: the same scene at 1/step of the
/// frame rate, step times the motion between frames. Its lists name the recording's own files,
/// relative to the folder (a TUM list may not leave it), through links to its `rgb/` and
/// `depth/`.
fn every_nth_depth_frame(seq: &str, name: &str, step: usize) -> tempfile::TempDir {
    let src = common::data_dir().join(seq);
    let dir_tmp = common::temp_dir(name);
    let dir = dir_tmp.path();
    for images in ["rgb", "depth"] {
        std::os::unix::fs::symlink(src.join(images), dir.join(images)).unwrap();
    }
    for (list, step) in [("depth.txt", step), ("rgb.txt", 1)] {
        let text = std::fs::read_to_string(src.join(list)).unwrap();
        let lines: Vec<&str> = text
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .step_by(step)
            .collect();
        std::fs::write(dir.join(list), lines.join("\n") + "\n").unwrap();
    }
    dir_tmp
}

// The same sequences at a lower frame rate (Open3D 0.20 on the same frames: fr1 at half rate
// PointToPlane 0.0051 m, Hybrid 0.0148 m; fr3 at a third PointToPlane 0.042 m, Hybrid 0.045 m).
#[test]
fn tum_fr1_at_half_and_fr3_at_a_third_of_the_frame_rate() {
    for (seq, name, step, bound) in [
        ("tum_fr1_xyz_37", "fr1-half-rate", 2, ATE_FR1_HALF_RATE),
        ("tum_fr3_teddy_48", "fr3-third-rate", 3, ATE_FR3_THIRD_RATE),
    ] {
        let dir_tmp = every_nth_depth_frame(seq, name, step);
        let dir = dir_tmp.path();
        let gt = common::data_dir().join(seq).join("groundtruth.txt");
        let ate = ate_of_run(&format!("tum:{}", dir.display()), Some(&gt), &[]);
        assert!(ate <= bound, "{seq} every {step}th frame: ATE {ate} m");
    }
}

#[test]
fn synthetic_room_trajectory_ate() {
    let ate = ate_of_run("synthetic", None, &[]);
    assert!(ate <= ATE_SYNTHETIC, "synthetic room ATE {ate} m");
}

// The bounds the tests hold the tracker to, in metres: regression guards at the measured ATE
// RMSE plus 15 %, rounded up to 0.1 mm, so that a regression of a fifth fails. Measured on
// lavapipe (deterministic for a given input; 2 shared cores, validation on) since the
// photometric rows take the depth-noise factor too and none is sampled across an occluding
// edge (2026-12-24), with the defaults (the depth-noise weight, photometric weight 0.005, the
// colour sampled at the depth's time and registered through freiburg1's lens): fr1/xyz
// 0.005313 m, fr3/teddy 0.002472 m, the synthetic room 0.000838 m, fr1 at half rate
// 0.005410 m, fr3 at a third 0.002244 m (before, at a8debe3 and 6ad9f34: 0.005462, 0.002490,
// 0.002605, 0.005491, 0.002445). Issue 11's targets are 0.004 (fr1), 0.010 (fr3) and 0.01 (synthetic): fr1 misses
// its target (0.00556 m without the noise weight at photometric weight 0.05; 0.0052 m
// depth-only); fr3 measured 0.00365 m without the noise weight.
const ATE_FR1: f64 = 0.0062;
const ATE_FR3: f64 = 0.0029;
const ATE_SYNTHETIC: f64 = 0.0010;
const ATE_FR1_HALF_RATE: f64 = 0.0063;
const ATE_FR3_THIRD_RATE: f64 = 0.0026;

#[test]
fn constant_velocity_scales_with_the_frame_interval() {
    use arlight::pose::{motion_scale, scale_motion};
    let rotation = DMat4::from_axis_angle(DVec3::new(0.3, -0.8, 0.5).normalize(), 0.04);
    let motion = DMat4::from_translation(DVec3::new(0.01, -0.02, 0.005)) * rotation;
    let close = |a: &DMat4, b: &DMat4| a.abs_diff_eq(*b, 1e-12);
    assert!(close(&scale_motion(&motion, 1.0), &motion));
    assert!(close(&scale_motion(&motion, 0.0), &DMat4::IDENTITY));
    // A rotation about one axis, scaled by 2, is the rotation applied twice.
    assert!(close(&scale_motion(&rotation, 2.0), &(rotation * rotation)));
    let shift = DMat4::from_translation(DVec3::new(0.01, 0.0, -0.03));
    assert!(close(&scale_motion(&shift, 3.0), &(shift * shift * shift)));
    // A dropped frame (twice the interval) doubles the prediction; unknown intervals keep it.
    assert_eq!(motion_scale(0.066, 0.033), 2.0);
    assert_eq!(motion_scale(0.033, 0.0), 1.0);
    assert_eq!(motion_scale(-0.1, 0.033), 1.0);
    assert_eq!(motion_scale(1.0, 0.033), 4.0);
}

#[test]
fn anderson_speeds_up_a_linearly_converging_iteration() {
    use arlight::stages::tracking::Anderson;
    // A model of projective ICP's slow convergence: each update takes only part of the way to
    // the solution x*, 0.3 of it along one direction (a weakly constrained slide) and 0.9 of
    // it along the others, f(x) = -M (x - x*). Plain iterations shrink the error by 0.7 per
    // step; the mixing must reach the same x*, in fewer steps.
    let xs = [0.002, -0.001, 0.0015, 0.003, -0.002, 0.001];
    let d = [0.5f64, -0.3, 0.1, 0.6, 0.4, -0.35];
    let dn = d.iter().map(|v| v * v).sum::<f64>().sqrt();
    let update = |x: &[f64; 6]| -> [f64; 6] {
        let e: [f64; 6] = std::array::from_fn(|i| x[i] - xs[i]);
        let along = (0..6).map(|i| e[i] * d[i]).sum::<f64>() / (dn * dn);
        std::array::from_fn(|i| -(0.9 * e[i] - 0.6 * along * d[i]))
    };
    let solve = |accelerate: bool| {
        let mut x = [0.0f64; 6];
        let mut anderson = Anderson::default();
        for k in 1..=200 {
            let f = update(&x);
            if f.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-12 {
                return (k, x);
            }
            let step = if accelerate {
                anderson.step(&f, 1.0)
            } else {
                f
            };
            for i in 0..6 {
                x[i] += step[i];
            }
        }
        (200, x)
    };
    let (plain, xp) = solve(false);
    let (mixed, xm) = solve(true);
    println!("updates to 1e-12: plain {plain}, Anderson {mixed}");
    for (a, b) in xm.iter().zip(&xs) {
        assert!(
            (a - b).abs() < 1e-11,
            "Anderson converged to {xm:?}, not {xs:?}"
        );
    }
    for (a, b) in xp.iter().zip(&xs) {
        assert!((a - b).abs() < 1e-11);
    }
    assert!(
        plain > 40,
        "the model should converge slowly without mixing: {plain}"
    );
    assert!(
        mixed <= 18,
        "Anderson {mixed} updates against {plain} plain (measured 14 against 58: +30 %)"
    );
}

#[test]
fn colour_from_depth_is_the_velocity_over_the_colour_interval() {
    use arlight::stages::tracking::colour_from_depth;
    // 30 mm along x in 33 ms; the colour 16.5 ms after the depth: the camera has moved 15 mm
    // further, so a point 1 m ahead is 15 mm further left in the colour camera.
    let velocity = DMat4::from_translation(DVec3::new(0.03, 0.0, 0.0));
    let m = colour_from_depth(&velocity, 0.033, 0.0165).unwrap();
    let p = m.transform_point3(DVec3::new(0.0, 0.0, 1.0));
    assert!(p.abs_diff_eq(DVec3::new(-0.015, 0.0, 1.0), 1e-12), "{p}");
    // A colour taken before the depth: the other way.
    let m = colour_from_depth(&velocity, 0.033, -0.033).unwrap();
    assert!(m.abs_diff_eq(velocity, 1e-12));
    // Nothing to correct: the same time, no known motion, or no known interval.
    assert!(colour_from_depth(&velocity, 0.033, 0.0).is_none());
    assert!(colour_from_depth(&DMat4::IDENTITY, 0.033, 0.01).is_none());
    assert!(colour_from_depth(&velocity, 0.0, 0.01).is_none());
}

/// `capture` with the Kinect v1 axial noise (`depth_noise.glsl`, sigma(z) = 0.0012 + 0.0019
/// (z - 0.4)^2 m), Gaussian, from `rng`.
fn with_depth_noise(mut capture: Capture, rng: &mut common::Lcg) -> Capture {
    for z in capture.depth.iter_mut().filter(|z| **z > 0.0) {
        let zf = *z as f64;
        let sigma = 0.0012 + 0.0019 * (zf - 0.4) * (zf - 0.4);
        // Box-Muller.
        let (u1, u2) = (1.0 - rng.unit(), rng.unit());
        let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        *z = (zf + g * sigma) as f32;
    }
    capture
}

/// A plain plane with depth noise: the noise of its normals makes the 6x6 system look
/// constrained along the plane (its condition within tracking.max_condition, which alone would
/// call the frame tracked), but the cross information finds no structure there that the frame
/// and the model share: lost, by the signal condition. The textured corner under the same
/// noise stays tracked, its signal condition well within the bound.
#[test]
fn a_noisy_plane_is_lost_by_its_signal_condition() {
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let config = Config::default();
    let cfg = &config.tracking;
    let mut rng = common::Lcg(7);
    for (name, scene) in [("plane", Scene::Plane), ("corner", Scene::Corner)] {
        let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
        for i in 0..4 {
            let t = pose(
                [0.2 * i as f64, -0.1 * i as f64, 0.0],
                [0.004 * i as f64, 0.0, 0.0],
            );
            let f = with_depth_noise(render(scene, &t, w, h, &k, i), &mut rng);
            let o = engine.process(&f, None, false).unwrap();
            assert_finite(&o);
            let Some(hl) = o.tracking.health else {
                continue;
            };
            println!("{name} frame {i}: {:?}, {hl:?}", o.tracking.state);
            match scene {
                Scene::Plane => {
                    assert!(
                        hl.condition <= cfg.max_condition,
                        "the noise should make the plane's system look conditioned: {hl:?}"
                    );
                    assert!(
                        hl.signal_condition
                            .is_some_and(|c| c > cfg.max_signal_condition),
                        "{hl:?}"
                    );
                    assert_eq!(o.tracking.state, TrackingState::Lost, "{hl:?}");
                    assert_eq!(o.pose(), DMat4::IDENTITY, "a lost frame holds the pose");
                }
                _ => {
                    // Not computed where the half-size system is well conditioned.
                    assert!(
                        hl.signal_condition
                            .is_none_or(|c| c <= 0.1 * cfg.max_signal_condition),
                        "{hl:?}"
                    );
                    assert_eq!(o.tracking.state, TrackingState::Ok, "{hl:?}");
                }
            }
        }
    }
    common::assert_no_validation_messages(&ctx);
}
