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
    };
    engine.set_objects(&[object]).unwrap();
    for _ in 0..4 {
        let frame = source.next_frame().unwrap().unwrap();
        let t = engine.process(&frame, None, true).unwrap().timings;
        let names: Vec<&str> = t.scopes.iter().map(|s| s.name).collect();
        // One submit for source, bilateral and maps, one per tracking iteration, one for
        // accumulate, envbox and lights: the profiler keeps every scope of the frame.
        assert_eq!(names[..3], ["source", "bilateral", "maps"]);
        assert!(
            names.ends_with(&["accumulate", "envbox", "lights"]),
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
