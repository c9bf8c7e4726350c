//! Golden images: an RGB8 image against `tests/golden/<name>.png` by NVIDIA's FLIP (the
//! `nv-flip` crate, as wgpu's tests do). `ARLIGHT_BLESS=1` rewrites the golden image instead; a
//! failure writes `<name>-actual.png` and `<name>-difference.png` (FLIP's error map, magma)
//! under `target/golden/`.

use std::path::{Path, PathBuf};

/// FLIP's mean error over the image may be at most this.
pub const MAX_MEAN: f32 = 0.01;
/// FLIP's 99th percentile may be at most this.
pub const MAX_P99: f32 = 0.1;

fn golden_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden"))
}

fn save(path: &Path, rgb: &[u8], w: u32, h: u32) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    image::save_buffer(path, rgb, w, h, image::ExtendedColorType::Rgb8).unwrap();
}

/// Checks `rgb` (`w` x `h`, RGB8) against the golden image `name`, or rewrites it when
/// `ARLIGHT_BLESS=1`. Returns FLIP's (mean, 99th percentile).
pub fn check(name: &str, rgb: &[u8], w: u32, h: u32) -> (f32, f32) {
    let path = golden_dir().join(format!("{name}.png"));
    if std::env::var("ARLIGHT_BLESS").is_ok_and(|v| v == "1") {
        save(&path, rgb, w, h);
        eprintln!("blessed {}", path.display());
        return (0.0, 0.0);
    }
    let golden = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "golden image {}: {e} (ARLIGHT_BLESS=1 writes it)",
                path.display()
            )
        })
        .to_rgb8();
    assert_eq!(
        (golden.width(), golden.height()),
        (w, h),
        "golden image {} has another size",
        path.display()
    );
    let reference = nv_flip::FlipImageRgb8::with_data(w, h, golden.as_raw());
    let test = nv_flip::FlipImageRgb8::with_data(w, h, rgb);
    let error = nv_flip::flip(reference, test, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&error);
    let (mean, p99) = (pool.mean(), pool.get_percentile(0.99, false));
    if mean > MAX_MEAN || p99 > MAX_P99 {
        let out = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/target/golden"));
        save(&out.join(format!("{name}-actual.png")), rgb, w, h);
        let diff = error.apply_color_lut(&nv_flip::magma_lut());
        save(
            &out.join(format!("{name}-difference.png")),
            &diff.to_vec(),
            w,
            h,
        );
        panic!(
            "{name}: FLIP mean {mean:.4} (at most {MAX_MEAN}), 99th percentile {p99:.4} (at most {MAX_P99}); see {}",
            out.display()
        );
    }
    (mean, p99)
}
