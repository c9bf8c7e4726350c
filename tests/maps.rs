//! The maps stage: the pyramid, normals and intensity against their CPU references, the
//! intensity moved to the depth's time (the colour time warp), and the packed normals.

mod common;

use std::sync::Arc;

use arlight::camera::Intrinsics;
use arlight::config::{AccumulateConfig, MapsConfig};
use arlight::cpu;
use arlight::gpu::{Buffer, Context};
use arlight::stages::accumulate::Accumulate;
use arlight::stages::maps::{MapSet, Maps};
use common::scene::{colour_moved, cpu_maps, pose, rough_frame, ColourMoved};
use common::{max_abs_diff, pack_rgb, read_back, upload};
use glam::DMat4;

#[test]
fn maps_match_cpu_reference() {
    let ctx = common::context();
    // The kernels write 4 pixels at a time, as one aligned store when the row (or, for the
    // intensity, the image) is a multiple of 4 pixels long, word by word otherwise. 322 x 242
    // has levels of 161 x 121 and 80 x 60; 321 x 241 (an odd pixel count) 160 x 120 and 80 x 60.
    for (w, h) in [(322u32, 242u32), (321, 241)] {
        maps_match_cpu_reference_at(&ctx, w, h);
    }
    common::assert_no_validation_messages(&ctx);
}

fn maps_match_cpu_reference_at(ctx: &Arc<Context>, w: u32, h: u32) {
    let ctx = ctx.clone();
    let cfg = MapsConfig::default();
    let f = rough_frame(w, h, &DMat4::IDENTITY);
    let k = f.intrinsics;
    let maps = Maps::new(&ctx, &cfg).unwrap();
    let set = MapSet::new(&ctx, "test", w, h, cfg.levels).unwrap();
    let (cu, cd) = upload(&ctx, &pack_rgb(&f.colour));
    let du = Buffer::from_slice(&ctx, "depth.upload", &f.depth).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&cu, &cd);
        rec.copy(&du, &set.levels[0].depth);
        maps.record_intensity(rec, &cd, &set, &k);
        maps.record(rec, &set, &k);
        Ok(())
    })
    .unwrap();
    let intensity = cpu::maps::intensity(&f.colour);
    let cpu = cpu_maps(&f.depth, &intensity, w as usize, h as usize, &k, &cfg);
    for (l, (lv, c)) in set.levels.iter().zip(&cpu).enumerate() {
        assert_eq!(
            (lv.width as usize, lv.height as usize),
            (c.3, c.4),
            "level {l} size"
        );
        let d = read_back(&ctx, &lv.depth);
        let i = read_back(&ctx, &lv.intensity);
        let n = read_back(&ctx, &lv.normal);
        let (ed, ei) = (max_abs_diff(&d, &c.0), max_abs_diff(&i, &c.1));
        // Validity is a yes/no decision on the same depths: it must agree exactly.
        assert!(
            n.iter().zip(&c.2).all(|(a, b)| (*a == 0) == (*b == 0)),
            "level {l}: valid normals differ"
        );
        let mut en = 0.0f32;
        for (a, b) in n.iter().zip(&c.2).filter(|(a, _)| **a != 0) {
            let (na, nb) = (
                arlight::abi::packing::unpack_normal(*a),
                arlight::abi::packing::unpack_normal(*b),
            );
            en = en.max((na - nb).abs().max_element());
        }
        println!(
            "{w}x{h} level {l}: max |gpu - cpu| depth {ed:e} m, intensity {ei:e}, normal {en:e}"
        );
        // Float rounding only (fused multiply-adds, division order), which another device
        // rounds its own way: 2 um for depth, 1e-5 for intensity (lavapipe, a8debe3: both 0).
        // Normals: lavapipe at most 5.8e-5, within the packing (packed_normals_round_trip:
        // 6.2e-5 rad, half a step); 1.5e-4 lets a rounding tip a normal into the next code.
        assert!(ed < 2e-6, "level {l}: depth {ed}");
        assert!(ei < 1e-5, "level {l}: intensity {ei}");
        assert!(en < 1.5e-4, "level {l}: normal {en}");
        assert!(
            c.2.iter().filter(|&&b| b != 0).count() > c.3 * c.4 / 4,
            "level {l}: the test should have valid normals"
        );
    }
}

/// The intensity a new map takes from the colour `rgb` and the depth `depth`: maps_intensity,
/// then accumulate_merge (starting the map anew) with `colour_from_depth`.
fn gpu_intensity(
    ctx: &Arc<Context>,
    rgb: &[u8],
    depth: &[f32],
    (w, h): (u32, u32),
    k: &Intrinsics,
    colour_from_depth: Option<&DMat4>,
) -> Vec<f32> {
    let maps = Maps::new(ctx, &MapsConfig::default()).unwrap();
    let mut acc = Accumulate::new(ctx, &AccumulateConfig::default(), w, h).unwrap();
    let set = MapSet::new(ctx, "test", w, h, 1).unwrap();
    let (cu, cd) = upload(ctx, &pack_rgb(rgb));
    let du = Buffer::from_slice(ctx, "depth.upload", depth).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&cu, &cd);
        rec.copy(&du, &set.levels[0].depth);
        maps.record_intensity(rec, &cd, &set, k);
        let l0 = &set.levels[0];
        acc.record(rec, &l0.depth, &l0.intensity, None, colour_from_depth, k);
        Ok(())
    })
    .unwrap();
    read_back(ctx, acc.intensity())
}

#[test]
fn colour_warp_matches_cpu_reference() {
    let ctx = common::context();
    let (w, h) = (322u32, 242u32);
    let f = rough_frame(w, h, &DMat4::IDENTITY);
    let m = pose([0.4, -0.7, 0.2], [0.012, -0.006, 0.02]);
    let gpu = gpu_intensity(&ctx, &f.colour, &f.depth, (w, h), &f.intrinsics, Some(&m));
    let cpu = cpu::maps::intensity_at_depth_time(
        &cpu::maps::intensity(&f.colour),
        &f.depth,
        w as usize,
        h as usize,
        &f.intrinsics,
        &m.as_mat4(),
    );
    let plain = cpu::maps::intensity(&f.colour);
    let moved = cpu
        .iter()
        .zip(&plain)
        .filter(|(a, b)| (*a - *b).abs() > 1e-3)
        .count();
    let e = max_abs_diff(&gpu, &cpu);
    println!(
        "warped intensity: max |gpu - cpu| {e:e}; {moved} of {} pixels changed by the warp",
        cpu.len()
    );
    // Float rounding only (the projection, the bilinear weights): lavapipe 5.2e-6 (a8debe3);
    // 4 times that for another device's rounding.
    assert!(e < 2e-5, "max difference {e}");
    assert!(moved > cpu.len() / 4, "the warp should move most pixels");
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn colour_warp_restores_the_intensity_at_the_depth_time() {
    // The camera moves between the depth image (pose a) and the colour image (pose b): the
    // colour taken at b, warped with a's depth and the true motion, must look like the colour
    // taken at a, by the scene's own geometry (ray-cast twice), far closer than unwarped.
    let ctx = common::context();
    let ColourMoved {
        k,
        fa,
        fb,
        colour_from_depth,
        ..
    } = colour_moved();
    let (w, h) = (fa.width, fa.height);
    let truth = cpu::maps::intensity(&fa.colour);
    let warped = gpu_intensity(
        &ctx,
        &fb.colour,
        &fa.depth,
        (w, h),
        &k,
        Some(&colour_from_depth),
    );
    let plain = gpu_intensity(&ctx, &fb.colour, &fa.depth, (w, h), &k, None);
    // Mean |error| over the pixels with depth (the sphere's and the box's occlusion edges
    // included).
    let mean_err = |v: &[f32]| {
        let e: Vec<f32> = v
            .iter()
            .zip(&truth)
            .zip(&fa.depth)
            .filter(|(_, &d)| d > 0.0)
            .map(|((x, t), _)| (x - t).abs())
            .collect();
        e.iter().sum::<f32>() / e.len() as f32
    };
    let (ew, ep) = (mean_err(&warped), mean_err(&plain));
    println!("mean |intensity - intensity at the depth time|: warped {ew:.4}, unwarped {ep:.4}");
    assert!(
        ep > 0.01,
        "the motion should change the colour image ({ep})"
    );
    // Lavapipe (a8debe3): warped 0.0017, unwarped 0.0207, a ratio of 0.082; bound +30 %.
    assert!(ew < 0.11 * ep, "warped {ew} against unwarped {ep}");
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn packed_normals_round_trip() {
    use arlight::abi::packing::{pack_normal, unpack_normal};
    use glam::Vec3;
    // Directions over the whole sphere (a Fibonacci spiral), the axes and the octahedron's
    // fold (z = 0): within 1e-4 rad after packing, and never the "no normal" word 0 except
    // for +z itself.
    let mut dirs: Vec<Vec3> = (0..20000)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 20000.0;
            let a = i as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            Vec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect();
    dirs.extend([Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, -Vec3::Z]);
    dirs.extend((0..360).map(|d| {
        let a = (d as f32).to_radians();
        Vec3::new(a.cos(), a.sin(), 0.0)
    }));
    let mut worst = 0.0f32;
    for n in dirs {
        let bits = pack_normal(n);
        assert_ne!(bits, 0, "{n}");
        // |a x b| = sin of the angle: exact for small angles, where f32 acos is not.
        worst = worst.max(unpack_normal(bits).cross(n).length());
    }
    println!("worst packed normal error {worst:e} rad");
    // Measured 6.22e-5 rad (CPU code, the same everywhere); bound +30 %.
    assert!(worst < 8e-5, "{worst}");
    assert_eq!(pack_normal(Vec3::Z), 0);
}
