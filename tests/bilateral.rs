//! The GPU bilateral filter against its CPU reference, and against the geometry of a plane.

mod common;

use arlight::config::BilateralConfig;
use arlight::gpu::{Buffer, Memory};
use arlight::stages::bilateral::Bilateral;

/// Depth with what the filter must respect: a slanted plane, a 1 m step, a 12 cm step (over
/// 3 sigma_range = 9 cm), random missing pixels, a missing block and noise.
fn test_depth(w: usize, h: usize) -> Vec<f32> {
    let mut state = 12345u32;
    let mut rand = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state as f32 / u32::MAX as f32
    };
    let mut d = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut z = 1.0 + 0.002 * x as f32 + 0.001 * y as f32;
            if x > w / 2 {
                z += 1.0;
            }
            if y > h / 2 {
                z += 0.12;
            }
            z += 0.004 * (rand() - 0.5);
            let hole = rand() < 0.08 || (x > 10 && x < 20 && y > 5 && y < 12);
            d[y * w + x] = if hole { 0.0 } else { z };
        }
    }
    d
}

fn run_gpu(depth: &[f32], w: u32, h: u32, cfg: &BilateralConfig) -> Vec<f32> {
    let ctx = common::context();
    let stage = Bilateral::new(&ctx, cfg).unwrap();
    let n = (w * h) as usize;
    let upload = Buffer::from_slice(&ctx, "raw.upload", depth).unwrap();
    let raw = Buffer::<f32>::new(&ctx, "raw", n, Memory::Device)
        .unwrap()
        .with_texels()
        .unwrap();
    let filtered = Buffer::<f32>::new(&ctx, "filtered", n, Memory::Device).unwrap();
    let read = Buffer::<f32>::new(&ctx, "read", n, Memory::Readback).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&upload, &raw);
        stage.record(rec, &raw, &filtered, w, h);
        rec.copy(&filtered, &read);
        Ok(())
    })
    .unwrap();
    let out = read.read().unwrap().to_vec();
    common::assert_no_validation_messages(&ctx);
    out
}

#[test]
fn gpu_matches_cpu_reference() {
    // 322 x 241: a width that is not a multiple of the 4 pixels an invocation filters.
    for (w, h) in [(322usize, 241usize), (640, 480)] {
        let depth = test_depth(w, h);
        let cfg = BilateralConfig::default();
        let gpu = run_gpu(&depth, w as u32, h as u32, &cfg);
        let cpu = arlight::cpu::bilateral::bilateral(&depth, w, h, &cfg);
        let mut max_err = 0.0f32;
        for i in 0..w * h {
            if depth[i] == 0.0 {
                assert_eq!(
                    gpu[i], 0.0,
                    "a missing centre must stay missing (pixel {i})"
                );
            }
            max_err = max_err.max((gpu[i] - cpu[i]).abs());
        }
        println!("{w}x{h}: max |gpu - cpu| = {max_err:e} m");
        // Rounding, not approximation: the result moves by at most max|dz| (3 sigma = 9 cm)
        // times the relative error of the weights. Measured on lavapipe: 1.7 um at most (its
        // exp() is less exact than Rust's f32 exp); 5 um is 0.4 % of the Kinect's 1.2 mm noise.
        assert!(max_err < 5e-6, "{w}x{h}: max error {max_err} m");
    }
}

#[test]
fn small_images_and_near_depths_match_cpu_reference() {
    // Images narrower or shorter than the window, widths that end inside a strip (12: a
    // multiple of 4, written as vec4s, not of 8), heights that end inside a strip of
    // rows; depths nearer than the cutoff (9 cm) beside missing pixels, so that a missing
    // neighbour is refused because it is missing, not because it is far.
    for (w, h) in [(1usize, 1usize), (3, 2), (5, 7), (9, 33), (12, 5), (13, 70)] {
        let mut depth = test_depth(w, h);
        for (i, z) in depth.iter_mut().enumerate() {
            if *z > 0.0 && i % 3 == 0 {
                *z = 0.02 + 0.001 * (i % 7) as f32;
            }
        }
        let cfg = BilateralConfig::default();
        let gpu = run_gpu(&depth, w as u32, h as u32, &cfg);
        let cpu = arlight::cpu::bilateral::bilateral(&depth, w, h, &cfg);
        for i in 0..w * h {
            assert!(
                (gpu[i] - cpu[i]).abs() < 5e-6,
                "{w}x{h} pixel {i}: gpu {} cpu {} (depth {})",
                gpu[i],
                cpu[i],
                depth[i]
            );
        }
    }
}

#[test]
fn other_radius_matches_cpu_reference() {
    let (w, h) = (97usize, 63usize);
    let depth = test_depth(w, h);
    for radius in [1, 5] {
        let cfg = BilateralConfig {
            radius,
            sigma_space: 2.0,
            sigma_range: 0.02,
        };
        let gpu = run_gpu(&depth, w as u32, h as u32, &cfg);
        let cpu = arlight::cpu::bilateral::bilateral(&depth, w, h, &cfg);
        let max_err = gpu
            .iter()
            .zip(&cpu)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(max_err < 5e-6, "radius {radius}: max error {max_err} m");
    }
}

#[test]
fn keeps_a_plane_and_its_edges() {
    // Geometry, not the reference: on a noise-free slanted plane, a symmetric window of taps
    // averages a linear function to its centre value; across a 1 m step nothing leaks.
    let (w, h) = (64usize, 48usize);
    let mut depth = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            depth[y * w + x] =
                1.5 + 0.001 * x as f32 + 0.0005 * y as f32 + if x >= 32 { 1.0 } else { 0.0 };
        }
    }
    let out = run_gpu(&depth, w as u32, h as u32, &BilateralConfig::default());
    for y in 3..h - 3 {
        for x in (3..29).chain(35..w - 3) {
            let i = y * w + x;
            assert!(
                (out[i] - depth[i]).abs() < 2e-6,
                "plane pixel ({x},{y}): {} vs {}",
                out[i],
                depth[i]
            );
        }
        // Next to the step, only the own side counts: the result stays on the own side.
        assert!((out[y * w + 31] - depth[y * w + 31]).abs() < 0.01);
        assert!((out[y * w + 32] - depth[y * w + 32]).abs() < 0.01);
    }
}
