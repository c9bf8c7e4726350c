//! Shared test helpers: a validated Vulkan context on lavapipe, buffers up and down, the shared
//! data folder, temporary folders that remove themselves, and (in `scene`) a ray-cast scene.
#![allow(dead_code)]

pub mod golden;
pub mod scene;

use std::path::PathBuf;
use std::sync::Arc;

use arlight::gpu::{Buffer, Context, ContextOptions, Memory, TexelFormat};

/// The read-only test data (`../shared/data`); panics with a message when it is missing.
pub fn data_dir() -> PathBuf {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data"));
    assert!(
        dir.is_dir(),
        "test data folder {} is missing: the tests need ../shared/data beside the repo",
        dir.display()
    );
    dir
}

/// A context with the validation layer and synchronization validation on.
pub fn context() -> Arc<Context> {
    Context::new(&ContextOptions {
        validation: true,
        device_filter: std::env::var("ARLIGHT_DEVICE").ok(),
    })
    .expect("a Vulkan device with the validation layer (VK_DRIVER_FILES should select lavapipe)")
}

/// Fails the test when the validation layer reported any WARNING or ERROR.
pub fn assert_no_validation_messages(ctx: &Context) {
    let m = ctx.validation_messages();
    assert!(
        m.is_empty(),
        "{} validation messages; the first: {}",
        m.len(),
        m[0]
    );
}

/// A new empty folder under the system's temporary folder, removed (with what the test wrote
/// in it) when the returned guard is dropped, also when the test fails. Keep the guard alive
/// while the folder is used: `let tmp = temp_dir("x"); let dir = tmp.path();`.
pub fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("arlight-test-{name}-"))
        .tempdir()
        .expect("a temporary folder")
}

/// Runs the arlight binary with validation on; returns (exit code, stdout, stderr).
pub fn arlight(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_arlight"))
        .args(args)
        .env("ARLIGHT_VALIDATION", "1")
        .output()
        .expect("run arlight");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Reads a JSON file the run wrote.
/// The whole stderr of an exited child spawned with `Stdio::piped()` stderr.
pub fn child_stderr(child: &mut std::process::Child) -> String {
    use std::io::Read;
    let mut err = String::new();
    child
        .stderr
        .take()
        .expect("stderr piped")
        .read_to_string(&mut err)
        .unwrap();
    err
}

pub fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// A host buffer holding `data` and a device buffer (with its texel view) of the same length.
pub fn upload<T: bytemuck::Pod + TexelFormat>(
    ctx: &Arc<Context>,
    data: &[T],
) -> (Buffer<T>, Buffer<T>) {
    let up = Buffer::from_slice(ctx, "test.upload", data).unwrap();
    let dev = Buffer::new(ctx, "test.device", data.len(), Memory::Device)
        .unwrap()
        .with_texels()
        .unwrap();
    (up, dev)
}

/// The contents of a device buffer, through a readback copy.
pub fn read_back<T: bytemuck::Pod>(ctx: &Arc<Context>, src: &Buffer<T>) -> Vec<T> {
    let rb = Buffer::<T>::new(ctx, "test.read", src.len(), Memory::Readback).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(src, &rb);
        Ok(())
    })
    .unwrap();
    rb.read().unwrap().to_vec()
}

/// The largest |a - b| over two slices.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Packs RGB8 as the source stage does (RGBA8, r in the low byte).
pub fn pack_rgb(rgb: &[u8]) -> Vec<u32> {
    rgb.chunks_exact(3)
        .map(|c| c[0] as u32 | (c[1] as u32) << 8 | (c[2] as u32) << 16 | 0xff00_0000)
        .collect()
}

/// Runs `arlight run` on `args` and checks: exit 2, one line on stderr containing `needle`.
pub fn expect_bad(args: &[&str], needle: &str) {
    let out_tmp = temp_dir("out");
    let out = out_tmp.path();
    let mut all = vec!["run", "--headless", "--out", out.to_str().unwrap()];
    all.extend_from_slice(args);
    expect_bad_command(&all, needle);
}

/// Runs `arlight` on `args` (any command) and checks as [`expect_bad`] does.
pub fn expect_bad_command(args: &[&str], needle: &str) {
    let (code, _, err) = arlight(args);
    assert_eq!(code, 2, "{args:?}: exit code {code}, stderr: {err}");
    // One error line (log warnings before it, such as a default intrinsics notice, are not
    // errors and may precede it).
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("arlight:")).collect();
    assert_eq!(
        lines.len(),
        1,
        "{args:?}: expected one error line, got: {err}"
    );
    assert!(
        err.lines()
            .all(|l| l.starts_with("arlight:") || l.contains(" WARN ")),
        "{args:?}: {err}"
    );
    assert!(
        lines[0].contains(needle),
        "{args:?}: '{}' does not name '{needle}'",
        lines[0]
    );
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

/// Runs the synthetic room's frames (`syn`: size, length) on their ground-truth poses through
/// the `source`, `envbox` and `lights` stages on the GPU, one submit per frame; `each` sees
/// every frame after its submit, with its pose (for the CPU references that follow along).
pub fn observe_room(
    ctx: &Arc<Context>,
    syn: &arlight::config::SyntheticConfig,
    envbox: &arlight::stages::envbox::Envbox,
    lights: &arlight::stages::lights::Lights,
    mut each: impl FnMut(&arlight::capture::Capture, &glam::DMat4),
) {
    use arlight::io::FrameSource;
    let (w, h) = (syn.width, syn.height);
    let mut frames = arlight::io::synthetic::SyntheticSource::new(ctx, syn, None).unwrap();
    let mut source = arlight::stages::source::Source::new(ctx, w, h).unwrap();
    while let Some(f) = frames.next_frame().unwrap() {
        let pose = f.ground_truth.unwrap();
        source.upload(&f).unwrap();
        ctx.submit(None, |rec| {
            source.record(rec, &f.intrinsics, f.colour_distortion.as_ref());
            let k = &f.intrinsics;
            envbox.record(rec, &source.depth, &source.colour, None, &pose, k, (w, h));
            lights.record(rec, envbox);
            Ok(())
        })
        .unwrap();
        each(&f, &pose);
    }
}

/// A small deterministic generator (a 64-bit LCG, no dependency).
pub struct Lcg(pub u64);

impl Lcg {
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [-1, 1).
    pub fn signed(&mut self) -> f64 {
        self.unit() * 2.0 - 1.0
    }
}
