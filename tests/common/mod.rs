//! Shared test helpers: a validated Vulkan context on lavapipe, the shared data folder, and
//! unique temporary folders.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use arlight::gpu::{Context, ContextOptions};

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

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A new empty folder under the system's temporary folder.
pub fn temp_dir(name: &str) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::SeqCst);
    let dir = std::env::temp_dir().join(format!("arlight-test-{}-{name}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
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
pub fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}
