//! The rendering stages in the whole frame: where the default sphere's shadow falls in the
//! synthetic room (from the room's emitters and the sphere's geometry), that a recording with
//! no light keeps its camera image outside the object, that each view shows the sphere where
//! its camera projects it, and the golden images of the four materials.

mod common;

use std::sync::{Arc, Mutex};

use arlight::camera::Intrinsics;
use arlight::config::{Config, Layout, Material, ObjectKind, VirtualObject};
use arlight::frame::Engine;
use arlight::gpu::Context;
use arlight::io::synthetic::{ground_truth, Scene, SyntheticSource};
use arlight::io::tum::TumSource;
use arlight::io::FrameSource;
use arlight::stages::objects::screen_bounds;
use glam::{DMat4, DVec3};

/// One whole-frame engine at a time in this binary: each holds a 640² box and every stage's
/// buffers, and lavapipe runs each on all cores anyway. (Once, under CI, this binary died of a
/// SIGSEGV with its four tests in parallel; it did not recur in 2 reruns. Serialised, its tests
/// no longer share the device between threads.)
static ONE_ENGINE: Mutex<()> = Mutex::new(());

/// The synthetic room's default object, as `material` (`kind` sphere or cube).
fn room_object(kind: ObjectKind, material: Material, colour: Option<[f64; 3]>) -> VirtualObject {
    let (centre, radius) = Scene::room().default_object;
    VirtualObject {
        kind,
        centre,
        radius,
        material,
        colour,
    }
}

/// Runs the synthetic room's `frames`-frame path on its ground-truth poses with `objects`;
/// returns the last frame's composite (packed sRGB8), its depth and its pose.
fn last_composite(
    ctx: &Arc<Context>,
    config: &Config,
    objects: &[VirtualObject],
) -> (Vec<u32>, Vec<f32>, DMat4, Intrinsics) {
    let frames = config.synthetic.frames;
    let truth = ground_truth(frames);
    let mut source = SyntheticSource::new(ctx, &config.synthetic, None).unwrap();
    let (w, h) = source.size();
    let mut engine = Engine::new(ctx, config, w, h).unwrap();
    engine.set_objects(objects).unwrap();
    let mut last = None;
    while let Some(frame) = source.next_frame().unwrap() {
        let pose = truth[frame.index].1;
        let out = engine.process(&frame, Some(&pose), false).unwrap();
        let composite = out.readback.composite.unwrap();
        last = Some((composite, frame.depth.clone(), pose, frame.intrinsics));
    }
    last.unwrap()
}

/// The config of the 40-frame path: ground-truth poses, one view, no PNGs.
fn path_config(w: u32, h: u32) -> Config {
    let mut config = Config::default();
    config.synthetic.frames = 40;
    config.synthetic.width = w;
    config.synthetic.height = h;
    config.envbox.face_size = w.min(640);
    config.views.count = 1;
    config.output.stereo_png = false;
    config
}

fn project(t_wc: &DMat4, k: &Intrinsics, p: DVec3) -> [f64; 2] {
    let c = t_wc.inverse().transform_point3(p);
    [k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy]
}

#[test]
fn the_default_sphere_shadows_the_table_where_the_room_lights_put_it() {
    let _one = ONE_ENGINE.lock().unwrap_or_else(|e| e.into_inner());
    let ctx = common::context();
    let config = path_config(640, 480);
    let sphere = room_object(ObjectKind::Sphere, Material::Phong, None);
    let (shadowed, depth, t_wc, k) = last_composite(&ctx, &config, std::slice::from_ref(&sphere));
    let mut unshadowed_config = config.clone();
    unshadowed_config.shadows.floor = 1.0;
    let (plain, ..) = last_composite(&ctx, &unshadowed_config, std::slice::from_ref(&sphere));
    // Two runs of the same input give the same bytes.
    let (again, ..) = last_composite(&ctx, &config, std::slice::from_ref(&sphere));
    assert!(again == shadowed, "two runs differ");
    let (w, h) = (640usize, 480usize);
    let c = DVec3::from(sphere.centre);
    let r = sphere.radius;
    let centre_px = project(&t_wc, &k, c);
    let table_top = c.y + r;
    let emitters = Scene::room().emitters;
    // A pixel's world point can see part of an emitter (grown by a light's disc radius,
    // ~0.1 m) past the sphere (grown by 1 cm for the depth's noise) only if one of these
    // points, a fine grid over each grown emitter, lies within the sphere's cone from it.
    let grow = 0.1;
    let samples: Vec<DVec3> = emitters
        .iter()
        .flat_map(|e| {
            let (ec, eh) = (DVec3::from(e.centre), DVec3::from(e.half_extent) + grow);
            let n = 12;
            (0..n * n * 3).map(move |i| {
                let f = |j: usize, m: usize| (j as f64 + 0.5) / m as f64 * 2.0 - 1.0;
                let (a, b, d) = (i % n, (i / n) % n, i / (n * n));
                ec + eh * DVec3::new(f(a, n), f(b, n), f(d, 3))
            })
        })
        .collect();
    let can_be_shadowed = |p: DVec3| {
        let to_c = c - p;
        let dist = to_c.length();
        let half_angle = ((r + 0.01) / dist).min(1.0).asin();
        samples.iter().any(|q| {
            let to_q = *q - p;
            to_q.length() > dist && to_q.angle_between(to_c) < half_angle
        })
    };
    // The real surfaces occlude too (the shadows stage marches each blocked ray against the
    // accumulated depth): the floor under the table, whose rays to the lights the table top
    // already blocks, gets no shadow from the sphere on it. Nothing over 200 px from the object
    // differs from the unshadowed run.
    let (mut differ, mut explained, mut on_table, mut far) = (0, 0, 0, 0);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if shadowed[i] == plain[i] {
                continue;
            }
            differ += 1;
            let px = [x as f64 - centre_px[0], y as f64 - centre_px[1]];
            far += (px[0].hypot(px[1]) > 200.0) as usize;
            // (A pixel without depth in this frame cannot be placed: its shadow is from the
            // accumulated depth.)
            let d = depth[i] as f64;
            if d <= 0.0 {
                continue;
            }
            let cam = DVec3::new(
                (x as f64 - k.cx) / k.fx * d,
                (y as f64 - k.cy) / k.fy * d,
                d,
            );
            let p = t_wc.transform_point3(cam);
            if can_be_shadowed(p) {
                explained += 1;
            }
            if (p.y - table_top).abs() < 0.02 {
                on_table += 1;
            }
        }
    }
    eprintln!(
        "{differ} pixels shadowed, {on_table} on the table top, {far} over 200 px from the object, {explained} with the sphere between them and a light"
    );
    assert!(differ > 200, "only {differ} pixels are shadowed");
    assert_eq!(far, 0, "shadowed pixels over 200 px from the object");
    let share = explained as f64 / differ as f64;
    assert!(
        share >= 0.99,
        "{explained} of {differ} shadowed pixels have the sphere between them and a light"
    );
    let on_table = on_table as f64 / differ as f64;
    assert!(
        on_table >= 0.9,
        "{on_table:.3} of the shadow is on the table top"
    );
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn a_recording_with_no_light_keeps_its_camera_image_outside_the_object() {
    let _one = ONE_ENGINE.lock().unwrap_or_else(|e| e.into_inner());
    let ctx = common::context();
    let dir = common::data_dir().join("tum_fr3_teddy_48");
    let mut config = Config::default();
    config.views.count = 1;
    config.output.stereo_png = false;
    let mut source = TumSource::open(&dir, &config.source, None).unwrap();
    let (w, h) = source.size();
    let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
    let mut checked = 0;
    let mut object = None;
    while let Some(frame) = source.next_frame().unwrap() {
        if object.is_none() {
            let o = arlight::run::default_object(
                &arlight::run::Input::Tum(dir.clone()),
                &frame,
                &DMat4::IDENTITY,
            );
            engine.set_objects(std::slice::from_ref(&o)).unwrap();
            object = Some(o);
        }
        let o = object.as_ref().unwrap();
        let out = engine.process(&frame, None, false).unwrap();
        let lights: usize = out.lights.iter().map(|l| l.lights.len()).sum();
        assert_eq!(lights, 0, "frame {}: {lights} lights", frame.index);
        assert_eq!(out.lights_used, 0);
        let composite = out.readback.composite.clone().unwrap();
        let camera = common::pack_rgb(&frame.colour);
        let bounds = screen_bounds(
            DVec3::from(o.centre),
            o.bounding_radius(),
            &out.pose(),
            &frame.intrinsics,
            w,
            h,
        );
        let inside = |x: u32, y: u32| {
            bounds.is_some_and(|[x0, y0, x1, y1]| {
                x + 1 >= x0 && x <= x1 + 1 && y + 1 >= y0 && y <= y1 + 1
            })
        };
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                if !inside(x, y) {
                    assert_eq!(
                        composite[i], camera[i],
                        "frame {} pixel ({x}, {y}) changed outside the object",
                        frame.index
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 40 * 300_000, "{checked} pixels checked");
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn each_view_shows_the_sphere_where_its_camera_projects_it() {
    let _one = ONE_ENGINE.lock().unwrap_or_else(|e| e.into_inner());
    let ctx = common::context();
    let mut config = Config::default();
    config.views.count = 3;
    config.views.baseline = 0.2;
    config.views.layout = Layout::PerView;
    let frames = config.synthetic.frames;
    let pose = ground_truth(frames)[0].1;
    let mut source = SyntheticSource::new(&ctx, &config.synthetic, None).unwrap();
    let (w, h) = source.size();
    let mut engine = Engine::new(&ctx, &config, w, h).unwrap();
    // A pure red sphere: its pixels are the red ones near it.
    let sphere = room_object(ObjectKind::Sphere, Material::Phong, Some([1.0, 0.0, 0.0]));
    engine.set_objects(std::slice::from_ref(&sphere)).unwrap();
    let frame = source.next_frame().unwrap().unwrap();
    engine.process(&frame, Some(&pose), false).unwrap();
    let views = engine.views();
    let images = views.read_views().unwrap();
    assert_eq!(images.len(), 3);
    for (i, img) in images.iter().enumerate() {
        let view_pose = pose * views.view_from_camera(i);
        let want = project(&view_pose, &frame.intrinsics, DVec3::from(sphere.centre));
        // Red pixels within 40 px of where this view should show it (the sphere is ~15 px
        // across; neighbouring views are fx b / z ~ 60 px apart; the room's red box is far).
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for (j, &c) in img.iter().enumerate() {
            let (r, g, b) = (
                (c & 0xff) as f64,
                ((c >> 8) & 0xff) as f64,
                ((c >> 16) & 0xff) as f64,
            );
            let (x, y) = ((j % w as usize) as f64, (j / w as usize) as f64);
            let near = (x - want[0]).hypot(y - want[1]) < 40.0;
            if near && r > 60.0 && r > 2.5 * g && r > 2.5 * b {
                sx += (j % w as usize) as f64;
                sy += (j / w as usize) as f64;
                n += 1.0;
            }
        }
        assert!(n > 50.0, "view {i}: {n} sphere pixels");
        let got = [sx / n, sy / n];
        let err = (got[0] - want[0]).hypot(got[1] - want[1]);
        assert!(
            err <= 2.0,
            "view {i}: sphere at {got:?}, its camera projects the centre at {want:?}"
        );
    }
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn golden_images_of_the_four_materials() {
    let _one = ONE_ENGINE.lock().unwrap_or_else(|e| e.into_inner());
    let ctx = common::context();
    let config = path_config(320, 240);
    for (name, kind, material) in [
        ("phong_sphere", ObjectKind::Sphere, Material::Phong),
        ("mirror_sphere", ObjectKind::Sphere, Material::Mirror),
        ("glass_sphere", ObjectKind::Sphere, Material::Glass),
        ("phong_cube", ObjectKind::Cube, Material::Phong),
    ] {
        let object = room_object(kind, material, None);
        let (composite, ..) = last_composite(&ctx, &config, &[object]);
        let rgb: Vec<u8> = composite
            .iter()
            .flat_map(|&c| [c as u8, (c >> 8) as u8, (c >> 16) as u8])
            .collect();
        let (mean, p99) = common::golden::check(name, &rgb, 320, 240);
        eprintln!("{name}: FLIP mean {mean:.5}, 99th percentile {p99:.5}");
    }
    common::assert_no_validation_messages(&ctx);
}
