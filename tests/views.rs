//! Stage 11, `views`: the kernels against their CPU reference (views within 1 LSB, layouts
//! bit-exact), the geometry of the synthesised views (disparity fx b / z, rows unchanged, a
//! nearer surface moving more, the camera's own view unchanged, a step edge's hole filled from
//! its far side, no black pixel), and the CLI's bad values.

mod common;

use std::sync::Arc;

use arlight::abi::views::{unpack_srgb8, view_offset, view_shift};
use arlight::camera::Intrinsics;
use arlight::config::{Layout, ViewsConfig};
use arlight::cpu;
use arlight::gpu::{Buffer, Context};
use arlight::stages::tracking::TrackingState;
use arlight::stages::views::Views;
use common::scene::{intrinsics, render, rough_frame, Scene};
use common::{pack_rgb, read_back, upload};
use glam::DMat4;

/// What one run of the stage gave: each view's depth and colour, the layout and the hole
/// share.
struct Out {
    depth: Vec<Vec<f32>>,
    colour: Vec<Vec<u32>>,
    layout: Vec<u32>,
    per_view: Vec<Vec<u32>>,
    hole_share: f64,
}

/// Runs the stage once on `depth` and `colour` (packed sRGB8) of `w` x `h`.
fn run_views(
    ctx: &Arc<Context>,
    cfg: &ViewsConfig,
    depth: &[f32],
    colour: &[u32],
    w: u32,
    h: u32,
    k: &Intrinsics,
) -> Out {
    let (du, dd) = upload(ctx, depth);
    let (cu, cd) = upload(ctx, colour);
    let views = Views::new(ctx, cfg, w, h).unwrap();
    assert!(views.active());
    ctx.submit(None, |rec| {
        rec.copy(&du, &dd);
        rec.copy(&cu, &cd);
        views.record(rec, &dd, &cd, k);
        views.record_readback(rec);
        Ok(())
    })
    .unwrap();
    let layout = if cfg.layout == Layout::PerView {
        Vec::new()
    } else {
        views.read_layout().unwrap().to_vec()
    };
    let per_view = if cfg.layout == Layout::PerView {
        views
            .read_views()
            .unwrap()
            .iter()
            .map(|v| v.to_vec())
            .collect()
    } else {
        Vec::new()
    };
    Out {
        depth: views.depth.iter().map(|b| read_back(ctx, b)).collect(),
        colour: views.colour.iter().map(|b| read_back(ctx, b)).collect(),
        layout,
        per_view,
        hole_share: views.hole_share().unwrap(),
    }
}

fn config(count: u32, baseline: f32, layout: Layout) -> ViewsConfig {
    ViewsConfig {
        count,
        baseline,
        layout,
        ..ViewsConfig::default()
    }
}

/// The largest channel difference of two packed colours.
fn lsb(a: u32, b: u32) -> u32 {
    (0..3)
        .map(|c| ((a >> (8 * c)) & 0xff).abs_diff((b >> (8 * c)) & 0xff))
        .max()
        .unwrap()
}

fn is_black(c: u32) -> bool {
    c & 0xff_ffff == 0
}

#[test]
fn views_match_cpu_reference_and_layouts_are_bit_exact() {
    let ctx = common::context();
    for (w, h) in [(320u32, 240u32), (322, 241)] {
        let k = intrinsics(w);
        let mut f = rough_frame(w, h, &DMat4::IDENTITY);
        // Rows without any depth: their views keep the camera's colour.
        for d in &mut f.depth[(10 * w as usize)..(13 * w as usize)] {
            *d = 0.0;
        }
        let colour = pack_rgb(&f.colour);
        let n = 3;
        let cfg = config(n, 0.1, Layout::SideBySide);
        let out = run_views(&ctx, &cfg, &f.depth, &colour, w, h, &k);
        let (wu, hu) = (w as usize, h as usize);
        let mut filled = 0;
        for i in 0..n as usize {
            let shift = view_shift(k.fx, view_offset(i as u32, n, cfg.baseline as f64));
            let r = cpu::views::view(&f.depth, &colour, wu, hu, shift, cfg.jump);
            filled += r.filled;
            let over = (0..wu * hu)
                .filter(|&p| lsb(r.colour[p], out.colour[i][p]) > 1)
                .count();
            let worst = (0..wu * hu)
                .map(|p| lsb(r.colour[p], out.colour[i][p]))
                .max()
                .unwrap();
            let depth_off = (0..wu * hu)
                .filter(|&p| (r.depth[p] - out.depth[i][p]).abs() > 1e-6 * r.depth[p].max(1.0))
                .count();
            println!(
                "{w}x{h} view {i}: {over} pixels over 1 LSB (worst {worst}), {depth_off} depths off, {} filled",
                r.filled
            );
            assert_eq!(over, 0, "view {i}: {over} pixels differ by more than 1 LSB");
            assert_eq!(depth_off, 0, "view {i}: {depth_off} depths differ");
            assert!(
                !out.colour[i].iter().any(|&c| is_black(c)),
                "view {i} has a black pixel"
            );
            assert!(out.depth[i].iter().all(|d| d.is_finite() && *d >= 0.0));
        }
        let share = filled as f64 / (n as f64 * (wu * hu) as f64);
        assert!(
            (out.hole_share - share).abs() < 1e-12,
            "hole share {} vs the reference's {share}",
            out.hole_share
        );
        assert!(share > 0.01 && share < 0.2, "hole share {share}");
        // Every layout from the GPU's views, bit for bit.
        let layouts = [
            config(n, 0.1, Layout::SideBySide),
            config(n, 0.1, Layout::TopBottom),
            config(n, 0.1, Layout::Interleaved),
            ViewsConfig {
                slant: 1.0 / 3.0,
                ..config(n, 0.1, Layout::Interleaved)
            },
            ViewsConfig {
                slant: -0.75,
                subpixel: true,
                ..config(n, 0.1, Layout::Interleaved)
            },
            config(2, 0.1, Layout::Anaglyph),
            config(n, 0.1, Layout::PerView),
        ];
        for lc in &layouts {
            let o = run_views(&ctx, lc, &f.depth, &colour, w, h, &k);
            if lc.layout == Layout::PerView {
                assert_eq!(o.per_view, o.colour, "per-view readback");
                continue;
            }
            let (want, lw, lh) = cpu::views::layout(&o.colour, wu, hu, lc);
            assert_eq!(o.layout.len(), (lw * lh) as usize);
            let differ = want.iter().zip(&o.layout).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{lc:?}: {differ} layout pixels differ");
        }
        // The same input gives the same bytes.
        let again = run_views(&ctx, &cfg, &f.depth, &colour, w, h, &k);
        assert_eq!(again.colour, out.colour);
        assert_eq!(again.layout, out.layout);
    }
    common::assert_no_validation_messages(&ctx);
}

/// The layouts' arrangement from their definition (DESIGN.md, Interface), on views of one
/// flat colour each.
#[test]
fn layouts_place_each_view_as_defined() {
    let (w, h) = (5usize, 4usize);
    let views: Vec<Vec<u32>> = (0..3u32)
        .map(|i| vec![0xff00_0000 | (10 + i) | (20 + i) << 8 | (30 + i) << 16; w * h])
        .collect();
    let view_of = |c: u32, ch: u32| ((c >> (8 * ch)) & 0xff) - [10, 20, 30][ch as usize];
    let (sbs, lw, lh) = cpu::views::layout(&views, w, h, &config(3, 0.1, Layout::SideBySide));
    assert_eq!((lw, lh), (15, 4));
    for y in 0..h {
        for x in 0..15 {
            assert_eq!(view_of(sbs[y * 15 + x], 0), (x / w) as u32);
        }
    }
    let (tb, lw, lh) = cpu::views::layout(&views, w, h, &config(3, 0.1, Layout::TopBottom));
    assert_eq!((lw, lh), (5, 12));
    for y in 0..12 {
        assert_eq!(view_of(tb[y * w], 0), (y / h) as u32);
    }
    let slanted = ViewsConfig {
        slant: 0.5,
        ..config(3, 0.1, Layout::Interleaved)
    };
    let (il, lw, lh) = cpu::views::layout(&views, w, h, &slanted);
    assert_eq!((lw, lh), (5, 4));
    for y in 0..h {
        for x in 0..w {
            let v = (x + y / 2) % 3;
            for ch in 0..3 {
                assert_eq!(view_of(il[y * w + x], ch), v as u32, "({x}, {y})");
            }
        }
    }
    let sub = ViewsConfig {
        subpixel: true,
        ..slanted
    };
    let (sp, _, _) = cpu::views::layout(&views, w, h, &sub);
    for y in 0..h {
        for x in 0..w {
            for ch in 0..3 {
                let v = (3 * x + ch + y / 2) % 3;
                assert_eq!(
                    view_of(sp[y * w + x], ch as u32),
                    v as u32,
                    "({x}, {y}) {ch}"
                );
            }
        }
    }
    let (an, _, _) = cpu::views::layout(&views[..2], w, h, &config(2, 0.1, Layout::Anaglyph));
    assert_eq!(
        (view_of(an[0], 0), view_of(an[0], 1), view_of(an[0], 2)),
        (0, 1, 1)
    );
}

/// Where channel `ch` of row `y` crosses 127.5 between neighbouring pixels: (subpixel
/// position, rising), for pixels within `x0..x1`.
fn crossings(img: &[u32], w: usize, y: usize, ch: usize, x0: usize, x1: usize) -> Vec<(f64, bool)> {
    let v = |x: usize| unpack_srgb8(img[y * w + x])[ch] as f64;
    (x0..x1 - 1)
        .filter_map(|x| {
            let (a, b) = (v(x), v(x + 1));
            ((a - 127.5) * (b - 127.5) < 0.0).then(|| (x as f64 + (127.5 - a) / (b - a), b > a))
        })
        .collect()
}

/// Each crossing of `left`'s row matched with the same-direction crossing of `right` that
/// lies nearest on its left (a right-hand view sees everything moved left by less than the
/// pattern's period): their distances.
fn disparities(left: &[(f64, bool)], right: &[(f64, bool)]) -> Vec<f64> {
    left.iter()
        .filter_map(|&(p, up)| {
            right
                .iter()
                .filter(|&&(q, u)| u == up && q <= p + 1.0)
                .map(|&(q, _)| p - q)
                .reduce(f64::min)
        })
        .collect()
}

#[test]
fn disparity_is_fx_b_over_z_and_rows_do_not_move() {
    let ctx = common::context();
    let (w, h) = (320usize, 240usize);
    let k = intrinsics(w as u32);
    // A fronto-parallel wall at 2 m with red stripes 32 pixels wide in rows 40..200 (grey
    // elsewhere), and a patch at 1 m (rows 100..140, columns 120..200) with green stripes.
    let (z_wall, z_patch) = (2.0f32, 1.0f32);
    let patch = |x: usize, y: usize| (100..140).contains(&y) && (120..200).contains(&x);
    let mut depth = vec![z_wall; w * h];
    let mut rgb = vec![0u8; 3 * w * h];
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let c = if patch(x, y) {
                depth[p] = z_patch;
                let on = (140..160).contains(&x) || (170..180).contains(&x);
                [0, if on { 255 } else { 0 }, 60]
            } else if (40..200).contains(&y) {
                [if (x / 32) % 2 == 0 { 255 } else { 0 }, 0, 60]
            } else {
                [128, 128, 128]
            };
            rgb[3 * p..3 * p + 3].copy_from_slice(&c);
        }
    }
    let colour = pack_rgb(&rgb);
    let n = 3u32;
    let b = 0.05f32;
    let out = run_views(
        &ctx,
        &config(n, b, Layout::SideBySide),
        &depth,
        &colour,
        w as u32,
        h as u32,
        &k,
    );
    let want = |z: f32| k.fx * b as f64 / z as f64;
    for i in 0..n as usize - 1 {
        let (l, r) = (&out.colour[i], &out.colour[i + 1]);
        let mut wall = Vec::new();
        let mut near = Vec::new();
        for y in 0..h {
            if !(40..200).contains(&y) {
                // Rows unchanged: the grey rows stay grey in every view.
                assert!(
                    (0..w).all(|x| l[y * w + x] & 0xff_ffff == 0x80_8080),
                    "view {i} row {y} is not the grey of its source row"
                );
                continue;
            }
            if (100..140).contains(&y) {
                near.extend(disparities(
                    &crossings(l, w, y, 1, 20, w - 20),
                    &crossings(r, w, y, 1, 20, w - 20),
                ));
            } else {
                assert!(
                    (0..w).all(|x| unpack_srgb8(l[y * w + x])[1] == 0.0),
                    "view {i} row {y} shows the patch outside the patch's rows"
                );
                wall.extend(disparities(
                    &crossings(l, w, y, 0, 20, w - 20),
                    &crossings(r, w, y, 0, 20, w - 20),
                ));
            }
        }
        // Four green edges per patch row, eight red edges per wall row (columns 20..300).
        assert_eq!(near.len(), 40 * 4, "view {i}: patch edges");
        assert!(wall.len() >= 120 * 7, "view {i}: {} wall edges", wall.len());
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let worst = |v: &[f64], z: f32| v.iter().map(|d| (d - want(z)).abs()).fold(0.0, f64::max);
        println!(
            "views {i}-{}: wall disparity {:.3} (fx b / z = {:.3}, worst off {:.3}), patch {:.3} (fx b / z = {:.3}, worst off {:.3})",
            i + 1,
            mean(&wall),
            want(z_wall),
            worst(&wall, z_wall),
            mean(&near),
            want(z_patch),
            worst(&near, z_patch)
        );
        assert!(
            worst(&wall, z_wall) <= 0.5,
            "wall disparity off by {}",
            worst(&wall, z_wall)
        );
        assert!(
            worst(&near, z_patch) <= 0.5,
            "patch disparity off by {}",
            worst(&near, z_patch)
        );
        assert!(mean(&near) > mean(&wall) + 1.0);
    }
    for v in &out.colour {
        assert!(!v.iter().any(|&c| is_black(c)));
    }
    common::assert_no_validation_messages(&ctx);
}

/// Pixels that are a vertex of no dropped triangle: valid, and all six mesh triangles around
/// them exist (within the image, every vertex valid) and span no jump (the mesh's definition,
/// DESIGN.md stage 11).
fn inside_kept_mesh(depth: &[f32], w: usize, h: usize, jump: f32) -> Vec<bool> {
    let d = |x: i64, y: i64| -> f32 {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            0.0
        } else {
            depth[y as usize * w + x as usize]
        }
    };
    let ok = |t: [(i64, i64); 3]| {
        let z = t.map(|(x, y)| d(x, y));
        let lo = z.iter().cloned().fold(f32::INFINITY, f32::min);
        let hi = z.iter().cloned().fold(0.0, f32::max);
        lo > 0.0 && hi - lo <= jump * lo
    };
    let t1 = |x: i64, y: i64| [(x, y), (x + 1, y), (x, y + 1)];
    let t2 = |x: i64, y: i64| [(x + 1, y), (x + 1, y + 1), (x, y + 1)];
    (0..w * h)
        .map(|p| {
            let (x, y) = ((p % w) as i64, (p / w) as i64);
            [
                t1(x, y),
                t1(x - 1, y),
                t1(x, y - 1),
                t2(x - 1, y - 1),
                t2(x, y - 1),
                t2(x - 1, y),
            ]
            .into_iter()
            .all(ok)
        })
        .collect()
}

#[test]
fn the_cameras_own_view_is_the_background() {
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let (wu, hu) = (w as usize, h as usize);
    for (name, f) in [
        (
            "corner",
            render(Scene::Corner, &DMat4::IDENTITY, w, h, &k, 0),
        ),
        ("rough corner", rough_frame(w, h, &DMat4::IDENTITY)),
    ] {
        let colour = pack_rgb(&f.colour);
        let cfg = ViewsConfig::default();
        let inside = inside_kept_mesh(&f.depth, wu, hu, cfg.jump);
        let share = inside.iter().filter(|&&v| v).count() as f64 / (wu * hu) as f64;
        // Baseline 0: every view is the camera's; odd n: the middle view is.
        for (n, b, views) in [
            (2u32, 0.0f32, vec![0usize, 1]),
            (3, 0.064, vec![1]),
            (5, 0.1, vec![2]),
        ] {
            let out = run_views(
                &ctx,
                &config(n, b, Layout::SideBySide),
                &f.depth,
                &colour,
                w,
                h,
                &k,
            );
            for i in views {
                let differ = (0..wu * hu)
                    .filter(|&p| inside[p] && out.colour[i][p] != colour[p])
                    .count();
                let depth_differ = (0..wu * hu)
                    .filter(|&p| inside[p] && out.depth[i][p] != f.depth[p])
                    .count();
                println!(
                    "{name}, {n} views, baseline {b}: view {i} equals the background on all {:.1} % of pixels not next to a dropped triangle ({differ} differ)",
                    100.0 * share
                );
                assert_eq!(differ, 0, "{name} n={n} view {i}: {differ} colours differ");
                assert_eq!(
                    depth_differ, 0,
                    "{name} n={n} view {i}: {depth_differ} depths differ"
                );
                assert!(!out.colour[i].iter().any(|&c| is_black(c)));
            }
        }
        assert!(
            share > 0.6,
            "{name}: only {share} of the pixels are compared"
        );
    }
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_step_edge_is_not_bridged_and_its_hole_takes_the_far_side() {
    let ctx = common::context();
    let (w, h) = (320usize, 240usize);
    let k = intrinsics(w as u32);
    let (near, far) = (0.8f32, 1.6f32);
    let (a, b) = (0xff1e_1ec8u32, 0xffc8_1e1eu32); // near: red (200, 30, 30); far: blue
    let edge = 160; // columns < 160 are near
    let depth: Vec<f32> = (0..w * h)
        .map(|p| if p % w < edge { near } else { far })
        .collect();
    let colour: Vec<u32> = (0..w * h)
        .map(|p| if p % w < edge { a } else { b })
        .collect();
    let cfg = config(2, 0.064, Layout::SideBySide);
    let out = run_views(&ctx, &cfg, &depth, &colour, w as u32, h as u32, &k);
    let mut holes = 0usize;
    for (i, (vc, vd)) in out.colour.iter().zip(&out.depth).enumerate() {
        let shift = k.fx * view_offset(i as u32, 2, cfg.baseline as f64);
        // Where each side's surface lands: a point at column x and depth z moves to x - shift / z.
        let near_span = (
            0.0 - shift / near as f64,
            (edge - 1) as f64 - shift / near as f64,
        );
        let far_span = (
            edge as f64 - shift / far as f64,
            (w - 1) as f64 - shift / far as f64,
        );
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                let xf = x as f64;
                let on_near = xf >= near_span.0 && xf <= near_span.1;
                let on_far = xf >= far_span.0 && xf <= far_span.1;
                // No triangle across the step: each pixel shows one side's colour and depth.
                assert!(
                    vc[p] == a || vc[p] == b,
                    "view {i} ({x}, {y}) mixes the sides"
                );
                assert!(
                    vd[p] == near || vd[p] == far,
                    "view {i} ({x}, {y}) depth {}",
                    vd[p]
                );
                let want = if on_near {
                    a // nearer wins where both land
                } else if on_far {
                    b
                } else {
                    holes += 1;
                    // A hole between the sides takes the far side; a border strip its one
                    // neighbour.
                    if xf > near_span.1 && xf < far_span.0 {
                        b
                    } else if xf < near_span.0.min(far_span.0) {
                        if near_span.0 < far_span.0 {
                            a
                        } else {
                            b
                        }
                    } else if near_span.1 > far_span.1 {
                        a
                    } else {
                        b
                    }
                };
                assert_eq!(vc[p], want, "view {i} ({x}, {y})");
            }
        }
        // The right-hand view opens a hole right of the near side's edge.
        if i == 1 {
            let gap = (0..w)
                .filter(|&x| x as f64 > near_span.1 && (x as f64) < far_span.0)
                .count();
            assert!(gap >= 5, "view 1 has a hole of {gap} pixels at the step");
        }
    }
    let share = holes as f64 / (2 * w * h) as f64;
    println!(
        "step edge: hole share {:.4} (geometry {share:.4})",
        out.hole_share
    );
    assert!((out.hole_share - share).abs() < 1e-12);
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn bad_view_options_exit_2_naming_the_value() {
    common::expect_bad(&["--views", "0"], "'0'");
    common::expect_bad(&["--views", "17"], "'17'");
    common::expect_bad(&["--set", "views.count=0"], "got 0");
    common::expect_bad(&["--baseline", "-0.1"], "'-0.1'");
    common::expect_bad(&["--set", "views.baseline=-1"], "got -1");
    common::expect_bad(&["--layout", "diagonal"], "'diagonal'");
    common::expect_bad(&["--layout", "anaglyph", "--views", "3"], "views.count = 3");
    common::expect_bad(
        &["--set", "views.layout=anaglyph", "--set", "views.count=5"],
        "views.count = 5",
    );
    common::expect_bad(&["--set", "views.jump=0"], "views.jump");
    common::expect_bad(&["--set", "views.jump=-0.5"], "got -0.5");
}

#[test]
fn view_options_set_the_config() {
    let (code, out, err) = common::arlight(&[
        "run",
        "--print-config",
        "--views",
        "5",
        "--baseline",
        "0.25",
        "--layout",
        "top-bottom",
    ]);
    assert_eq!(code, 0, "{err}");
    let config: toml::Value = toml::from_str(&out).unwrap();
    let v = &config["views"];
    assert_eq!(v["count"].as_integer(), Some(5));
    assert_eq!(v["baseline"].as_float(), Some(0.25));
    assert_eq!(v["layout"].as_str(), Some("top-bottom"));
}

#[test]
fn one_view_skips_the_stage() {
    let ctx = common::context();
    let views = Views::new(&ctx, &config(1, 0.064, Layout::SideBySide), 64, 48).unwrap();
    assert!(!views.active());
    assert_eq!(views.layout_size(), (64, 48));
    let (du, dd) = upload(&ctx, &vec![1.0f32; 64 * 48]);
    let (cu, cd) = upload(&ctx, &vec![0xff80_8080u32; 64 * 48]);
    ctx.submit(None, |rec| {
        rec.copy(&du, &dd);
        rec.copy(&cu, &cd);
        views.record(rec, &dd, &cd, &intrinsics(64));
        views.record_readback(rec);
        Ok(())
    })
    .unwrap();
    assert_eq!(views.hole_share().unwrap(), 0.0);
    let _: &Buffer<u32> = &views.layout;
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_layout_is_written_as_an_rgb_png() {
    let tmp = common::temp_dir("views-png");
    let path = tmp.path().join("000000.png");
    let pixels: Vec<u32> = (0..6u32)
        .map(|i| 0xff00_0000 | (10 * i) | (20 * i) << 8 | (30 * i) << 16)
        .collect();
    arlight::io::png::write_packed_rgb(&path, &pixels, 3, 2).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (3, 2));
    for (i, p) in img.pixels().enumerate() {
        let i = i as u8;
        assert_eq!(p.0, [10 * i, 20 * i, 30 * i]);
    }
    assert!(arlight::io::png::write_packed_rgb(&path, &pixels, 4, 2).is_err());
}

#[test]
fn a_lost_frame_shows_its_camera_image_meshed_on_its_own_depth() {
    // A lost frame's pose is not the model's, so its views are its plain camera image meshed
    // on its own filtered depth (no objects, no shadows): the CPU reference of the views on
    // that depth and image, within 1 LSB. The model's depth is 1 m farther here, so views
    // meshed on it (the reference on the last tracked frame's depth) would differ widely.
    let ctx = common::context();
    let (w, h) = (320u32, 240u32);
    let (wu, hu) = (w as usize, h as usize);
    let k = intrinsics(w);
    let mut config = arlight::config::Config::default();
    config.keyframes.enabled = false;
    config.views.baseline = 0.1;
    let mut engine = arlight::frame::Engine::new(&ctx, &config, w, h).unwrap();
    // 4 frames of slow motion, then 1 m forward: far outside the tracker's gate, so lost.
    let path = |i: usize| {
        let jump = if i >= 4 { 1.0 } else { 0.0 };
        common::scene::pose(
            [0.0, 0.2 * i as f64, 0.0],
            [0.004 * i as f64, 0.0, jump + 0.003 * i as f64],
        )
    };
    let n = config.views.count;
    let mut tracked_depth = Vec::new();
    for i in 0..5 {
        let frame = render(Scene::Corner, &path(i), w, h, &k, i);
        let o = engine.process(&frame, None, true).unwrap();
        let depth = o.readback.filtered_depth.clone().unwrap();
        if i < 4 {
            assert_ne!(o.tracking.state, TrackingState::Lost, "frame {i}");
            tracked_depth = depth;
            continue;
        }
        assert_eq!(o.tracking.state, TrackingState::Lost, "frame {i}");
        // The composite of a lost frame is the plain camera image.
        let camera = o.readback.composite.clone().unwrap();
        let layout = engine.views().read_layout().unwrap();
        assert_eq!(layout.len(), n as usize * wu * hu);
        for v in 0..n as usize {
            let shift = view_shift(k.fx, view_offset(v as u32, n, config.views.baseline as f64));
            let shown = |p: usize| layout[(p / wu) * n as usize * wu + v * wu + p % wu];
            let own = cpu::views::view(&depth, &camera, wu, hu, shift, config.views.jump);
            let model = cpu::views::view(&tracked_depth, &camera, wu, hu, shift, config.views.jump);
            let over = (0..wu * hu)
                .filter(|&p| lsb(own.colour[p], shown(p)) > 1)
                .count();
            let unlike_model = (0..wu * hu)
                .filter(|&p| lsb(model.colour[p], shown(p)) > 1)
                .count();
            println!(
                "lost frame, view {v}: {over} pixels over 1 LSB from its own depth's reference, {unlike_model} from the last tracked depth's"
            );
            assert_eq!(over, 0, "view {v}: {over} pixels differ by more than 1 LSB");
            assert!(
                unlike_model > wu * hu / 20,
                "view {v}: the reference on the last tracked depth differs on only {unlike_model} pixels: the test cannot tell them apart"
            );
        }
    }
    common::assert_no_validation_messages(&ctx);
}
