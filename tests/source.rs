//! The source stage: the depth registered to a colour taken through a lens (undistortion),
//! against the CPU reference and against the scene ray-cast through the lens.

mod common;

use std::sync::Arc;

use arlight::camera::Distortion;
use arlight::capture::Capture;
use arlight::cpu;
use arlight::gpu::Context;
use arlight::stages::source::Source;
use common::read_back;
use common::scene::{intrinsics, pose, render, render_rays, Scene};
use glam::DVec3;

/// freiburg1's colour lens (TUM's calibration).
const FR1_LENS: Distortion = Distortion {
    k1: 0.2624,
    k2: -0.9531,
    p1: -0.0054,
    p2: 0.0026,
    k3: 1.1633,
};

/// The source stage on the GPU: the registered depth and colour (RGB8) of `frame` with `lens`.
fn gpu_source(ctx: &Arc<Context>, frame: &Capture, lens: &Distortion) -> (Vec<f32>, Vec<u8>) {
    let mut source = Source::new(ctx, frame.width, frame.height).unwrap();
    source.upload(frame).unwrap();
    ctx.submit(None, |rec| {
        source.record(rec, &frame.intrinsics, Some(lens));
        Ok(())
    })
    .unwrap();
    let colour = read_back(ctx, &source.colour)
        .iter()
        .flat_map(|&c| [c as u8, (c >> 8) as u8, (c >> 16) as u8])
        .collect();
    (read_back(ctx, &source.depth), colour)
}

#[test]
fn undistort_matches_cpu_reference() {
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let mut frame = render(
        Scene::Corner,
        &pose([5.0, -8.0, 2.0], [0.05, 0.1, -0.2]),
        w,
        h,
        &k,
        0,
    );
    // Every pixel's colour its own (a hash), so that any wrong texel shows.
    for (i, c) in frame.colour.iter_mut().enumerate() {
        *c = ((i as u32).wrapping_mul(2654435761) >> 24) as u8;
    }
    let (depth, colour) = gpu_source(&ctx, &frame, &FR1_LENS);
    let (want_depth, want_colour) =
        cpu::source::undistort(&frame.depth, &frame.colour, w, h, &k, &FR1_LENS);
    // Pixels that the lens images within 1e-3 pixel of the colour image's edge may fall either
    // side in the kernel's f32: they are left out.
    let (mut cleared, mut mask_wrong, mut off, mut max) = (0, 0, 0, 0);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            if cpu::source::distorted_position(&k, &FR1_LENS, x, y, w, h)
                .1
                .abs()
                < 1e-3
            {
                continue;
            }
            cleared += usize::from(want_depth[i] != frame.depth[i]);
            mask_wrong += usize::from(depth[i] != want_depth[i]);
            for c in 3 * i..3 * i + 3 {
                let d = colour[c].abs_diff(want_colour[c]);
                max = max.max(d);
                off += usize::from(d > 1);
            }
        }
    }
    println!(
        "undistort: {cleared} of {} pixels outside the colour image",
        w * h
    );
    println!("undistort: max channel difference {max}, {off} channels off by more than 1");
    assert!(
        cleared > 0,
        "the corners must fall outside freiburg1's colour image"
    );
    assert_eq!(
        mask_wrong, 0,
        "the cleared depth differs from the reference"
    );
    assert_eq!(
        off, 0,
        "colour differs from the reference by more than 1 / 255"
    );
    common::assert_no_validation_messages(&ctx);
}

/// The normalised pinhole point that the lens `d` images at the normalised point (xd, yd): the
/// fixed point of x = (xd - tangential(x)) / radial(x).
fn undistort_point(d: &Distortion, xd: f64, yd: f64) -> (f64, f64) {
    let (mut x, mut y) = (xd, yd);
    for _ in 0..100 {
        let (u, v) = d.distort(x, y);
        x += xd - u;
        y += yd - v;
    }
    let (u, v) = d.distort(x, y);
    assert!(
        (u - xd).hypot(v - yd) < 1e-10,
        "the inverse distortion did not converge"
    );
    (x, y)
}

#[test]
fn undistort_registers_a_colour_taken_through_a_lens() {
    // Physics: the scene ray-cast through freiburg1's lens (each colour pixel sees the ray that
    // the lens bends onto it), registered by the source stage, must look like the scene
    // ray-cast through the pinhole, at the pixels that keep their depth; and the depth is
    // cleared exactly where the lens does not see the pinhole's ray.
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let t_wc = pose([5.0, -8.0, 2.0], [0.05, 0.1, -0.2]);
    let pinhole = render(Scene::Corner, &t_wc, w, h, &k, 0);
    let lens = render_rays(Scene::Corner, &t_wc, w, h, &k, 0, |x, y| {
        let (xu, yu) = undistort_point(&FR1_LENS, (x - k.cx) / k.fx, (y - k.cy) / k.fy);
        DVec3::new(xu, yu, 1.0)
    });
    let frame = Capture {
        colour: lens.colour.clone(),
        ..pinhole.clone()
    };
    let (depth, colour) = gpu_source(&ctx, &frame, &FR1_LENS);
    // The mean channel error over the pixels that keep their depth, against the pinhole's.
    let mean_err = |c: &[u8]| {
        let (mut sum, mut n) = (0.0, 0usize);
        for i in 0..(w * h) as usize {
            if depth[i] > 0.0 {
                for ch in 0..3 {
                    sum += (c[3 * i + ch] as f64 - pinhole.colour[3 * i + ch] as f64).abs();
                    n += 1;
                }
            }
        }
        sum / n as f64
    };
    let (registered, raw) = (mean_err(&colour), mean_err(&lens.colour));
    println!("lens colour against the pinhole's: mean |error| {registered:.2} registered, {raw:.2} as taken (of 255)");
    // Lavapipe (a8debe3): 0.33 registered, 7.22 as taken (a ratio of 0.046); bounds +30 %.
    assert!(
        registered < 0.43,
        "registered colour error {registered:.2} / 255"
    );
    assert!(
        registered < 0.06 * raw,
        "registration gains too little: {registered:.2} against {raw:.2}"
    );
    // Cleared depth: where the lens images the pixel's ray outside the colour image (a margin
    // of 1e-3 pixel for the kernel's f32).
    let mut wrong = 0;
    for y in 0..h {
        for x in 0..w {
            let (u, v) = FR1_LENS.distort_pixel(&k, x as f64, y as f64);
            let margin = u.min(v).min(w as f64 - 1.0 - u).min(h as f64 - 1.0 - v);
            let i = (y * w + x) as usize;
            let kept = depth[i] > 0.0;
            if margin.abs() > 1e-3 && kept != (margin >= 0.0 && pinhole.depth[i] > 0.0) {
                wrong += 1;
            }
        }
    }
    assert_eq!(
        wrong, 0,
        "{wrong} pixels' depth kept or cleared against the lens geometry"
    );
    common::assert_no_validation_messages(&ctx);
}
