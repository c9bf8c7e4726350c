//! The environment box and the light cells: GPU against the CPU references, determinism,
//! addressing against the cube-map geometry, the colour taken at the depth's time, and the
//! synthetic room's lights against its known emitters.

mod common;

use arlight::abi::envbox::{cube_face, cube_texel, face_direction};
use arlight::abi::lights::CellSums;
use arlight::config::{
    EnvboxConfig, LightsConfig, Material, ObjectKind, SyntheticConfig, VirtualObject,
};
use arlight::cpu::envbox::BoxState;
use arlight::io::FrameSource;
use arlight::stages::envbox::Envbox;
use arlight::stages::lights::Lights;
use common::scene::{colour_moved, ColourMoved};
use common::{pack_rgb, upload};
use glam::{DMat4, Vec3};

const N: u32 = 40;

fn small_object() -> VirtualObject {
    let (centre, radius) = arlight::io::synthetic::Scene::room().default_object;
    VirtualObject {
        kind: ObjectKind::Sphere,
        centre,
        radius,
        material: Material::Phong,
        colour: None,
    }
}

struct Small {
    gpu: BoxState,
    gpu_cells: Vec<CellSums>,
    cpu: BoxState,
}

/// Runs 8 frames of a small synthetic room (96 x 72, the whole camera path) into a 6 x 40 x 40
/// box on the GPU and in the CPU reference, then the light cells on the GPU.
fn run_small() -> Small {
    let ctx = common::context();
    let cfg = EnvboxConfig {
        face_size: N,
        ..Default::default()
    };
    let syn = SyntheticConfig {
        frames: 8,
        width: 96,
        height: 72,
        ..Default::default()
    };
    let object = small_object();
    let envbox = Envbox::new(&ctx, &cfg, std::slice::from_ref(&object), 96 * 72).unwrap();
    let lights = Lights::new(&ctx, &LightsConfig::default(), &envbox).unwrap();
    let mut cpu = BoxState::new(N);
    let centre = Vec3::from(object.centre.map(|x| x as f32));
    common::observe_room(&ctx, &syn, &envbox, &lights, |f, pose| {
        arlight::cpu::envbox::update(
            &mut cpu,
            &f.depth,
            &f.colour,
            (96, 72),
            &f.intrinsics,
            pose,
            centre,
            object.radius as f32,
            &cfg,
        );
    });
    let got = envbox.read(0).unwrap();
    let gpu_cells = lights.cells(0).unwrap().to_vec();
    common::assert_no_validation_messages(&ctx);
    Small {
        gpu: BoxState {
            texels: got.texels,
            counts: got.counts,
        },
        gpu_cells,
        cpu,
    }
}

#[test]
fn gpu_box_matches_cpu_reference_and_is_deterministic() {
    let a = run_small();
    let observed = a.cpu.counts.iter().filter(|&&c| c > 0).count();
    assert!(
        observed > 500,
        "the test must observe a good part of the box: {observed} texels"
    );
    assert_eq!(
        a.gpu.counts, a.cpu.counts,
        "observation counts, texel for texel"
    );
    let (mut max_d, mut max_c) = (0.0f32, 0.0f32);
    for (g, c) in a.gpu.texels.iter().zip(&a.cpu.texels) {
        max_d = max_d.max((g[3] - c[3]).abs());
        for k in 0..3 {
            max_c = max_c.max((g[k] - c[k]).abs());
        }
    }
    println!("{observed} texels observed; max |distance| difference {max_d:e} m, max colour difference {max_c:e}");
    // The same points win (same distances, to float rounding of the pose transform); the
    // colours differ by pow()'s rounding only.
    assert!(max_d < 1e-5, "distance differs by {max_d} m");
    assert!(max_c < 1e-5, "colour differs by {max_c}");
    let b = run_small();
    assert!(a.gpu == b.gpu, "two runs give the same box, bit for bit");
    assert_eq!(a.gpu_cells, b.gpu_cells);
}

#[test]
fn gpu_cells_match_cpu_reference() {
    let a = run_small();
    let cpu =
        arlight::cpu::lights::cells(&a.gpu.texels, &a.gpu.counts, N, &LightsConfig::default());
    assert_eq!(cpu.len(), a.gpu_cells.len());
    let mut candidates = 0;
    for (g, c) in a.gpu_cells.iter().zip(&cpu) {
        assert_eq!((g.observed, g.candidates), (c.observed, c.candidates));
        candidates += c.candidates;
        let close = |x: f32, y: f32| (x - y).abs() <= 1e-4 * (1.0 + y.abs());
        assert!(
            close(g.distance, c.distance),
            "{} vs {}",
            g.distance,
            c.distance
        );
        for k in 0..3 {
            assert!(close(g.direction[k], c.direction[k]) && close(g.colour[k], c.colour[k]));
        }
    }
    assert!(candidates > 0, "the room's emitters give candidates");
}

#[test]
fn addressing_follows_the_cube_map_table() {
    // The Vulkan spec's face table: +x: sc = -rz, tc = -ry; -y: sc = rx, tc = -rz; -z: sc = -rx.
    let (f, uv) = cube_face(Vec3::new(1.0, -0.5, 0.25));
    assert_eq!(f, 0);
    assert_eq!(uv, [0.375, 0.75]);
    let (f, uv) = cube_face(Vec3::new(0.5, -2.0, 1.0));
    assert_eq!(f, 3);
    assert_eq!(uv, [0.625, 0.25]);
    let (f, uv) = cube_face(Vec3::new(0.5, 0.0, -1.0));
    assert_eq!(f, 5);
    assert_eq!(uv, [0.25, 0.5]);
    // Ties: x wins over y, y over z.
    assert_eq!(cube_face(Vec3::new(1.0, 1.0, 1.0)).0, 0);
    assert_eq!(cube_face(Vec3::new(0.0, -1.0, 1.0)).0, 3);
    // The texel of u = 1 is the last one; face_direction inverts cube_face.
    assert_eq!(cube_texel([1.0, 0.0], 640), (639, 0));
    for face in 0..6 {
        for uv in [[0.1, 0.2], [0.5, 0.5], [0.9, 0.7]] {
            let d = face_direction(face, uv).as_vec3();
            let (f2, uv2) = cube_face(d);
            assert_eq!(f2, face);
            assert!((uv2[0] as f64 - uv[0]).abs() < 1e-6 && (uv2[1] as f64 - uv[1]).abs() < 1e-6);
        }
    }
}

#[test]
fn synthetic_room_lights_are_its_emitters() {
    // The whole run, with the room's ground-truth poses: every emitter has a light within
    // 15 cm of its surface, every light is within 3 mm of an emitter, and neither distractor
    // (the white paper, rejected by distance only; the red box, by saturation only) yields
    // one within 15 cm.
    let out_tmp = common::temp_dir("synthetic-lights");
    let out = out_tmp.path();
    let (code, _, err) = common::arlight(&[
        "run",
        "--headless",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "output.depth_png=false",
    ]);
    assert_eq!(code, 0, "{err}");
    let scene = common::read_json(&out.join("scene.json"));
    let lights = common::read_json(&out.join("lights.json"));
    assert_eq!(lights["frame_of_reference"], "world");
    let lights: Vec<[f64; 3]> = lights["lights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| [0, 1, 2].map(|k| l["position"][k].as_f64().unwrap()))
        .collect();
    let boxes = |key: &str| -> Vec<(String, [f64; 3], [f64; 3])> {
        scene[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| {
                let v = |k: &str| [0, 1, 2].map(|i| b[k][i].as_f64().unwrap());
                (
                    b["name"].as_str().unwrap().to_string(),
                    v("centre"),
                    v("half_extent"),
                )
            })
            .collect()
    };
    // Distance from p to a box's surface region (0 inside the box).
    let dist = |p: &[f64; 3], b: &(String, [f64; 3], [f64; 3])| -> f64 {
        (0..3)
            .map(|i| ((p[i] - b.1[i]).abs() - b.2[i]).max(0.0).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let emitters = boxes("emitters");
    let mut errors = Vec::new();
    for l in &lights {
        let e = emitters
            .iter()
            .map(|e| dist(l, e))
            .fold(f64::INFINITY, f64::min);
        // Lavapipe (a8debe3): 168 lights, median 0 m, the largest 2.2 mm; bound +35 %.
        assert!(e < 0.003, "light at {l:?} is {e} m from every emitter");
        errors.push(e);
    }
    for e in &emitters {
        let n = lights.iter().filter(|l| dist(l, e) < 0.15).count();
        assert!(n > 0, "emitter {} yields no light", e.0);
        println!("{}: {n} lights", e.0);
    }
    for d in boxes("distractors") {
        assert!(
            lights.iter().all(|l| dist(l, &d) > 0.15),
            "distractor {} yields a light",
            d.0
        );
    }
    errors.sort_by(f64::total_cmp);
    println!(
        "{} lights; distance to the nearest emitter: median {:.4} m, largest {:.4} m",
        lights.len(),
        errors[errors.len() / 2],
        errors[errors.len() - 1]
    );
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["lights"].as_u64().unwrap() as usize, lights.len());
    let cov = report["coverage"]["sphere0"]["overall"].as_f64().unwrap();
    assert!(cov > 0.0 && cov <= 1.0);
    for f in [
        "+x_colour.png",
        "-y_distance.png",
        "+z_coverage.png",
        "preview.png",
    ] {
        assert!(out.join("envbox/sphere0").join(f).is_file(), "{f}");
    }
}

#[test]
fn bad_poses_and_empty_boxes() {
    let out_tmp = common::temp_dir("poses");
    let out = out_tmp.path();
    let o = out.to_str().unwrap();
    // A pose file that covers only the first frames of the path.
    let poses = out.join("poses.txt");
    let gt: String = arlight::io::synthetic::ground_truth(120)
        .iter()
        .take(3)
        .map(|(t, p)| arlight::io::trajectory::format_line(*t, p) + "\n")
        .collect();
    std::fs::write(&poses, gt).unwrap();
    let p = poses.to_str().unwrap();
    let (code, _, err) = common::arlight(&[
        "run",
        "--headless",
        "--frames",
        "5",
        "--out",
        o,
        "--poses",
        p,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("poses.txt") && err.contains("frame 3"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    // The frames processed before the error are reported.
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["frames"]["processed"], 3);
    let (code, _, err) = common::arlight(&[
        "run",
        "--headless",
        "--frames",
        "5",
        "--out",
        o,
        "--poses",
        p,
        "--set",
        "poses.skip_uncovered=true",
    ]);
    assert_eq!(code, 0, "{err}");
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(
        (
            report["frames"]["processed"].as_u64(),
            report["frames"]["skipped"].as_u64()
        ),
        (Some(3), Some(2))
    );
    // An object whose box lies 40 m behind all the data: every point lies in its +z direction
    // (|x|, |y| <= 2.6 m against z >= 38.5 m), so only the +z face is observed.
    let (code, _, err) = common::arlight(&[
        "run",
        "--headless",
        "--frames",
        "3",
        "--out",
        o,
        "--object",
        "sphere@0,0,-40:0.1",
    ]);
    assert_eq!(code, 0, "{err}");
    let report = common::read_json(&out.join("report.json"));
    let faces = &report["coverage"]["sphere0"]["faces"];
    assert!(faces["+z"].as_f64().unwrap() > 0.0);
    for f in ["+x", "-x", "+y", "-y", "-z"] {
        assert_eq!(faces[f].as_f64(), Some(0.0), "face {f}");
    }
    let (code, _, err) =
        common::arlight(&["run", "--headless", "--out", o, "--object", "torus@0,0,1"]);
    assert_eq!(code, 2);
    assert!(err.contains("torus"), "{err}");
}

#[cfg(feature = "openni")]
#[test]
fn kinect_window_lights_are_on_the_window() {
    // The real Kinect v1 recording: a bright curtained window at about 3.9 m and a dark
    // foreground, a nearly static camera. With the default object (on the first camera's axis,
    // at most 1 m away), lights must sit where the camera saw over-exposed pixels, 3.5-4.5 m
    // away, and none in the foreground.
    let file = common::data_dir().join("oni_kinect_window/kinect_window.oni");
    let out_tmp = common::temp_dir("oni-lights");
    let out = out_tmp.path();
    let input = format!("oni:{}", file.display());
    let (code, _, err) = common::arlight(&[
        "run",
        "--headless",
        "--input",
        &input,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let lights = common::read_json(&out.join("lights.json"));
    let lights = lights["lights"].as_array().unwrap().clone();
    assert!(!lights.is_empty(), "the window yields lights");
    // The first colour frame, un-mirrored as the run sees it.
    let mut source = arlight::io::oni::OniSource::open_file(&file, None).unwrap();
    let frame = source.next_frame().unwrap().unwrap();
    let k = frame.intrinsics;
    let over_exposed = |x: i64, y: i64| -> bool {
        if x < 0 || y < 0 || x >= 640 || y >= 480 {
            return false;
        }
        let i = 3 * (y as usize * 640 + x as usize);
        let c = &frame.colour[i..i + 3];
        let v = *c.iter().max().unwrap() as f64 / 255.0;
        let min = *c.iter().min().unwrap() as f64 / 255.0;
        v >= 0.95 && (v - min) / v <= 0.25
    };
    let report = common::read_json(&out.join("report.json"));
    let coverage = report["coverage"]["sphere0"]["overall"].as_f64().unwrap();
    println!(
        "{} lights, coverage {:.1} %",
        lights.len(),
        100.0 * coverage
    );
    for l in &lights {
        let p: Vec<f64> = (0..3).map(|i| l["position"][i].as_f64().unwrap()).collect();
        let range = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        assert!(
            (3.5..4.5).contains(&range),
            "light at {p:?} is {range} m from the camera"
        );
        // The world is the first camera's frame: project the light into its image.
        let (u, v) = (k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy);
        let near = (-6..=6).any(|dy| {
            (-6..=6).any(|dx| over_exposed(u.round() as i64 + dx, v.round() as i64 + dy))
        });
        assert!(near, "light at {p:?} projects to ({u:.0}, {v:.0}), where the camera saw nothing over-exposed");
    }
    assert!(
        coverage > 0.05 && coverage < 0.2,
        "a static camera observes a small part of the box: {coverage}"
    );
}

#[test]
fn envbox_takes_the_colour_at_the_depth_time() {
    // As above, for the environment box: the depth at pose a, the colour taken at pose b. With
    // the true depth -> colour transform, the box's colours must match those the colour taken
    // at a gives, far closer than the colour at b taken pixel for pixel; and the GPU box must
    // match the CPU reference fed the CPU's colour at the depth's time.
    let ctx = common::context();
    let ColourMoved {
        k,
        a,
        fa,
        fb,
        colour_from_depth,
    } = colour_moved();
    let (w, h) = (fa.width, fa.height);
    let cfg = EnvboxConfig {
        face_size: 96,
        ..Default::default()
    };
    let object = VirtualObject {
        kind: ObjectKind::Sphere,
        centre: [0.1, 0.2, 1.2],
        radius: 0.15,
        material: Material::Phong,
        colour: None,
    };
    let boxed = |rgb: &[u8], warp: Option<&DMat4>| {
        let envbox =
            Envbox::new(&ctx, &cfg, std::slice::from_ref(&object), (w * h) as usize).unwrap();
        let (cu, cd) = upload(&ctx, &pack_rgb(rgb));
        let (du, dd) = upload(&ctx, &fa.depth);
        ctx.submit(None, |rec| {
            rec.copy(&cu, &cd);
            rec.copy(&du, &dd);
            envbox.record(rec, &dd, &cd, warp, &a, &k, (w, h));
            Ok(())
        })
        .unwrap();
        envbox.read(0).unwrap()
    };
    let truth = boxed(&fa.colour, None);
    let warped = boxed(&fb.colour, Some(&colour_from_depth));
    let plain = boxed(&fb.colour, None);
    let observed: Vec<usize> = (0..truth.counts.len())
        .filter(|&t| truth.counts[t] > 0)
        .collect();
    let mean_err = |v: &[[f32; 4]]| {
        let e: f32 = observed
            .iter()
            .map(|&t| {
                (0..3)
                    .map(|c| (v[t][c] - truth.texels[t][c]).abs())
                    .sum::<f32>()
            })
            .sum();
        e / (3 * observed.len()) as f32
    };
    let (ew, ep) = (mean_err(&warped.texels), mean_err(&plain.texels));
    println!(
        "box colours, {} texels: mean |colour - colour at the depth time| warped {ew:.4}, \
         unwarped {ep:.4} (linear 0..1)",
        observed.len()
    );
    assert!(observed.len() > 1000, "{} texels observed", observed.len());
    assert!(ep > 0.005, "the motion should change the colours ({ep})");
    // Lavapipe (a8debe3): warped 0.0022, unwarped 0.0260, a ratio of 0.085; bound +30 %.
    assert!(ew < 0.11 * ep, "warped {ew} against unwarped {ep}");
    // Against the CPU reference: the colour at the depth's time, then eq. 2.
    let rgb = arlight::cpu::envbox::colour_at_depth_time(
        &fb.colour,
        &fa.depth,
        w as usize,
        h as usize,
        &k,
        &colour_from_depth.as_mat4(),
    );
    let mut cpu_box = BoxState::new(cfg.face_size);
    let centre = glam::Vec3::from(object.centre.map(|x| x as f32));
    let half = object.radius as f32;
    arlight::cpu::envbox::update(
        &mut cpu_box,
        &fa.depth,
        &rgb,
        (w, h),
        &k,
        &a,
        centre,
        half,
        &cfg,
    );
    assert_eq!(cpu_box.counts, warped.counts);
    // pow()'s rounding, and an 8-bit rounding that float rounding may tip (a few texels).
    let diffs: Vec<f32> = observed
        .iter()
        .map(|&t| {
            (0..3)
                .map(|c| (cpu_box.texels[t][c] - warped.texels[t][c]).abs())
                .fold(0.0, f32::max)
        })
        .collect();
    let off = diffs.iter().filter(|&&d| d > 1e-5).count();
    let worst = diffs.iter().copied().fold(0.0, f32::max);
    println!("against the CPU reference: {off} texels differ by over 1e-5, at most {worst:e}");
    assert!(
        off <= observed.len() / 1000 && worst < 0.02,
        "{off} texels, up to {worst}"
    );
    common::assert_no_validation_messages(&ctx);
}
