//! The accumulate stage: the merge against its CPU reference (the three cases of eq. 1), and
//! the warp of the kept model keeping the surfaces where the scene has them.

mod common;

use std::sync::Arc;

use arlight::config::{AccumulateConfig, MapsConfig};
use arlight::cpu;
use arlight::gpu::{Buffer, Context};
use arlight::stages::accumulate::Accumulate;
use common::scene::{intrinsics, pose, render, rough_frame, Scene};
use common::{read_back, upload};
use glam::DMat4;

#[test]
fn accumulate_matches_cpu_reference() {
    let ctx = common::context();
    // The merge writes 4 pixels at a time: as one aligned store per map when the width is a
    // multiple of 4 (320), word by word otherwise (322).
    for (w, h) in [(320u32, 240u32), (322, 241)] {
        accumulate_matches_cpu_reference_at(&ctx, w, h);
    }
    common::assert_no_validation_messages(&ctx);
}

fn accumulate_matches_cpu_reference_at(ctx: &Arc<Context>, w: u32, h: u32) {
    let ctx = ctx.clone();
    let k = intrinsics(w);
    let cfg = AccumulateConfig::default();
    let model = rough_frame(w, h, &DMat4::IDENTITY);
    let frame_pose = pose([0.5, 2.0, -0.5], [0.05, 0.01, -0.04]);
    let mut new = rough_frame(w, h, &frame_pose);
    // A moved object (more than delta away) in one corner of the new frame.
    for y in 0..40 {
        for x in 0..60 {
            let i = (y * w + x) as usize;
            if new.depth[i] > 0.0 {
                new.depth[i] -= 0.3;
            }
        }
    }
    let (mi, ni) = (
        cpu::maps::intensity(&model.colour),
        cpu::maps::intensity(&new.colour),
    );
    let mut acc = Accumulate::new(&ctx, &cfg, w, h).unwrap();
    let bufs: Vec<Buffer<f32>> = [&model.depth, &mi, &new.depth, &ni]
        .iter()
        .map(|d| {
            let (up, dev) = upload(&ctx, d);
            ctx.submit(None, |rec| {
                rec.copy(&up, &dev);
                Ok(())
            })
            .unwrap();
            dev
        })
        .collect();
    let t_cm = frame_pose.inverse();
    // The new colour taken at another time than its depth: the new intensity is sampled through
    // this depth -> colour camera transform.
    let colour = pose([0.2, -0.3, 0.1], [0.004, -0.002, 0.003]);
    let step = MapsConfig::default().normal_step as usize;
    let normal = cpu::maps::normals(&model.depth, w as usize, h as usize, &k, step);
    let (nu, nd) = upload(&ctx, &normal);
    ctx.submit(None, |rec| {
        rec.copy(&nu, &nd);
        acc.record(rec, &bufs[0], &bufs[1], None, None, &k);
        acc.record(
            rec,
            &bufs[2],
            &bufs[3],
            Some((&t_cm, &nd)),
            Some(&colour),
            &k,
        );
        Ok(())
    })
    .unwrap();
    let (gd, gi) = (
        read_back(&ctx, acc.depth()),
        read_back(&ctx, acc.intensity()),
    );
    let (cd, ci) = cpu::accumulate::accumulate(
        &model.depth,
        &mi,
        &new.depth,
        &ni,
        Some((&t_cm.as_mat4(), &normal)),
        Some(&colour.as_mat4()),
        w as usize,
        h as usize,
        &k,
        &cfg,
    );
    // A warped point within rounding of a pixel boundary may land in the neighbour: allow
    // 0.1 % of the pixels to differ; the rest agree to float rounding (1 um).
    let n = (w * h) as usize;
    let differ = (0..n)
        .filter(|&i| (gd[i] - cd[i]).abs() > 1e-6 || (gi[i] - ci[i]).abs() > 1e-5)
        .count();
    println!("accumulate {w}x{h}: {differ} of {n} pixels differ");
    assert!(differ <= n / 1000, "{differ} pixels differ");
    assert!(gd.iter().chain(&gi).all(|v| v.is_finite()));
    // The three cases of eq. 1 all occur.
    let kept = (0..n)
        .filter(|&i| new.depth[i] == 0.0 && cd[i] > 0.0)
        .count();
    let taken = (0..n)
        .filter(|&i| new.depth[i] > 0.0 && cd[i] == new.depth[i])
        .count();
    let blended = (0..n)
        .filter(|&i| new.depth[i] > 0.0 && cd[i] != new.depth[i])
        .count();
    assert!(
        kept > 100 && taken > 100 && blended > n / 4,
        "kept {kept}, taken {taken}, blended {blended}"
    );
    // Same input, same bits.
    let mut acc2 = Accumulate::new(&ctx, &cfg, w, h).unwrap();
    ctx.submit(None, |rec| {
        acc2.record(rec, &bufs[0], &bufs[1], None, None, &k);
        acc2.record(
            rec,
            &bufs[2],
            &bufs[3],
            Some((&t_cm, &nd)),
            Some(&colour),
            &k,
        );
        Ok(())
    })
    .unwrap();
    assert!(read_back(&ctx, acc2.depth()) == gd && read_back(&ctx, acc2.intensity()) == gi);
}

#[test]
fn accumulate_warp_keeps_the_surfaces_in_place() {
    // The exact depth of the scene at pose a, warped into pose b and kept (the new frame has no
    // depth), must be the scene's exact depth at b, by ray-casting: each pixel's depth where its
    // own ray meets the surface, also on the floor and walls seen at a slant, to far less than
    // the half-pixel offsets of the splat (about 2 mm of depth on the floor here).
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let a = pose([1.0, -2.0, 0.5], [0.02, -0.01, 0.0]);
    let b = a * pose([0.6, -0.9, 0.3], [0.012, -0.006, 0.01]);
    let (fa, fb) = (
        render(Scene::Corner, &a, w, h, &k, 0),
        render(Scene::Corner, &b, w, h, &k, 1),
    );
    let step = MapsConfig::default().normal_step as usize;
    let normal = cpu::maps::normals(&fa.depth, w as usize, h as usize, &k, step);
    let n = (w * h) as usize;
    let (zero, grey) = (vec![0.0f32; n], vec![0.5f32; n]);
    let ups: Vec<_> = [&fa.depth, &grey, &zero].map(|d| upload(&ctx, d)).into();
    let (nu, nd) = upload(&ctx, &normal);
    let mut acc = Accumulate::new(&ctx, &AccumulateConfig::default(), w, h).unwrap();
    let t_cm = b.inverse() * a;
    ctx.submit(None, |rec| {
        rec.copy(&nu, &nd);
        for (up, dev) in &ups {
            rec.copy(up, dev);
        }
        let [(_, depth_a), (_, intensity), (_, none)] = &ups[..] else {
            unreachable!()
        };
        acc.record(rec, depth_a, intensity, None, None, &k);
        acc.record(rec, none, intensity, Some((&t_cm, &nd)), None, &k);
        Ok(())
    })
    .unwrap();
    let warped = read_back(&ctx, acc.depth());
    // Pixels on the same surface in both (not at occlusion edges, where the warp leaves holes
    // or the nearer surface's points win).
    let mut e: Vec<f32> = (0..n)
        .filter(|&i| warped[i] > 0.0 && fb.depth[i] > 0.0 && (warped[i] - fb.depth[i]).abs() < 0.01)
        .map(|i| (warped[i] - fb.depth[i]).abs())
        .collect();
    e.sort_by(f32::total_cmp);
    let (median, p90) = (e[e.len() / 2], e[e.len() * 9 / 10]);
    let over_1mm = e.iter().filter(|&&x| x > 1e-3).count() as f64 / e.len() as f64;
    println!(
        "warped depth against the ray-cast at b, {} pixels: median {:.1} um, 90th percentile \
         {:.1} um, {:.1} % over 1 mm",
        e.len(),
        median * 1e6,
        p90 * 1e6,
        over_1mm * 100.0
    );
    // Taking each point's own z instead gave median 255 um, 90th percentile 6.4 mm, 25.6 % over
    // 1 mm. What stays over 1 mm is mostly the image's 2-pixel border, which has no normals.
    assert!(e.len() > n * 3 / 4, "{} pixels compared", e.len());
    // Lavapipe (a8debe3): median 0.2 um (f32's step at 2 m is 0.24 um: a floor, bound 1 um),
    // 90th percentile 14.7 um, 3.8 % over 1 mm (bounds +35 % and +30 %).
    assert!(
        median < 1e-6 && p90 < 20e-6,
        "median {median} m, p90 {p90} m"
    );
    assert!(over_1mm < 0.05, "{over_1mm} over 1 mm");
    common::assert_no_validation_messages(&ctx);
}
