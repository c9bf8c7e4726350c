//! The TUM reader on tum_fr1_xyz_37: pairing, depth values, intrinsics, ground truth.

mod common;

use arlight::config::SourceConfig;
use arlight::io::tum::TumSource;
use arlight::io::FrameSource;

fn open() -> TumSource {
    TumSource::open(
        &common::data_dir().join("tum_fr1_xyz_37"),
        &SourceConfig::default(),
        None,
    )
    .unwrap()
}

#[test]
fn pairs_as_associate_py() {
    let s = open();
    let p = s.pairing();
    // 42 depth + 42 rgb frames pair into 37 (the data's README, from TUM's associate.py).
    assert_eq!(
        (
            p.depth,
            p.colour,
            p.paired,
            p.unpaired_depth,
            p.unpaired_colour
        ),
        (42, 42, 37, 5, 5)
    );
    assert_eq!(s.len(), Some(37));
    assert_eq!(s.size(), (640, 480));
    let k = s.intrinsics();
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy),
        (517.3, 516.5, 318.6, 255.3),
        "the freiburg1 preset"
    );
}

#[test]
fn depth_values_and_ground_truth() {
    let mut s = open();
    let f = s.next_frame().unwrap().unwrap();
    assert_eq!(f.index, 0);
    assert!((f.timestamp - 1305031102.160407).abs() < 1e-6);
    // Raw 16-bit values of depth/1305031102.160407.png (read with PIL), at 5000 per metre.
    for (x, y, raw) in [
        (320usize, 240usize, 5287u16),
        (100, 100, 13521),
        (500, 400, 5192),
        (0, 0, 0),
    ] {
        let d = f.depth[y * 640 + x];
        assert!(
            (d - raw as f32 / 5000.0).abs() < 1e-6,
            "depth at ({x},{y}) = {d}, expected {raw}/5000"
        );
    }
    // rgb/1305031102.175304.png at (320, 240) is (25, 16, 16).
    let i = (240 * 640 + 320) * 3;
    assert_eq!(&f.colour[i..i + 3], &[25, 16, 16]);
    // Ground truth between the samples at .1558 and .1658 (groundtruth.txt lines 353-354),
    // interpolated by hand: u = 0.4607.
    let gt = f.ground_truth.expect("frame 0 lies inside groundtruth.txt");
    let t = gt.w_axis;
    let u = (0.160407 - 0.1558) / 0.01;
    let expect = [
        1.3452 + (1.3434 - 1.3452) * u,
        0.6273 + (0.6271 - 0.6273) * u,
        1.6627 + (1.6606 - 1.6627) * u,
    ];
    for k in 0..3 {
        assert!(
            (t[k] - expect[k]).abs() < 1e-6,
            "gt translation {k}: {} vs {}",
            t[k],
            expect[k]
        );
    }
    let mut n = 1;
    let mut last = f.timestamp;
    while let Some(f) = s.next_frame().unwrap() {
        assert!(f.timestamp > last, "frames come in timestamp order");
        last = f.timestamp;
        n += 1;
    }
    assert_eq!(n, 37);
}

#[test]
fn intrinsics_file_and_override_win() {
    let src = common::data_dir().join("tum_fr1_xyz_37");
    let dir_tmp = common::temp_dir("tum-intrinsics");
    let dir = dir_tmp.path();
    for f in ["rgb.txt", "depth.txt"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    std::os::unix::fs::symlink(src.join("rgb"), dir.join("rgb")).unwrap();
    std::os::unix::fs::symlink(src.join("depth"), dir.join("depth")).unwrap();
    // No preset in the name, no intrinsics.txt: the Kinect v1 default.
    let s = TumSource::open(dir, &SourceConfig::default(), None).unwrap();
    assert_eq!(s.intrinsics(), arlight::camera::Intrinsics::KINECT_V1);
    std::fs::write(dir.join("intrinsics.txt"), "500 501 320 240\n").unwrap();
    let s = TumSource::open(dir, &SourceConfig::default(), None).unwrap();
    assert_eq!((s.intrinsics().fx, s.intrinsics().fy), (500.0, 501.0));
    let given = arlight::camera::Intrinsics {
        fx: 1.0,
        fy: 2.0,
        cx: 3.0,
        cy: 4.0,
    };
    let s = TumSource::open(dir, &SourceConfig::default(), Some(given)).unwrap();
    assert_eq!(s.intrinsics(), given);
}

/// The colour lens distortion of the first frame of `dir` opened with `intrinsics`.
fn lens_of(
    dir: &std::path::Path,
    intrinsics: Option<arlight::camera::Intrinsics>,
) -> Option<arlight::camera::Distortion> {
    let mut s = TumSource::open(dir, &SourceConfig::default(), intrinsics).unwrap();
    let lens = s.colour_distortion();
    assert_eq!(s.next_frame().unwrap().unwrap().colour_distortion, lens);
    lens
}

#[test]
fn colour_lens_comes_with_its_preset() {
    // freiburg1's colour camera has TUM's calibrated lens distortion; freiburg3's images are
    // already undistorted; given intrinsics carry none; the config's coefficients win over
    // the source's, and zeros mean none.
    let data = common::data_dir();
    let fr1 = data.join("tum_fr1_xyz_37");
    let lens = lens_of(&fr1, None).expect("freiburg1 has a colour lens distortion");
    assert_eq!(
        [lens.k1, lens.k2, lens.p1, lens.p2, lens.k3],
        [0.2624, -0.9531, -0.0054, 0.0026, 1.1633]
    );
    assert_eq!(lens_of(&data.join("tum_fr3_teddy_48"), None), None);
    assert_eq!(
        lens_of(&fr1, Some(arlight::camera::Intrinsics::KINECT_V1)),
        None
    );
    let given = |c: Vec<f64>| SourceConfig {
        colour_distortion: c,
        ..SourceConfig::default()
    };
    assert_eq!(given(vec![]).colour_lens(Some(lens)).0, Some(lens));
    assert_eq!(given(vec![0.0; 5]).colour_lens(Some(lens)).0, None);
    let own = given(vec![0.1, 0.0, 0.0, 0.0, 0.0]).colour_lens(None).0;
    assert_eq!(own.map(|d| d.k1), Some(0.1));
}

#[test]
fn lens_distortion_is_opencvs() {
    // Reference values from OpenCV 5.1's cv2.projectPoints with freiburg1's coefficients, an
    // identity camera and pose (normalised points in, distorted normalised points out).
    let lens =
        arlight::camera::Distortion::from_coefficients([0.2624, -0.9531, -0.0054, 0.0026, 1.1633])
            .unwrap();
    for ((x, y), (u, v)) in [
        ((0.3, -0.2), (0.30762211, -0.20555808)),
        ((-0.5, 0.35), (-0.50865278, 0.3547234)),
    ] {
        let (du, dv) = lens.distort(x, y);
        assert!(
            (du - u).abs() < 1e-7 && (dv - v).abs() < 1e-7,
            "({x}, {y}) -> ({du}, {dv})"
        );
    }
}

#[test]
fn associate_is_greedy_on_the_smallest_dt() {
    // The one association (TUM folders, .oni recordings and `arlight eval` call it).
    use arlight::io::pairing::associate;
    // b[0] is nearest to both a[0] and a[1]; the closer a[1] gets it, a[0] takes b[1].
    let a = [0.000, 0.010];
    let b = [0.011, -0.012];
    assert_eq!(associate(&a, &b, 0.02), vec![(0, 1), (1, 0)]);
    // Nothing within 20 ms: nothing pairs; 20 ms exactly is too far.
    assert!(associate(&[0.0], &[0.021], 0.02).is_empty());
    assert!(associate(&[0.5], &[0.25], 0.25).is_empty());
    // Depth 11.7 ms after colour, as in kinect_window.oni: one to one, in order.
    let d: Vec<f64> = (0..12).map(|i| 0.01168 + i as f64 * 0.033369).collect();
    let c: Vec<f64> = (0..12).map(|i| i as f64 * 0.033338).collect();
    assert_eq!(
        associate(&d, &c, 0.02),
        (0..12).map(|i| (i, i)).collect::<Vec<_>>()
    );
    // Two near one: the nearer wins, the other stays unpaired.
    assert_eq!(associate(&[1.0, 1.015], &[1.012], 0.02), vec![(1, 0)]);
    // Equal differences go to the earlier timestamp of `a`, whatever the order of the list.
    assert_eq!(associate(&[2.0, 1.0], &[1.5], 0.6), vec![(1, 0)]);
    // Pairs come sorted by a's timestamp.
    assert_eq!(
        associate(&[3.0, 1.0, 2.0], &[1.001, 2.002, 3.003], 0.02),
        vec![(1, 0), (2, 1), (0, 2)]
    );
}

/// Frames with given (depth, colour) timestamps: 4x4, flat depth 1 m, grey colour.
struct Stamped {
    stamps: Vec<(f64, f64)>,
    next: usize,
}

impl FrameSource for Stamped {
    fn describe(&self) -> String {
        "stamped".into()
    }
    fn size(&self) -> (u32, u32) {
        (4, 4)
    }
    fn intrinsics(&self) -> arlight::camera::Intrinsics {
        arlight::camera::Intrinsics::KINECT_V1
    }
    fn len(&self) -> Option<usize> {
        Some(self.stamps.len())
    }
    fn pairing(&self) -> arlight::io::PairingStats {
        arlight::io::PairingStats::default()
    }
    fn next_frame(&mut self) -> arlight::Result<Option<arlight::capture::Capture>> {
        let Some(&(timestamp, colour_timestamp)) = self.stamps.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        Ok(Some(arlight::capture::Capture {
            index: self.next - 1,
            timestamp,
            colour_timestamp,
            width: 4,
            height: 4,
            depth: vec![1.0; 16],
            colour: vec![128; 48],
            intrinsics: self.intrinsics(),
            colour_distortion: None,
            ground_truth: None,
        }))
    }
}

#[test]
fn a_recording_keeps_crossing_pairs_and_refuses_a_repeated_colour_stamp() {
    use arlight::io::record::record;
    // Greedy one-to-one pairing of depth {1.000, 1.010} and colour {0.994, 1.004} takes
    // 1.000-1.004 first (4 ms), then 1.010-0.994 (16 ms): the colour stamps go backwards in
    // depth order. The written folder must pair again the same, each image under its own stamp.
    let pairs = vec![(1.000, 1.004), (1.010, 0.994)];
    let tmp = common::temp_dir("crossing");
    let dir = tmp.path().join("rec");
    let mut source = Stamped {
        stamps: pairs.clone(),
        next: 0,
    };
    assert_eq!(record(&mut source, &dir, None).unwrap(), 2);
    let mut replay = TumSource::open(&dir, &SourceConfig::default(), None).unwrap();
    for &(d, c) in &pairs {
        let f = replay.next_frame().unwrap().expect("a replayed frame");
        assert!((f.timestamp - d).abs() < 1e-9 && (f.colour_timestamp - c).abs() < 1e-9);
    }
    assert!(replay.next_frame().unwrap().is_none());

    // Two frames with one colour stamp would write one image over the other.
    let tmp = common::temp_dir("repeated-colour");
    let dir = tmp.path().join("rec");
    let mut source = Stamped {
        stamps: vec![(1.000, 1.004), (1.033, 1.004)],
        next: 0,
    };
    let err = record(&mut source, &dir, None).unwrap_err().to_string();
    assert!(err.contains("colour timestamp 1.004000"), "{err}");
}
