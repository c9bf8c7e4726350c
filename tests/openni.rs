//! OpenNI2 input: playback of the real Kinect v1 recording `kinect_window.oni`, recording it as a
//! TUM folder, and the errors for a missing sensor and missing or broken files.
//!
//! The reference depth (`reference/depth_NN_<ts>.png`, 16-bit mm) was decoded independently of
//! OpenNI2 and is stored as recorded, i.e. mirrored; arlight delivers un-mirrored images, so
//! stored column x is arlight's column 639 - x.

#![cfg(feature = "openni")]

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use arlight::camera::Intrinsics;
use arlight::capture::Capture;
use arlight::io::oni::OniSource;
use arlight::io::record::record;
use arlight::io::FrameSource;

const W: usize = 640;
const H: usize = 480;

fn data_dir() -> PathBuf {
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/oni_kinect_window"
    ));
    assert!(
        dir.join("kinect_window.oni").is_file() && dir.join("reference").is_dir(),
        "test data missing: expected {}/kinect_window.oni and reference/ (see DESIGN.md, Data)",
        dir.display()
    );
    dir.to_path_buf()
}

/// OpenNI2 is one process-wide context; the tests use it one at a time.
fn openni_lock() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    let _ = env_logger::builder().is_test(true).try_init();
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The 12 reference depth images: (timestamp in us, stored (mirrored) depth in mm).
fn reference_depth() -> Vec<(u64, Vec<u16>)> {
    let dir = data_dir().join("reference");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("depth_") && n.ends_with(".png"))
        .collect();
    names.sort();
    assert_eq!(
        names.len(),
        12,
        "expected 12 reference depth PNGs in {}",
        dir.display()
    );
    names
        .iter()
        .map(|n| {
            let ts: u64 = n
                .trim_end_matches(".png")
                .rsplit('_')
                .next()
                .unwrap()
                .parse()
                .unwrap();
            (ts, read_png16(&dir.join(n)))
        })
        .collect()
}

fn read_png16(path: &Path) -> Vec<u16> {
    let img = image::open(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    assert!(
        matches!(img, image::DynamicImage::ImageLuma16(_)),
        "{} is not a 16-bit grey PNG",
        path.display()
    );
    let img = img.into_luma16();
    assert_eq!(
        (img.width() as usize, img.height() as usize),
        (W, H),
        "{}",
        path.display()
    );
    img.into_raw()
}

fn read_all(source: &mut OniSource) -> Vec<Capture> {
    let mut frames = Vec::new();
    while let Some(f) = source.next_frame().expect("next_frame") {
        frames.push(f);
    }
    frames
}

/// Stored (mirrored) column x of the reference is column W-1-x of an un-mirrored frame.
fn unmirror_mm(stored: &[u16]) -> Vec<u16> {
    let mut out = vec![0u16; W * H];
    for y in 0..H {
        for x in 0..W {
            out[y * W + x] = stored[y * W + (W - 1 - x)];
        }
    }
    out
}

fn oni_path() -> PathBuf {
    data_dir().join("kinect_window.oni")
}

#[test]
fn kinect_window_plays_every_frame_unmirrored() {
    let _lock = openni_lock();
    let mut source = OniSource::open_file(&oni_path(), None).expect("open kinect_window.oni");
    assert_eq!(source.len(), Some(12), "frame count known up front");
    assert_eq!(source.size(), (640, 480));
    assert_eq!(
        source.intrinsics(),
        Intrinsics::KINECT_V1,
        "a recording without --intrinsics uses the Kinect v1 default"
    );
    let p = source.pairing();
    assert_eq!(
        (
            p.depth,
            p.colour,
            p.paired,
            p.unpaired_depth,
            p.unpaired_colour
        ),
        (12, 12, 12, 0, 0),
        "pairing {p:?}"
    );
    assert!(
        source.describe().starts_with("oni:"),
        "{}",
        source.describe()
    );

    let frames = read_all(&mut source);
    assert!(source.next_frame().unwrap().is_none(), "stays at the end");
    assert_eq!(frames.len(), 12);
    let reference = reference_depth();

    let mut previous = f64::NEG_INFINITY;
    for (i, (frame, (ref_ts, stored))) in frames.iter().zip(&reference).enumerate() {
        assert_eq!(frame.index, i);
        assert_eq!((frame.width, frame.height), (640, 480));
        assert_eq!(frame.depth.len(), W * H);
        assert_eq!(frame.colour.len(), W * H * 3);
        assert!(
            frame.timestamp > previous,
            "frame {i}: timestamps must increase"
        );
        previous = frame.timestamp;
        assert_eq!(
            (frame.timestamp * 1e6).round() as u64,
            *ref_ts,
            "frame {i}: the depth timestamp"
        );

        // Depth to the millimetre, pixel for pixel, against the independent decode.
        let expected = unmirror_mm(stored);
        let mut mismatches = 0;
        for (k, (&d, &mm)) in frame.depth.iter().zip(&expected).enumerate() {
            let got = (d * 1000.0).round() as i64;
            if got != mm as i64 {
                if mismatches < 5 {
                    eprintln!(
                        "frame {i} pixel ({}, {}): {got} mm, reference {mm} mm",
                        k % W,
                        k / W
                    );
                }
                mismatches += 1;
            }
        }
        assert_eq!(
            mismatches, 0,
            "frame {i}: depth differs from {ref_ts} at {mismatches} pixels"
        );

        let valid: Vec<f32> = frame.depth.iter().copied().filter(|&d| d > 0.0).collect();
        let in_range = valid.iter().filter(|&&d| (0.5..=5.0).contains(&d)).count();
        let share_valid = valid.len() as f64 / (W * H) as f64;
        let share_in_range = in_range as f64 / valid.len() as f64;
        eprintln!(
            "frame {i}: t {:.6} s, valid depth {:.1} %, of which {:.2} % in 0.5-5 m",
            frame.timestamp,
            share_valid * 100.0,
            share_in_range * 100.0
        );
        assert!(
            share_valid > 0.5,
            "frame {i}: only {:.1} % of pixels have depth",
            share_valid * 100.0
        );
        assert!(
            share_in_range > 0.95,
            "frame {i}: only {:.2} % of depth in 0.5-5 m",
            share_in_range * 100.0
        );

        let mean_colour =
            frame.colour.iter().map(|&c| c as f64).sum::<f64>() / frame.colour.len() as f64;
        assert!(
            mean_colour > 10.0 && mean_colour < 245.0,
            "frame {i}: colour mean {mean_colour}"
        );
    }

    // The reference's example pixel: stored (320, 240) = 2869 mm, un-mirrored at x = 319.
    assert_eq!(reference[0].1[240 * W + 320], 2869);
    assert_eq!(
        (frames[0].depth[240 * W + 319] * 1000.0).round() as i64,
        2869
    );
    assert!((frames[0].timestamp - 0.011680).abs() < 1e-9);
    assert!((frames[11].timestamp - 0.378742).abs() < 1e-9);
}

#[test]
fn recording_kinect_window_gives_the_same_depth_as_a_tum_folder() {
    let _lock = openni_lock();
    let tmp = common::temp_dir("record");
    let out = tmp.path().join("tum");
    let mut source = OniSource::open_file(&oni_path(), None).expect("open kinect_window.oni");
    let written = record(&mut source, &out, None).expect("record");
    assert_eq!(written, 12);

    let list = |name: &str| -> Vec<(String, String)> {
        let path = out.join(name);
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        assert!(
            text.starts_with("# "),
            "{name} starts with TUM's header comments"
        );
        text.lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| {
                let mut f = l.split_whitespace();
                let (ts, file) = (f.next().unwrap().to_string(), f.next().unwrap().to_string());
                assert!(f.next().is_none(), "{name}: '{l}' has more than 2 fields");
                (ts, file)
            })
            .collect()
    };
    let depth_list = list("depth.txt");
    let rgb_list = list("rgb.txt");
    assert_eq!(depth_list.len(), 12);
    assert_eq!(rgb_list.len(), 12);

    let reference = reference_depth();
    let fresh = read_all(&mut OniSource::open_file(&oni_path(), None).unwrap());
    for (i, ((d, r), (ref_ts, stored))) in
        depth_list.iter().zip(&rgb_list).zip(&reference).enumerate()
    {
        // Each image under its own timestamp, 6 decimals: the depth's as stored, the colour's
        // on the depth's clock as the source gives it.
        for (stamp, t) in [
            (&d.0, *ref_ts as f64 * 1e-6),
            (&r.0, fresh[i].colour_timestamp),
        ] {
            assert_eq!(*stamp, format!("{t:.6}"), "frame {i}");
            assert_eq!(stamp.split('.').nth(1).map(str::len), Some(6), "{stamp}");
        }
        assert_ne!(
            d.0, r.0,
            "frame {i}: this recording's streams are not synchronised"
        );
        assert_eq!(d.1, format!("depth/{}.png", d.0));
        assert_eq!(r.1, format!("rgb/{}.png", r.0));

        let tum = read_png16(&out.join(&d.1));
        let expected = unmirror_mm(stored);
        let mut worst = 0i64;
        for (&units, &mm) in tum.iter().zip(&expected) {
            // 5000 units per metre: exactly 5 per millimetre.
            worst = worst.max((units as i64 - 5 * mm as i64).abs());
        }
        assert_eq!(
            worst, 0,
            "frame {i}: recorded depth differs from the reference by up to {worst} units"
        );

        let rgb = image::open(out.join(&r.1)).unwrap();
        assert!(
            matches!(rgb, image::DynamicImage::ImageRgb8(_)),
            "{} is RGB8",
            r.1
        );
        assert_eq!(
            rgb.into_rgb8().into_raw(),
            fresh[i].colour,
            "frame {i}: recorded colour"
        );
    }

    let k_text = std::fs::read_to_string(out.join("intrinsics.txt")).unwrap();
    let k: Vec<f64> = k_text
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(k_text.lines().count(), 1);
    assert_eq!(k, vec![525.0, 525.0, 319.5, 239.5]);

    // `--input tum:` on the result replays the same frames: the same count and pairs (TUM's
    // pairing again), the same timestamps to the microsecond, the same depth to the
    // millimetre, and the recording's intrinsics from intrinsics.txt.
    let mut tum =
        arlight::io::tum::TumSource::open(&out, &arlight::config::SourceConfig::default(), None)
            .unwrap();
    assert_eq!(tum.len(), Some(12));
    let k = tum.intrinsics();
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (525.0, 525.0, 319.5, 239.5));
    let mut n = 0;
    while let Some(f) = tum.next_frame().unwrap() {
        let worst = f
            .depth
            .iter()
            .zip(&fresh[n].depth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 0.0005,
            "frame {n}: replayed depth differs by {worst} m"
        );
        assert_eq!(f.colour, fresh[n].colour, "frame {n}: replayed colour");
        for (a, b) in [
            (f.timestamp, fresh[n].timestamp),
            (f.colour_timestamp, fresh[n].colour_timestamp),
        ] {
            assert!(
                (a - b).abs() < 1e-6,
                "frame {n}: replayed timestamp {a} s, not {b} s"
            );
        }
        n += 1;
    }
    assert_eq!(n, 12);

    // A second recording into the same folder is refused; a limited one writes that many.
    assert!(record(
        &mut OniSource::open_file(&oni_path(), None).unwrap(),
        &out,
        None
    )
    .is_err());
    let short = out.with_file_name("short");
    let n = record(
        &mut OniSource::open_file(&oni_path(), None).unwrap(),
        &short,
        Some(3),
    )
    .unwrap();
    assert_eq!(n, 3);
    assert_eq!(std::fs::read_dir(short.join("depth")).unwrap().count(), 3);
}

#[test]
fn live_input_without_a_sensor_is_a_clear_error() {
    let _lock = openni_lock();
    let devices = arlight::openni::list_devices().expect("OpenNI2 initialises and lists devices");
    assert!(
        devices.iter().all(|d| !d.is_dummy()),
        "the DummyDevice is never listed"
    );
    // Recordings opened earlier in this process are not sensors.
    drop(OniSource::open_file(&oni_path(), None).expect("open kinect_window.oni"));
    let devices = arlight::openni::list_devices().expect("list devices");
    assert!(
        devices.iter().all(|d| !d.is_file()),
        "recordings are never listed: {devices:?}"
    );
    match OniSource::open_live(None, None) {
        Ok(mut source) => {
            // A sensor is plugged in: then it must deliver.
            assert!(!devices.is_empty());
            let frame = source
                .next_frame()
                .expect("a live frame")
                .expect("a live frame");
            assert_eq!(frame.depth.len(), (frame.width * frame.height) as usize);
        }
        Err(e) => {
            assert!(
                devices.is_empty(),
                "devices {devices:?} are listed but opening failed: {e}"
            );
            let msg = e.to_string();
            eprintln!("open_live(None): {msg}");
            assert!(
                msg.starts_with(
                    "no OpenNI2 device found: check that the sensor is plugged in (lsusb)"
                ),
                "{msg}"
            );
            assert!(
                msg.contains("libFreenectDriver.so") && !msg.contains('\n'),
                "{msg}"
            );
            assert_eq!(e.exit_code(), 2);
        }
    }
    let file = oni_path().display().to_string();
    let e = OniSource::open_live(Some(&file), None)
        .err()
        .expect("a recording is not a sensor");
    assert!(e.to_string().contains("use --input oni:"), "{e}");
    let e = OniSource::open_live(Some("usb://no/such/sensor"), None)
        .err()
        .expect("a bogus URI fails");
    eprintln!("open_live(bogus): {e}");
    assert!(e.to_string().contains("usb://no/such/sensor"), "{e}");
    assert_eq!(e.exit_code(), 2);
}

#[test]
fn missing_truncated_and_foreign_files_are_errors_naming_the_file() {
    let _lock = openni_lock();
    let tmp = common::temp_dir("broken");
    let dir = tmp.path();

    let missing = dir.join("missing.oni");
    let e = OniSource::open_file(&missing, None)
        .err()
        .expect("a missing file fails");
    eprintln!("missing: {e}");
    assert_eq!(
        e.to_string(),
        format!("{}: no such .oni recording", missing.display())
    );
    assert_eq!(e.exit_code(), 2);

    let bytes = std::fs::read(oni_path()).unwrap();
    let truncated = dir.join("truncated.oni");
    std::fs::write(&truncated, &bytes[..4096]).unwrap();
    let e = OniSource::open_file(&truncated, None)
        .err()
        .expect("a truncated file fails");
    eprintln!("truncated: {e}");
    assert!(
        e.to_string().starts_with(&truncated.display().to_string()),
        "{e}"
    );
    assert!(e.to_string().contains("corrupt or truncated"), "{e}");
    assert_eq!(e.exit_code(), 2);

    let half = dir.join("half.oni");
    std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
    let e = OniSource::open_file(&half, None)
        .err()
        .expect("a half file fails");
    eprintln!("half: {e}");
    assert!(
        e.to_string().starts_with(&half.display().to_string()),
        "{e}"
    );

    let text = dir.join("text.oni");
    std::fs::write(&text, "not a recording\n").unwrap();
    let e = OniSource::open_file(&text, None)
        .err()
        .expect("a text file fails");
    eprintln!("text: {e}");
    assert!(
        e.to_string().starts_with(&text.display().to_string()),
        "{e}"
    );

    let e = OniSource::open_file(dir, None)
        .err()
        .expect("a folder fails");
    assert!(e.to_string().starts_with(&dir.display().to_string()), "{e}");
}

#[test]
fn one_reader_per_recording_at_a_time() {
    let _lock = openni_lock();
    let mut first = OniSource::open_file(&oni_path(), None).expect("open kinect_window.oni");
    let e = OniSource::open_file(&oni_path(), None)
        .err()
        .expect("a second reader of the same path is refused");
    eprintln!("second reader: {e}");
    assert!(e.to_string().contains("already being played"), "{e}");
    assert_eq!(read_all(&mut first).len(), 12);
    // At its end the first reader has closed the recording, so it can be opened again.
    let mut again = OniSource::open_file(&oni_path(), None).expect("reopen after the end");
    assert_eq!(read_all(&mut again).len(), 12);
}

#[test]
fn user_intrinsics_win() {
    let _lock = openni_lock();
    let k = Intrinsics {
        fx: 500.0,
        fy: 501.0,
        cx: 320.0,
        cy: 240.0,
    };
    let source = OniSource::open_file(&oni_path(), Some(k)).expect("open kinect_window.oni");
    assert_eq!(source.intrinsics(), k);
}
