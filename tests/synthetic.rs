//! The synthetic room: its depth matches the analytic distance to the known geometry, and its
//! camera paths (`synthetic.path`) do what they say: two smooth laps inside the room at a
//! trackable pace, and a look at the ceiling alone.

mod common;

use arlight::config::{SyntheticConfig, SyntheticPath};
use arlight::io::synthetic::{
    lap_of, Scene, SyntheticSource, CEILING_FRAMES, LAP_FRAMES, ROOM_MAX, ROOM_MIN, TABLE_TOP_Y,
    TWO_LAPS_FRAMES,
};
use arlight::io::FrameSource;
use glam::{DMat4, DVec3};

fn first_frame(noise: bool) -> arlight::capture::Capture {
    let ctx = common::context();
    let cfg = SyntheticConfig {
        noise,
        ..Default::default()
    };
    let mut s = SyntheticSource::new(&ctx, &cfg, None).unwrap();
    let f = s.next_frame().unwrap().unwrap();
    common::assert_no_validation_messages(&ctx);
    f
}

/// The camera z at which the ray through pixel (u, v) of the first (identity) camera meets the
/// plane y = `plane_y` (x right, y down, z forward).
fn z_on_horizontal_plane(f: &arlight::capture::Capture, v: f64, plane_y: f64) -> f64 {
    plane_y / ((v - f.intrinsics.cy) / f.intrinsics.fy)
}

#[test]
fn exact_depth_matches_the_geometry() {
    let f = first_frame(false);
    let at = |u: usize, v: usize| f.depth[v * f.width as usize + u] as f64;
    assert_eq!(
        f.ground_truth.unwrap(),
        glam::DMat4::IDENTITY,
        "the path starts at the identity"
    );
    // The optical axis meets the back wall (z = 4.0), left of the window.
    assert!(
        (at(320, 240) - ROOM_MAX[2]).abs() < 1e-4,
        "centre: {}",
        at(320, 240)
    );
    // Pixel (320, 400) looks down onto the table top.
    let z = z_on_horizontal_plane(&f, 400.0, TABLE_TOP_Y);
    assert!((1.3..2.1).contains(&z), "the ray meets the table top");
    assert!(
        (at(320, 400) - z).abs() < 1e-4,
        "table: {} vs {z}",
        at(320, 400)
    );
    // Pixel (60, 470) sees the floor (y = 1.2) beyond the table and beside the sofa.
    let z = z_on_horizontal_plane(&f, 470.0, ROOM_MAX[1]);
    assert!(
        (at(60, 470) - z).abs() < 1e-4,
        "floor: {} vs {z}",
        at(60, 470)
    );
}

#[test]
fn noisy_depth_is_kinect_like() {
    let exact = first_frame(false);
    let noisy = first_frame(true);
    let (mut missing, mut valid, mut over) = (0usize, 0usize, 0usize);
    for (e, n) in exact.depth.iter().zip(&noisy.depth) {
        if *n == 0.0 {
            missing += 1;
            continue;
        }
        valid += 1;
        // Kinect v1 axial noise (Nguyen et al. 2012): sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2.
        let sigma = 0.0012 + 0.0019 * (e - 0.4) * (e - 0.4);
        if (n - e).abs() > 3.0 * sigma {
            over += 1;
        }
    }
    let share = missing as f64 / exact.depth.len() as f64;
    assert!(share > 0.002 && share < 0.05, "missing share {share}");
    // A Gaussian exceeds 3 sigma 0.27 % of the time.
    let over_share = over as f64 / valid as f64;
    assert!(
        over_share > 0.0005 && over_share < 0.006,
        "share beyond 3 sigma: {over_share}"
    );
}

/// Largest position step (m) and rotation step (radians) between consecutive frames, and the
/// largest change of the position step (m per frame, per frame: a jump in velocity).
fn steps(poses: &[DMat4]) -> (f64, f64, f64) {
    let pos = |m: &DMat4| m.w_axis.truncate();
    let (mut dp, mut dr, mut dv) = (0.0f64, 0.0f64, 0.0f64);
    for w in poses.windows(2) {
        dp = dp.max((pos(&w[1]) - pos(&w[0])).length());
        let r = (w[0].inverse() * w[1]).to_scale_rotation_translation().1;
        dr = dr.max(r.to_axis_angle().1.abs());
    }
    for w in poses.windows(3) {
        let a = pos(&w[1]) - pos(&w[0]);
        let b = pos(&w[2]) - pos(&w[1]);
        dv = dv.max((b - a).length());
    }
    (dp, dr, dv)
}

fn path_poses(path: SyntheticPath, n: usize) -> Vec<DMat4> {
    path.ground_truth(n).into_iter().map(|(_, p)| p).collect()
}

#[test]
fn tour_is_the_default_path() {
    let cfg = SyntheticConfig::default();
    assert_eq!(cfg.path, SyntheticPath::Tour);
    let gt = arlight::io::synthetic::ground_truth(cfg.frames);
    for (i, (_, p)) in gt.iter().enumerate() {
        assert_eq!(*p, arlight::io::synthetic::pose(i, cfg.frames));
    }
}

#[test]
fn two_laps_circle_the_room_smoothly_at_a_trackable_pace() {
    let n = TWO_LAPS_FRAMES;
    assert!(n >= 600, "{n} frames");
    let poses = path_poses(SyntheticPath::TwoLaps, n);
    assert_eq!(poses[0], DMat4::IDENTITY, "the path starts at the identity");
    assert_eq!(lap_of(0), 0);
    assert_eq!(lap_of(n - 1), 1, "two laps in {n} frames");
    assert_eq!(lap_of(n), 2);
    // A full turn each lap: the viewing direction (camera z, horizontal) goes once round.
    let mut turned = 0.0;
    for w in poses.windows(2) {
        let (a, b) = (w[0].z_axis.truncate(), w[1].z_axis.truncate());
        turned += (a.x * b.z - a.z * b.x).atan2(a.x * b.x + a.z * b.z);
    }
    let turns = turned.abs() / std::f64::consts::TAU;
    assert!((turns - 2.0).abs() < 0.02, "{turns} turns");
    // Inside the closed room, 0.3 m off its walls, and never inside a piece of furniture.
    let scene = Scene::room();
    for (i, p) in poses.iter().enumerate() {
        let c = p.w_axis.truncate();
        for k in 0..3 {
            assert!(
                c[k] > ROOM_MIN[k] + 0.3 && c[k] < ROOM_MAX[k] - 0.3,
                "frame {i} at {c}"
            );
        }
        for (b, _) in scene.surfaces.iter().filter(|(b, _)| b.name != "room") {
            let d = (c - DVec3::from(b.centre)).abs() - DVec3::from(b.half_extent);
            assert!(d.max_element() > 0.1, "frame {i} at {c} is in {}", b.name);
        }
        // The table's middle is in view (its projection inside the image, in front).
        let q = p
            .inverse()
            .transform_point3(DVec3::new(0.0, TABLE_TOP_Y, 1.7));
        assert!(q.z > 0.5, "frame {i}: the table is behind");
        assert!(
            (q.x / q.z).abs() < 0.3 && (q.y / q.z).abs() < 0.3,
            "frame {i}: the table is out of view ({q})"
        );
    }
    // Speeds: the tour of 120 frames turns faster per frame than these laps walk and turn.
    let (dp, dr, dv) = steps(&poses);
    let (tour_dp, tour_dr, _) = steps(&path_poses(SyntheticPath::Tour, 120));
    println!(
        "two-laps: at most {:.1} mm and {:.2} deg per frame, velocity change {:.2} mm/frame^2; \
         tour: {:.1} mm and {:.2} deg",
        dp * 1e3,
        dr.to_degrees(),
        dv * 1e3,
        tour_dp * 1e3,
        tour_dr.to_degrees()
    );
    assert!(dp < 0.03, "{dp} m per frame (0.9 m/s)");
    assert!(dr < tour_dr, "{dr} rad per frame, the tour's {tour_dr}");
    // Smooth: from one frame to the next the velocity changes by under a tenth of the speed
    // (measured: at most 1.0 mm/frame against 23 mm/frame; the turns' centripetal part).
    assert!(dv < 0.1 * dp, "the velocity jumps by {dv} m/frame");
    // The second lap passes near the first (within 0.2 m of some pose of it, looking within
    // 20 degrees of its direction there) but is not the same path.
    let lap1: Vec<&DMat4> = (0..n)
        .filter(|&i| lap_of(i) == 0)
        .map(|i| &poses[i])
        .collect();
    let mut farthest = 0.0f64;
    for i in (0..n).filter(|&i| lap_of(i) == 1) {
        let p = &poses[i];
        let near = lap1
            .iter()
            .filter(|q| q.z_axis.truncate().dot(p.z_axis.truncate()) > 20f64.to_radians().cos())
            .map(|q| (q.w_axis - p.w_axis).truncate().length())
            .fold(f64::INFINITY, f64::min);
        assert!(near < 0.2, "frame {i} is {near} m from the first lap");
        farthest = farthest.max(near);
    }
    assert!(farthest > 0.01, "the laps are the same: {farthest} m apart");
    assert!(LAP_FRAMES * 2 < n);
}

/// The "ceiling" path, rendered without noise: at least 20 frames in a row see only the
/// ceiling's plain plaster (every point on the plane y = -1.4, one colour), and the table fills
/// part of the view before and after.
#[test]
fn ceiling_path_sees_the_ceiling_alone_for_20_frames() {
    let ctx = common::context();
    let cfg = SyntheticConfig {
        noise: false,
        width: 160,
        height: 120,
        frames: CEILING_FRAMES,
        path: SyntheticPath::Ceiling,
        ..Default::default()
    };
    let mut s = SyntheticSource::new(&ctx, &cfg, None).unwrap();
    let k = s.intrinsics();
    let (mut run, mut longest, mut start_at, mut first) = (0usize, 0usize, 0, None);
    let mut table_seen = [false, false];
    while let Some(f) = s.next_frame().unwrap() {
        let t = f.ground_truth.unwrap();
        let (mut ceiling, mut other, mut table) = (0usize, 0usize, 0usize);
        for v in 0..f.height as usize {
            for u in 0..f.width as usize {
                let z = f.depth[v * f.width as usize + u] as f64;
                assert!(z > 0.0, "exact depth is never missing in a closed room");
                let p = t.transform_point3(DVec3::new(
                    (u as f64 - k.cx) / k.fx * z,
                    (v as f64 - k.cy) / k.fy * z,
                    z,
                ));
                if (p.y - ROOM_MIN[1]).abs() < 2e-3 {
                    ceiling += 1;
                } else {
                    other += 1;
                }
                if (p.y - TABLE_TOP_Y).abs() < 1e-3 {
                    table += 1;
                }
            }
        }
        // Of one colour: plain plaster (the tracker's intensity has nothing to hold on to).
        let (lo, hi) = f
            .colour
            .iter()
            .fold((255u8, 0u8), |(lo, hi), c| (lo.min(*c), hi.max(*c)));
        let alone = other == 0 && ceiling > 0 && hi - lo <= 2;
        if alone {
            run += 1;
            if run > longest {
                longest = run;
                start_at = f.index + 1 - run;
            }
            first.get_or_insert(f.index);
        } else {
            run = 0;
        }
        // The table top fills a good part of the view before and after.
        if table * 20 > f.depth.len() {
            table_seen[first.is_some() as usize] = true;
        }
    }
    common::assert_no_validation_messages(&ctx);
    println!("the ceiling alone: {longest} frames from frame {start_at}");
    assert!(longest >= 20, "{longest} frames of the ceiling alone");
    assert!(
        table_seen[0] && table_seen[1],
        "the table before and after: {table_seen:?}"
    );
}

#[test]
fn bad_synthetic_path_is_refused() {
    common::expect_bad(&["--set", "synthetic.path=three-laps"], "three-laps");
    common::expect_bad(&["--set", "synthetic.path=three-laps"], "two-laps");
}
