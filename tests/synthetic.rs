//! The synthetic room: its depth matches the analytic distance to the known geometry.

mod common;

use arlight::config::SyntheticConfig;
use arlight::io::synthetic::{SyntheticSource, ROOM_MAX, TABLE_TOP_Y};
use arlight::io::FrameSource;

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
