//! The main job on the synthetic room, and the profiler's consistency.

mod common;

use arlight::config::Config;
use arlight::frame::Engine;
use arlight::io::synthetic::SyntheticSource;
use arlight::io::FrameSource;

#[test]
fn profiler_is_consistent() {
    // Consistency, not speed: the scopes of a frame are in submission order on one queue, so
    // they are ordered by start and do not overlap; each takes time; and they sum to at most
    // the host's submit-to-fence time plus 1 ms (DESIGN.md, GPU timing).
    let ctx = common::context();
    let config = Config::default();
    let mut source = SyntheticSource::new(&ctx, &config.synthetic, None).unwrap();
    let mut engine = Engine::new(&ctx, &config, 640, 480).unwrap();
    let (centre, radius) = arlight::io::synthetic::Scene::room().default_object;
    let object = arlight::config::VirtualObject {
        kind: arlight::config::ObjectKind::Sphere,
        centre,
        radius,
        material: arlight::config::Material::Phong,
        colour: None,
    };
    engine.set_objects(&[object]).unwrap();
    for _ in 0..4 {
        let frame = source.next_frame().unwrap().unwrap();
        let t = engine.process(&frame, None, true).unwrap().timings;
        let names: Vec<&str> = t.scopes.iter().map(|s| s.name).collect();
        // One submit for source, bilateral and maps, one per tracking iteration, one for
        // accumulate, envbox and lights (then one for a new keyframe's copy, or a revisit's
        // alignment before accumulate: `keyframes`), one for objects, shadows, composite and
        // views: the profiler keeps every scope.
        assert_eq!(names[..3], ["source", "bilateral", "maps"]);
        let main: Vec<&str> = names
            .iter()
            .copied()
            .filter(|n| *n != "keyframes")
            .collect();
        assert!(
            main.ends_with(&[
                "accumulate",
                "envbox",
                "lights",
                "objects",
                "shadows",
                "composite",
                "views"
            ]),
            "{names:?}"
        );
        let stages = [
            "source",
            "bilateral",
            "maps",
            "tracking",
            "accumulate",
            "envbox",
            "lights",
            "objects",
            "shadows",
            "composite",
            "views",
            "keyframes",
        ];
        assert!(names.iter().all(|n| stages.contains(n)), "{names:?}");
        // Times are from the frame's earliest timestamp: the first scope submitted holds it.
        assert_eq!(t.scopes[0].start_ns, 0.0, "{:?}", t.scopes[0]);
        let mut sum = 0.0;
        for (i, s) in t.scopes.iter().enumerate() {
            // Every scope records work (copies, dispatches), which takes GPU time: an end at its
            // start is the profiler's clamp of an end timestamp before its start.
            assert!(
                s.end_ns > s.start_ns,
                "scope {i} {s:?} ends at or before its start"
            );
            if i > 0 {
                let before = &t.scopes[i - 1];
                assert!(
                    s.start_ns >= before.end_ns,
                    "scope {i} {s:?} starts before scope {} {before:?} ends",
                    i - 1
                );
            }
            sum += s.ms();
        }
        assert!(
            sum <= t.host_submit_ms + 1.0,
            "scopes {sum} ms > host {} ms + 1",
            t.host_submit_ms
        );
    }
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn main_job_writes_its_outputs() {
    let out_tmp = common::temp_dir("main-job");
    let out = out_tmp.path();
    let o = out.to_str().unwrap();
    let (code, stdout, err) = common::arlight(&["run", "--headless", "--frames", "3", "--out", o]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains(o), "{stdout}");
    for f in [
        "report.json",
        "timings.csv",
        "trace.json",
        "groundtruth.txt",
        "scene.json",
        "depth/000000.png",
        "depth/000002.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "complete");
    assert!(report.get("error").is_none(), "{report}");
    assert_eq!(report["input"], "synthetic");
    assert_eq!(report["frames"]["processed"], 3);
    assert!(report["stages"]["bilateral"]["median_ms"].as_f64().unwrap() > 0.0);
    // The device the run used, as the device reports it: the one this test's context picks
    // (the same ARLIGHT_DEVICE filter and ranking), its type one of Vulkan's
    // (VkPhysicalDeviceType) as report.json names them.
    let ctx = common::context();
    let device = &report["device"];
    assert_eq!(device["name"], ctx.info.name.as_str(), "{device}");
    assert_eq!(device["type"], ctx.info.kind.as_str(), "{device}");
    let kind = device["type"].as_str().unwrap_or_default();
    assert!(
        ["other", "integrated", "discrete", "virtual", "cpu"].contains(&kind),
        "{device}"
    );
    let csv = std::fs::read_to_string(out.join("timings.csv")).unwrap();
    assert_eq!(csv.lines().next(), Some("frame,stage,gpu_ms"));
    assert_eq!(csv.lines().filter(|l| l.contains(",bilateral,")).count(), 3);
    let trace: serde_json::Value = common::read_json(&out.join("trace.json"));
    let events = trace["traceEvents"].as_array().unwrap();
    assert!(events
        .iter()
        .any(|e| e["name"] == "bilateral" && e["tid"] == 1));
    assert!(events.iter().any(|e| e["tid"] == 2 && e["ph"] == "X"));
    let depth = image::open(out.join("depth/000000.png")).unwrap();
    assert_eq!(
        (depth.width(), depth.height()),
        (1280, 480),
        "raw and filtered side by side"
    );
    let gt = std::fs::read_to_string(out.join("groundtruth.txt")).unwrap();
    let first = gt.lines().find(|l| !l.starts_with('#')).unwrap();
    let v: Vec<f64> = first
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(
        &v[1..],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        "the ground truth starts at the identity"
    );
    let scene = common::read_json(&out.join("scene.json"));
    assert_eq!(scene["emitters"].as_array().unwrap().len(), 3);
    assert_eq!(scene["distractors"].as_array().unwrap().len(), 2);
}

#[test]
fn print_config_round_trips() {
    let (code, stdout, err) =
        common::arlight(&["run", "--print-config", "--set", "bilateral.sigma_space=4"]);
    assert_eq!(code, 0, "{err}");
    let parsed: Config = toml::from_str(&stdout).unwrap();
    let mut expected = Config::default();
    expected.bilateral.sigma_space = 4.0;
    assert_eq!(parsed, expected);
}

#[test]
fn bench_json_reports_every_stage_and_the_iterations() {
    // Structure, not speed: `arlight bench --json` on 8 TUM frames (5 warm-up) under the
    // validation layer.
    let seq = common::data_dir().join("tum_fr1_xyz_37");
    let input = format!("tum:{}", seq.display());
    let (code, stdout, stderr) =
        common::arlight(&["bench", "--json", "--input", &input, "--frames", "8"]);
    assert_eq!(code, 0, "{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).expect("bench --json prints JSON");
    assert_eq!(r["frames"], 8);
    assert_eq!(r["warmup"], 5);
    for stage in ["source", "bilateral", "maps", "tracking", "accumulate"] {
        let s = &r["stages"][stage];
        assert_eq!(s["samples"], 3, "{stage}: {s}");
        let (p10, median, p90) = (
            s["p10_ms"].as_f64().unwrap(),
            s["median_ms"].as_f64().unwrap(),
            s["p90_ms"].as_f64().unwrap(),
        );
        assert!(0.0 < p10 && p10 <= median && median <= p90, "{stage}: {s}");
    }
    // At most the configured 10 + 5 + 4 iterations, at least one per level.
    let (all, full) = (
        r["tracking_iterations_mean"].as_f64().unwrap(),
        r["tracking_full_iterations_mean"].as_f64().unwrap(),
    );
    assert!(
        (3.0..=19.0).contains(&all) && (1.0..=10.0).contains(&full) && full < all,
        "{r}"
    );
}

#[test]
fn a_reused_out_folder_is_cleared_and_a_failed_run_says_error() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // An earlier run's outputs, and a file of the user's.
    std::fs::create_dir_all(out.join("depth")).unwrap();
    std::fs::create_dir_all(out.join("envbox/sphere7")).unwrap();
    for f in [
        "depth/000099.png",
        "envbox/sphere7/preview.png",
        "lights.json",
        "trace.json",
        "scene.json",
        "groundtruth.txt",
        "notes.txt",
    ] {
        std::fs::write(out.join(f), "earlier").unwrap();
    }
    std::fs::write(out.join("report.json"), "{\"lights\": 3}").unwrap();
    // A TUM folder whose second depth PNG is broken: the run fails at frame 1.
    let src = common::data_dir().join("tum_fr1_xyz_37");
    let dir = tmp.path().join("fr1");
    std::fs::create_dir_all(&dir).unwrap();
    for list in ["rgb.txt", "depth.txt"] {
        let text = std::fs::read_to_string(src.join(list)).unwrap();
        let lines: Vec<&str> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .take(2)
            .collect();
        for (k, l) in lines.iter().enumerate() {
            let file = l.split_whitespace().nth(1).unwrap();
            std::fs::create_dir_all(dir.join(file).parent().unwrap()).unwrap();
            if list == "depth.txt" && k == 1 {
                std::fs::write(dir.join(file), "not a png").unwrap();
            } else {
                std::fs::copy(src.join(file), dir.join(file)).unwrap();
            }
        }
        std::fs::write(dir.join(list), lines.join("\n") + "\n").unwrap();
    }
    let input = format!("tum:{}", dir.display());
    let o = out.to_str().unwrap();
    let (code, _, err) = common::arlight(&["run", "--headless", "--input", &input, "--out", o]);
    assert_eq!(code, 2, "{err}");
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "error", "{report}");
    let line = report["error"].as_str().unwrap();
    assert!(
        err.contains(line),
        "report.json's error '{line}' is not the printed one: {err}"
    );
    assert_eq!(report["frames"]["processed"], 1, "{report}");
    for gone in [
        "depth/000099.png",
        "envbox/sphere7",
        "scene.json",
        "groundtruth.txt",
    ] {
        assert!(
            !out.join(gone).exists(),
            "{gone} of the earlier run is still there"
        );
    }
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "earlier"
    );
    // The frame processed before the error has its outputs, valid.
    common::read_json(&out.join("trace.json"));
    common::read_json(&out.join("lights.json"));
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");

    // Failing before any frame: the report says so too.
    let (code, _, err) = common::arlight(&[
        "run",
        "--headless",
        "--input",
        "tum:/nonexistent",
        "--out",
        o,
    ]);
    assert_eq!(code, 2, "{err}");
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "error", "{report}");
    assert!(
        report["error"].as_str().unwrap().contains("/nonexistent"),
        "{report}"
    );
    assert!(!out.join("lights.json").exists());
}

/// Waits up to `secs` seconds for `done`, polling.
fn wait_for(secs: u64, what: &str, mut done: impl FnMut() -> bool) {
    let start = std::time::Instant::now();
    while !done() {
        assert!(
            start.elapsed().as_secs() < secs,
            "{what}: not within {secs} s"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

#[test]
fn an_interrupted_run_finishes_its_outputs_and_exits_130() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_arlight"))
        .args([
            "run",
            "--headless",
            "--frames",
            "1000",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("ARLIGHT_VALIDATION", "1")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let rows = || {
        std::fs::read_to_string(out.join("frames.csv"))
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0)
    };
    wait_for(300, "two frames", || rows() >= 2);
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "running", "{report}");
    // trace.json is on disk as the frames go, not held until the end.
    let trace = std::fs::read_to_string(out.join("trace.json")).unwrap();
    assert!(trace.contains("\"ph\":\"X\""), "{trace}");
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let mut code = None;
    wait_for(300, "exit after SIGINT", || {
        code = child.try_wait().unwrap();
        code.is_some()
    });
    let err = common::child_stderr(&mut child);
    assert_eq!(code.unwrap().code(), Some(130), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "interrupted", "{report}");
    let processed = report["frames"]["processed"].as_u64().unwrap() as usize;
    assert!((2..1000).contains(&processed), "{report}");
    assert_eq!(rows(), processed);
    let trace = common::read_json(&out.join("trace.json"));
    assert!(trace["traceEvents"].as_array().unwrap().len() > 2);
    common::read_json(&out.join("lights.json"));
    let trajectory = std::fs::read_to_string(out.join("trajectory.txt")).unwrap();
    assert_eq!(
        trajectory.lines().filter(|l| !l.starts_with('#')).count(),
        processed
    );
}
