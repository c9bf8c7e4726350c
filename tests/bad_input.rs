//! Bad input gets one line naming the file or value, and exit code 2; never a panic.

mod common;

use common::{expect_bad, expect_bad_command};

use std::path::{Path, PathBuf};

/// A TUM folder with the first `n` entries of tum_fr1_xyz_37 (copied into a temp folder).
fn small_tum(name: &str, n: usize) -> tempfile::TempDir {
    let src = common::data_dir().join("tum_fr1_xyz_37");
    let dir_tmp = common::temp_dir(&format!("fr1-{name}"));
    let dir = dir_tmp.path();
    for list in ["rgb.txt", "depth.txt"] {
        let text = std::fs::read_to_string(src.join(list)).unwrap();
        let lines: Vec<&str> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .take(n)
            .collect();
        for l in &lines {
            let file = l.split_whitespace().nth(1).unwrap();
            std::fs::create_dir_all(dir.join(Path::new(file).parent().unwrap())).unwrap();
            std::fs::copy(src.join(file), dir.join(file)).unwrap();
        }
        std::fs::write(dir.join(list), lines.join("\n") + "\n").unwrap();
    }
    dir_tmp
}

fn first_depth_file(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(dir.join("depth.txt")).unwrap();
    dir.join(
        text.lines()
            .next()
            .unwrap()
            .split_whitespace()
            .nth(1)
            .unwrap(),
    )
}

/// Writes a `w` x `h` 16-bit depth PNG with no depth over `path`.
fn blank_depth_png(path: &Path, w: u32, h: u32) {
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(w, h)
        .save(path)
        .unwrap();
}

#[test]
fn missing_folder_and_lists() {
    expect_bad(&["--input", "tum:/nonexistent/tum"], "/nonexistent/tum");
    let dir_tmp = small_tum("no-rgb", 3);
    let dir = dir_tmp.path();
    std::fs::remove_file(dir.join("rgb.txt")).unwrap();
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "rgb.txt");
    let dir_tmp = small_tum("no-depth", 3);
    let dir = dir_tmp.path();
    std::fs::remove_file(dir.join("depth.txt")).unwrap();
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "depth.txt");
}

#[test]
fn corrupt_8bit_and_wrong_size_png() {
    let dir_tmp = small_tum("corrupt", 3);
    let dir = dir_tmp.path();
    let f = first_depth_file(dir);
    std::fs::write(&f, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    let input = format!("tum:{}", dir.display());
    expect_bad(
        &["--input", &input],
        f.file_name().unwrap().to_str().unwrap(),
    );

    let dir_tmp = small_tum("eight-bit", 3);
    let dir = dir_tmp.path();
    let f = first_depth_file(dir);
    image::GrayImage::new(640, 480).save(&f).unwrap();
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "16-bit");

    // Every depth frame after the first is smaller than the first.
    let dir_tmp = small_tum("size", 3);
    let dir = dir_tmp.path();
    let text = std::fs::read_to_string(dir.join("depth.txt")).unwrap();
    for line in text.lines().skip(1) {
        blank_depth_png(&dir.join(line.split_whitespace().nth(1).unwrap()), 320, 240);
    }
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "expected 640x480");
}

#[test]
fn empty_sequence() {
    let dir_tmp = small_tum("empty", 0);
    let dir = dir_tmp.path();
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "empty sequence");
}

#[test]
fn bad_options() {
    expect_bad(&["--intrinsics", "525,525,319.5"], "--intrinsics");
    expect_bad(&["--intrinsics", "a,b,c,d"], "--intrinsics");
    expect_bad(&["--input", "kinect:foo"], "kinect:foo");
    expect_bad(&["--set", "bilateral.radius=-1"], "bilateral.radius");
    expect_bad(&["--set", "bilateral.nonsense=1"], "nonsense");
    expect_bad(
        &["--set", "source.colour_distortion=[0.1,0.2]"],
        "source.colour_distortion",
    );
    expect_bad(
        &["--set", "source.colour_distortion=[1e30,0,0,0,0]"],
        "source.colour_distortion",
    );
    // A lens whose radial mapping turns back within the image cannot be undone.
    expect_bad(
        &["--set", "source.colour_distortion=[-3,0,0,0,0]"],
        "folds the image over itself",
    );
    expect_bad(
        &["--config", "/nonexistent/arlight.toml"],
        "/nonexistent/arlight.toml",
    );
    // Counts: at least one frame; iterations and synthetic frames within their bounds (not a
    // profiler overflow or an allocation abort); a negative value is the option's to refuse.
    expect_bad(&["--frames", "0"], "--frames");
    expect_bad(&["--frames", "-3"], "--frames");
    expect_bad(&["--intrinsics", "-500,500,320,240"], "--intrinsics");
    expect_bad(
        &["--set", "tracking.iterations=[300,5,4]"],
        "tracking.iterations",
    );
    expect_bad(
        &["--set", "synthetic.frames=4000000000"],
        "synthetic.frames",
    );
    expect_bad(
        &["--set", "tracking.max_signal_condition=0.5"],
        "tracking.max_signal_condition",
    );
    expect_bad(
        &["--set", "tracking.check_signal_above=nan"],
        "tracking.check_signal_above",
    );
    expect_bad_command(&["bench", "--frames", "0"], "--frames");
    // bench needs more than its 5 warm-up frames.
    expect_bad_command(&["bench", "--frames", "5"], "at least 6");
    expect_bad(&["--depth-scale", "NaN"], "--depth-scale");
    expect_bad(&["--depth-scale", "-5000"], "--depth-scale");
    // Missing options are named; a missing command says what is expected.
    expect_bad_command(&["eval", "--trajectory", "t.txt"], "--groundtruth");
    expect_bad_command(&[], "expected a command");
}

#[test]
fn values_that_must_agree_can_be_set_in_any_order() {
    // The config is checked once every --set is in, so levels and iterations can change
    // together, whichever comes first.
    for sets in [
        ["maps.levels=2", "tracking.iterations=[3,3]"],
        ["tracking.iterations=[3,3]", "maps.levels=2"],
    ] {
        let (code, out, err) =
            common::arlight(&["run", "--print-config", "--set", sets[0], "--set", sets[1]]);
        assert_eq!(code, 0, "{sets:?}: {err}");
        assert!(
            out.contains("levels = 2") && out.contains("iterations = [3, 3]"),
            "{out}"
        );
    }
}

#[test]
fn repeated_timestamps_and_a_preset_at_another_size() {
    let dir_tmp = small_tum("repeat", 4);
    let dir = dir_tmp.path();
    let text = std::fs::read_to_string(dir.join("depth.txt")).unwrap();
    let third = text.lines().nth(2).unwrap().to_string();
    std::fs::write(dir.join("depth.txt"), format!("{text}{third}\n")).unwrap();
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "same timestamp");

    // The folder's name (fr1-...) gives TUM's freiburg1 calibration, made at 640x480.
    let dir_tmp = small_tum("half-size", 3);
    let dir = dir_tmp.path();
    blank_depth_png(&first_depth_file(dir), 320, 240);
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "freiburg1 calibration");
}

#[test]
fn a_position_too_large_to_evaluate() {
    let dir_tmp = common::temp_dir("huge-position");
    let dir = dir_tmp.path();
    let (est, gt) = (dir.join("est.txt"), dir.join("gt.txt"));
    let lines = |x: &str| format!("1.0 {x} 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n3.0 0 1 0 0 0 0 1\n");
    std::fs::write(&est, lines("1e308")).unwrap();
    std::fs::write(&gt, lines("0")).unwrap();
    let (est, gt) = (est.to_str().unwrap(), gt.to_str().unwrap());
    expect_bad_command(&["eval", "--trajectory", est, "--groundtruth", gt], "1e308");
}

#[test]
fn unpaired_frames_are_counted_not_fatal() {
    // Drop one colour frame: its depth frame goes unpaired, which the report counts.
    let dir_tmp = small_tum("unpaired", 4);
    let dir = dir_tmp.path();
    let text = std::fs::read_to_string(dir.join("rgb.txt")).unwrap();
    let kept: Vec<&str> = text.lines().skip(1).collect();
    std::fs::write(dir.join("rgb.txt"), kept.join("\n") + "\n").unwrap();
    let out_tmp = common::temp_dir("unpaired-out");
    let out = out_tmp.path();
    let input = format!("tum:{}", dir.display());
    let (code, stdout, err) = common::arlight(&[
        "run",
        "--headless",
        "--input",
        &input,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains(out.to_str().unwrap()),
        "run prints where its outputs went: {stdout}"
    );
    let report = common::read_json(&out.join("report.json"));
    let frames = &report["frames"];
    assert_eq!(frames["processed"], frames["paired"]);
    assert_eq!(
        frames["unpaired_depth"].as_u64().unwrap() + frames["paired"].as_u64().unwrap(),
        4
    );
    assert!(frames["unpaired_depth"].as_u64().unwrap() >= 1);
}

#[cfg(feature = "openni")]
#[test]
fn absent_sensor_and_missing_recording() {
    expect_bad(&["--input", "openni"], "no OpenNI2 device found");
    expect_bad(
        &["--input", "oni:/nonexistent/room.oni"],
        "/nonexistent/room.oni",
    );
    let tmp = common::temp_dir("never-written");
    let never = tmp.path().join("rec");
    let (code, _, err) = common::arlight(&[
        "record",
        "--input",
        "openni",
        "--out",
        never.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no OpenNI2 device found"), "{err}");
    assert!(!never.join("depth.txt").exists());
}

#[test]
fn a_frame_without_depth_is_lost_not_fatal() {
    // The frames after the first have no valid depth: tracking marks them lost and holds the
    // pose, the boxes skip them, and the run goes on; with given poses the boxes take them and
    // see nothing.
    let dir_tmp = small_tum("no-depth-frame", 4);
    let dir = dir_tmp.path();
    let text = std::fs::read_to_string(dir.join("depth.txt")).unwrap();
    for line in text.lines().skip(1) {
        let later = dir.join(line.split_whitespace().nth(1).unwrap());
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(640, 480)
            .save(&later)
            .unwrap();
    }
    let out_tmp = common::temp_dir("no-depth-frame-out");
    let out = out_tmp.path();
    let o = out.to_str().unwrap();
    let input = format!("tum:{}", dir.display());
    let (code, _, err) = common::arlight(&["run", "--headless", "--input", &input, "--out", o]);
    assert_eq!(code, 0, "{err}");
    let frames = std::fs::read_to_string(out.join("frames.csv")).unwrap();
    let states: Vec<&str> = frames
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert!(states.contains(&"lost"), "{frames}");
    let trajectory = std::fs::read_to_string(out.join("trajectory.txt")).unwrap();
    assert!(
        !trajectory.contains("NaN") && !trajectory.contains("inf"),
        "{trajectory}"
    );
    // A lost frame's condition (of a singular system) is left empty, never `inf`.
    assert!(
        !frames.contains("inf") && !frames.contains("NaN"),
        "{frames}"
    );
    let poses = out.join("trajectory.txt");
    let given_tmp = common::temp_dir("no-depth-frame-given");
    let given = given_tmp.path();
    let (code, _, err) = common::arlight(&[
        "run",
        "--headless",
        "--input",
        &input,
        "--out",
        given.to_str().unwrap(),
        "--poses",
        poses.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let report = common::read_json(&given.join("report.json"));
    assert_eq!(report["frames"]["processed"], report["frames"]["paired"]);
}

// ---------------------------------------------------------------------------------------------
// Defects found by trying bad input as a new user would (issue 21).

/// A copy of kinect_window.oni in `dir` with the byte at `offset` changed from `from` to `to`.
#[cfg(feature = "openni")]
fn patched_oni(dir: &Path, offset: usize, from: u8, to: u8) -> PathBuf {
    let mut bytes =
        std::fs::read(common::data_dir().join("oni_kinect_window/kinect_window.oni")).unwrap();
    assert_eq!(bytes[offset], from, "the recording changed: byte {offset}");
    bytes[offset] = to;
    let path = dir.join(format!("patched-{offset}.oni"));
    std::fs::write(&path, bytes).unwrap();
    path
}

#[cfg(feature = "openni")]
#[test]
fn a_corrupted_oni_record_is_refused_not_a_crash() {
    let tmp = tempfile::tempdir().unwrap();
    // A property record's name (SIGSEGV inside OpenNI2's file player), and a video-mode
    // property's name (colour frames of size 0, then a panic).
    for (offset, from, to) in [(26316, 0x69, 0xf2), (31012, 0x4f, 0x13)] {
        let oni = patched_oni(tmp.path(), offset, from, to);
        let input = format!("oni:{}", oni.display());
        expect_bad(&["--input", &input], "corrupt or truncated");
        let out = tmp.path().join(format!("record-{offset}"));
        expect_bad_command(
            &["record", "--input", &input, "--out", out.to_str().unwrap()],
            oni.to_str().unwrap(),
        );
    }
}

/// Runs arlight with stdout on `/dev/full`; returns (exit code, stderr).
fn with_stdout_full(args: &[&str]) -> (i32, String) {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_arlight"))
        .args(args)
        .env("ARLIGHT_VALIDATION", "1")
        .stdout(full)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_closed_or_full_stdout_is_not_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = out.to_str().unwrap();
    let run = ["run", "--headless", "--frames", "3", "--out", o];
    let (code, err) = with_stdout_full(&run);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(
        common::read_json(&out.join("report.json"))["status"],
        "complete"
    );
    // `| true`: the pipe's reader is gone before anything is written.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_arlight"))
        .args(run)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let done = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let traj = out.join("trajectory.txt");
    let t = traj.to_str().unwrap();
    for args in [
        &["run", "--print-config"][..],
        &["devices"][..],
        &["eval", "--trajectory", t, "--groundtruth", t][..],
        &["eval", "--json", "--trajectory", t, "--groundtruth", t][..],
    ] {
        let (code, err) = with_stdout_full(args);
        assert_eq!(code, 0, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// A PNG file that declares `w` x `h` 16-bit grey pixels and holds none (its header is valid,
/// its image data is not): only a reader that decodes it would find out.
fn png_header_only(path: &Path, w: u32, h: u32) {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let chunk = |kind: &[u8], data: &[u8]| {
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        let mut c = (data.len() as u32).to_be_bytes().to_vec();
        c.extend_from_slice(&body);
        c.extend_from_slice(&crc32(&body).to_be_bytes());
        c
    };
    let mut ihdr = w.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[16, 0, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(
        b"IDAT",
        &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    ));
    png.extend(chunk(b"IEND", &[]));
    std::fs::write(path, png).unwrap();
}

#[test]
fn an_image_larger_than_4096_a_side_is_refused_before_decoding() {
    let dir_tmp = small_tum("huge", 2);
    let dir = dir_tmp.path();
    png_header_only(&first_depth_file(dir), 11500, 11500);
    let input = format!("tum:{}", dir.display());
    expect_bad(&["--input", &input], "at most 4096 pixels a side");
}

/// Runs `arlight` on `args` and fails if it has not ended within 60 s (killed then).
fn arlight_within_a_minute(args: &[&str]) -> (i32, String) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_arlight"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return (
                status.code().unwrap_or(-1),
                common::child_stderr(&mut child),
            );
        }
        if start.elapsed() > std::time::Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{args:?} did not end within 60 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

fn mkfifo(path: &Path) {
    let ok = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap()
        .success();
    assert!(ok, "mkfifo {}", path.display());
}

#[test]
fn only_regular_files_of_a_bounded_size_are_read() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    let fifo = tmp.path().join("fifo");
    mkfifo(&fifo);
    let f = fifo.to_str().unwrap();
    let big = tmp.path().join("big.toml");
    std::fs::write(&big, "# padding\n".repeat(200_000)).unwrap();
    for (config, needle) in [
        ("/dev/zero", "not a regular file"),
        (f, "not a regular file"),
        (big.to_str().unwrap(), "more than"),
    ] {
        let args = ["run", "--headless", "--config", config, "--out", o];
        let (code, err) = arlight_within_a_minute(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // rgb.txt that is /dev/zero, and a depth PNG that is a FIFO.
    let dir_tmp = small_tum("zero-list", 2);
    let dir = dir_tmp.path();
    std::fs::remove_file(dir.join("rgb.txt")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", dir.join("rgb.txt")).unwrap();
    let input = format!("tum:{}", dir.display());
    let (code, err) =
        arlight_within_a_minute(&["run", "--headless", "--input", &input, "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("rgb.txt") && err.contains("not a regular file"),
        "{err}"
    );
    let dir_tmp = small_tum("fifo-png", 2);
    let dir = dir_tmp.path();
    let png = first_depth_file(dir);
    std::fs::remove_file(&png).unwrap();
    mkfifo(&png);
    let input = format!("tum:{}", dir.display());
    let (code, err) =
        arlight_within_a_minute(&["run", "--headless", "--input", &input, "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a regular file"), "{err}");
}

#[test]
fn objects_beyond_1e9_m_are_refused() {
    expect_bad(&["--object", "sphere@1e39,0,1"], "sphere@1e39,0,1");
    expect_bad(&["--object", "sphere@0,0,1:1e39"], "1e39");
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("far.toml");
    std::fs::write(
        &config,
        "[[object]]\nkind = \"sphere\"\ncentre = [0.0, 1e39, 1.0]\n",
    )
    .unwrap();
    expect_bad(&["--config", config.to_str().unwrap()], "object");
}

#[test]
fn list_paths_that_leave_the_folder_are_refused() {
    for (name, path) in [("parent", "../x.png"), ("absolute", "/etc/passwd")] {
        let dir_tmp = small_tum(name, 2);
        let dir = dir_tmp.path();
        let text = std::fs::read_to_string(dir.join("depth.txt")).unwrap();
        let first = text
            .lines()
            .next()
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap();
        std::fs::write(
            dir.join("depth.txt"),
            format!(
                "{first} {path}\n{}",
                text.lines().skip(1).collect::<Vec<_>>().join("\n")
            ),
        )
        .unwrap();
        let input = format!("tum:{}", dir.display());
        expect_bad(&["--input", &input], "leaves the folder");
    }
}

#[test]
fn bad_objects_and_shading_options() {
    // --object: the radius, the kind, the material, their count, the coordinates.
    for (arg, needle) in [
        ("sphere@0,0,1:0", "'0'"),
        ("sphere@0,0,1:-0.1", "'-0.1'"),
        ("sphere@0,0,1:abc", "'abc'"),
        ("cone@0,0,1", "unknown kind 'cone'"),
        ("sphere@0,0,1:0.1:0.2", "second radius"),
        ("sphere@0,0,1:mirror:glass", "two materials"),
        ("sphere@0,0,1:0.1:plastic", "'plastic'"),
        ("sphere@0,1", "sphere@0,1"),
        ("sphere@0,1,2,3", "sphere@0,1,2,3"),
    ] {
        expect_bad(&["--object", arg], needle);
    }
    // The same in [[object]] tables.
    let tmp = tempfile::tempdir().unwrap();
    for (i, (table, needle)) in [
        (
            "kind = \"sphere\"\ncentre = [0.0, 0.0, 1.0]\nradius = 0.0",
            "object",
        ),
        (
            "kind = \"sphere\"\ncentre = [0.0, 0.0, 1.0]\nradius = -1.0",
            "object",
        ),
        ("kind = \"cone\"\ncentre = [0.0, 0.0, 1.0]", "cone"),
        (
            "kind = \"cube\"\ncentre = [0.0, 0.0, 1.0]\nmaterial = \"plastic\"",
            "plastic",
        ),
        ("kind = \"cube\"\ncentre = [0.0, 1.0]", "length 2"),
        (
            "kind = \"cube\"\ncentre = [0.0, 0.0, 1.0]\ncolour = [2.0, 0.0, 0.0]",
            "object.colour",
        ),
    ]
    .iter()
    .enumerate()
    {
        let config = tmp.path().join(format!("object{i}.toml"));
        std::fs::write(&config, format!("[[object]]\n{table}\n")).unwrap();
        expect_bad(&["--config", config.to_str().unwrap()], needle);
    }
    // [objects] and [shadows] values.
    for (set, needle) in [
        ("shadows.floor=1.5", "shadows.floor"),
        ("shadows.floor=-0.1", "shadows.floor"),
        ("objects.ks=-0.5", "objects.ks"),
        ("objects.shininess=0", "objects.shininess"),
        ("objects.ior=-1", "objects.shininess / ior"),
        (
            "objects.visibility_tolerance=0",
            "objects.visibility_tolerance",
        ),
        ("objects.colour=[0.5,0.5]", "objects.colour"),
    ] {
        expect_bad(&["--set", set], needle);
    }
}
