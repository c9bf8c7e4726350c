//! The presenter under an Xvfb that each test starts (`Xvfb -displayfd`, no xauth): the window
//! shows the image it was given (captured with `xwd -name arlight`, parsed here), lingers
//! until SIGINT (exit 0, report.json complete), recreates its swapchain when resized from
//! outside, is not presented to while minimised (processing goes on), ends the run when
//! closed; and `--present` without a display is bad input. On Wayland (a headless weston),
//! frames are presented as the compositor takes them, and a surface it never shows does not
//! stop the run.
//!
//! The run's frames are a small TUM folder written here, so that the image shown (the
//! capture's colour, until the views stage lands) is known without the code under test.

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use x11rb::connection::Connection;
use x11rb::protocol::xproto::{
    AtomEnum, ClientMessageEvent, ConfigureWindowAux, ConnectionExt, CreateWindowAux, EventMask,
    PropMode, WindowClass,
};
use x11rb::wrapper::ConnectionExt as _;

const W: u32 = 160;
const H: u32 = 120;
const FRAMES: usize = 3;

/// An Xvfb server on a free display, stopped when dropped.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        // -displayfd 1: Xvfb picks a free display and writes its number on stdout.
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1600x1200x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb (apt-get install xvfb; ci/install-deps installs it)");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .expect("Xvfb's display number");
        let n: u32 = line
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("Xvfb wrote '{line}', expected a display number"));
        Xvfb {
            child,
            display: format!(":{n}"),
        }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A headless weston (Wayland) with `shell`, on a socket in a runtime folder of its own,
/// stopped when dropped.
struct Weston {
    child: Child,
    runtime: tempfile::TempDir,
}

impl Weston {
    fn start(shell: &str) -> Weston {
        let runtime = common::temp_dir("weston");
        let dir = runtime.path();
        std::fs::set_permissions(dir, std::os::unix::fs::PermissionsExt::from_mode(0o700)).unwrap();
        let child = Command::new("weston")
            .args([
                "--backend=headless-backend.so",
                "--socket=arlight-test",
                "--width=1024",
                "--height=768",
                &format!("--shell={shell}"),
            ])
            .env("XDG_RUNTIME_DIR", dir)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("weston (apt-get install weston; ci/install-deps installs it)");
        let start = Instant::now();
        while !dir.join("arlight-test.lock").exists() || !dir.join("arlight-test").exists() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "weston made no socket"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        Weston { child, runtime }
    }
}

impl Drop for Weston {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Frame i's colour: a pattern that differs per pixel, channel and frame.
fn colour(i: usize) -> image::RgbImage {
    image::RgbImage::from_fn(W, H, |x, y| {
        image::Rgb([
            (x * 255 / (W - 1)) as u8,
            (y * 255 / (H - 1)) as u8,
            ((x + 2 * y) as usize * 3 + 70 * i) as u8,
        ])
    })
}

/// A TUM folder of `n` frames, `gap` seconds apart: a tilted plane 1.2-1.6 m away.
fn write_tum(dir: &Path, n: usize, gap: f64) {
    std::fs::create_dir_all(dir.join("rgb")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    let mut rgb = String::new();
    let mut depth = String::new();
    for i in 0..n {
        let t = 1000.0 + gap * i as f64;
        colour(i).save(dir.join(format!("rgb/{i}.png"))).unwrap();
        let d = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(W, H, |x, _| {
            image::Luma([(5000.0 * (1.2 + 0.4 * x as f64 / W as f64)) as u16])
        });
        d.save(dir.join(format!("depth/{i}.png"))).unwrap();
        rgb.push_str(&format!("{t:.6} rgb/{i}.png\n"));
        depth.push_str(&format!("{t:.6} depth/{i}.png\n"));
    }
    std::fs::write(dir.join("rgb.txt"), rgb).unwrap();
    std::fs::write(dir.join("depth.txt"), depth).unwrap();
}

/// Starts `arlight run --present` on the TUM folder with `display`, lingering until a
/// signal; stderr goes to a file.
fn spawn_run(display: &str, input: &Path, out: &Path, extra: &[&str]) -> Child {
    let mut args: Vec<String> = [
        "run",
        "--present",
        "--input",
        &format!("tum:{}", input.display()),
        "--intrinsics",
        "200,200,79.5,59.5",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "present.linger=inf",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    let err = std::fs::File::create(out.with_extension("stderr")).unwrap();
    Command::new(env!("CARGO_BIN_EXE_arlight"))
        .args(&args)
        .env("DISPLAY", display)
        .env_remove("WAYLAND_DISPLAY")
        .env("ARLIGHT_VALIDATION", "1")
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .expect("run arlight")
}

fn stderr_of(out: &Path) -> String {
    std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default()
}

/// Waits until report.json says `status` (the run lingers then), failing after `limit`.
fn wait_for_status(child: &mut Child, out: &Path, status: &str, limit: Duration) {
    let start = Instant::now();
    loop {
        let report = out.join("report.json");
        if let Ok(text) = std::fs::read_to_string(&report) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
                if v["status"] == status {
                    return;
                }
            }
        }
        if let Some(code) = child.try_wait().unwrap() {
            panic!(
                "arlight exited ({code}) before report.json said {status}: {}",
                stderr_of(out)
            );
        }
        assert!(
            start.elapsed() < limit,
            "report.json did not say {status} within {limit:?}: {}",
            stderr_of(out)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Waits for the child's exit (at most `limit`), killing it past that.
fn wait_exit(child: &mut Child, limit: Duration) -> i32 {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s.code().unwrap_or(-1);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("arlight did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{name}");
}

/// An XWD capture as RGB8: (width, height, pixels).
struct Capture {
    width: u32,
    height: u32,
    rgb: Vec<[u8; 3]>,
}

/// Parses an XWD file (X11 window dump, version 7, ZPixmap, TrueColor of 24 or 32 bits per
/// pixel): a big-endian header of 25 words and the window name, colour map entries of 12
/// bytes, then the rows (`bytes_per_line` each) in the header's byte order.
fn parse_xwd(data: &[u8]) -> Capture {
    let word = |i: usize| u32::from_be_bytes(data[4 * i..4 * i + 4].try_into().unwrap());
    assert!(data.len() >= 100, "an XWD file of {} bytes", data.len());
    let header_size = word(0) as usize;
    assert_eq!(word(1), 7, "XWD version");
    assert_eq!(word(2), 2, "XWD pixmap format (2: ZPixmap)");
    let (width, height) = (word(4), word(5));
    let byte_order = word(7);
    let bits_per_pixel = word(11);
    let bytes_per_line = word(12) as usize;
    let masks = [word(14), word(15), word(16)];
    let ncolors = word(19) as usize;
    assert!(
        bits_per_pixel == 32 || bits_per_pixel == 24,
        "{bits_per_pixel} bits per pixel"
    );
    let start = header_size + 12 * ncolors;
    let bpp = bits_per_pixel as usize / 8;
    assert!(
        data.len() >= start + bytes_per_line * height as usize,
        "a truncated XWD file"
    );
    let mut rgb = Vec::with_capacity((width * height) as usize);
    for y in 0..height as usize {
        for x in 0..width as usize {
            let at = start + y * bytes_per_line + x * bpp;
            let bytes = &data[at..at + bpp];
            let mut v = 0u32;
            for (k, &b) in bytes.iter().enumerate() {
                v |= if byte_order == 0 {
                    (b as u32) << (8 * k)
                } else {
                    (b as u32) << (8 * (bpp - 1 - k))
                };
            }
            let channel = |m: u32| ((v & m) >> m.trailing_zeros()) as u8;
            rgb.push([channel(masks[0]), channel(masks[1]), channel(masks[2])]);
        }
    }
    Capture { width, height, rgb }
}

fn xwd(display: &str) -> Option<Capture> {
    let out = Command::new("xwd")
        .args(["-name", "arlight", "-silent", "-display", display])
        .output()
        .expect("xwd (apt-get install x11-apps; ci/install-deps installs it)");
    (out.status.success() && out.stdout.len() > 100).then(|| parse_xwd(&out.stdout))
}

/// The largest channel difference between the capture and `expected(x, y)` (None: the sizes
/// differ).
fn max_diff(c: &Capture, w: u32, h: u32, expected: impl Fn(u32, u32) -> [u8; 3]) -> Option<u8> {
    if (c.width, c.height) != (w, h) {
        return None;
    }
    let mut worst = 0u8;
    for y in 0..h {
        for x in 0..w {
            let got = c.rgb[(y * w + x) as usize];
            let want = expected(x, y);
            for k in 0..3 {
                worst = worst.max(got[k].abs_diff(want[k]));
            }
        }
    }
    Some(worst)
}

/// Captures the window until it is `w` x `h` and within 1 LSB of `expected` (at most 20 s);
/// returns the last difference seen.
fn wait_for_window(
    display: &str,
    w: u32,
    h: u32,
    expected: impl Fn(u32, u32) -> [u8; 3],
) -> (Option<u8>, Option<(u32, u32)>) {
    let start = Instant::now();
    let mut last = (None, None);
    while start.elapsed() < Duration::from_secs(20) {
        if let Some(c) = xwd(display) {
            let d = max_diff(&c, w, h, &expected);
            last = (d, Some((c.width, c.height)));
            if d.is_some_and(|d| d <= 1) {
                return last;
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    last
}

/// The X11 window named `arlight`, through a connection of our own.
/// Asks window `win` to close (WM_DELETE_WINDOW, as a window manager sends it).
fn close_window(conn: &impl Connection, win: u32) {
    let atom = |name: &[u8]| conn.intern_atom(false, name).unwrap().reply().unwrap().atom;
    let (protocols, delete) = (atom(b"WM_PROTOCOLS"), atom(b"WM_DELETE_WINDOW"));
    let event = ClientMessageEvent::new(32, win, protocols, [delete, 0, 0, 0, 0]);
    conn.send_event(false, win, EventMask::NO_EVENT, event)
        .unwrap();
    conn.flush().unwrap();
}

fn find_window(conn: &impl Connection, root: u32) -> u32 {
    let start = Instant::now();
    loop {
        let tree = conn.query_tree(root).unwrap().reply().unwrap();
        for w in tree.children {
            let name = conn
                .get_property(false, w, AtomEnum::WM_NAME, AtomEnum::STRING, 0, 64)
                .unwrap()
                .reply()
                .unwrap();
            if name.value == b"arlight" {
                return w;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "no window named arlight"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn assert_no_validation(err: &str) {
    assert!(
        !err.contains("validation"),
        "validation messages on stderr: {err}"
    );
}

/// One presenting run at a time: each test starts its own Xvfb and a run, and six of them side
/// by side on 2 cores starved one (seen in a CI run, and once in 8 runs of this file under 4
/// busy loops: its window never showed a frame within 60 s; one at a time, 4 runs under 6
/// busy loops all passed). The cause in the presenter is not found.
static ONE_DISPLAY: Mutex<()> = Mutex::new(());

fn one_display() -> std::sync::MutexGuard<'static, ()> {
    ONE_DISPLAY.lock().unwrap_or_else(|e| e.into_inner())
}

#[test]
fn the_window_shows_the_last_frame_until_sigint_ends_the_linger_with_exit_0() {
    let _one = one_display();
    let x = Xvfb::start();
    let tmp = common::temp_dir("present-show");
    let input = tmp.path().join("tum");
    write_tum(&input, FRAMES, 0.1);
    let out = tmp.path().join("out");
    let mut child = spawn_run(&x.display, &input, &out, &[]);
    wait_for_status(&mut child, &out, "complete", Duration::from_secs(240));
    // What is shown is the views' layout: 2 views side by side by default.
    let last = shown(&out, FRAMES - 1).expect("the last stereo PNG");
    assert_eq!(last.dimensions(), (2 * W, H));
    let (diff, size) = wait_for_window(&x.display, 2 * W, H, |x, y| last.get_pixel(x, y).0);
    assert_eq!(
        diff.map(|d| d <= 1),
        Some(true),
        "the window ({size:?}) is not the last stereo PNG ({}x{H}) within 1 LSB (largest difference {diff:?})",
        2 * W
    );
    // SIGINT during the linger: the outputs are complete, so exit 0.
    signal(&child, "INT");
    let code = wait_exit(&mut child, Duration::from_secs(30));
    let err = stderr_of(&out);
    assert_eq!(code, 0, "exit code after SIGINT in the linger: {err}");
    assert_no_validation(&err);
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "complete");
    let p = &report["present"];
    assert_eq!(p["mode"], "fifo");
    let (frames, dropped) = (
        p["frames"].as_u64().unwrap(),
        p["dropped"].as_u64().unwrap(),
    );
    assert_eq!(frames + dropped, FRAMES as u64, "{p}");
    assert!(frames >= 1, "{p}");
    assert!(p["host_ms"].as_f64().unwrap() > 0.0, "{p}");
}

#[test]
fn a_resized_window_gets_a_new_swapchain_and_the_image_scaled_to_fit() {
    let _one = one_display();
    let x = Xvfb::start();
    let tmp = common::temp_dir("present-resize");
    let input = tmp.path().join("tum");
    write_tum(&input, FRAMES, 0.1);
    let out = tmp.path().join("out");
    // One view: the layout is the composite, W x H.
    let extra = ["--set", "present.pace=asap", "--views", "1"];
    let mut child = spawn_run(&x.display, &input, &out, &extra);
    wait_for_status(&mut child, &out, "complete", Duration::from_secs(240));
    let last = shown(&out, FRAMES - 1).expect("the last stereo PNG");
    let (diff, _) = wait_for_window(&x.display, W, H, |x, y| last.get_pixel(x, y).0);
    assert_eq!(diff, Some(0), "before the resize");
    // Resize from outside (no window manager: the server applies it at once), to twice the
    // size and then 3 x 2 times it: the image is scaled to fit, its aspect kept.
    let (conn, screen) = x11rb::connect(Some(&x.display)).expect("connect to Xvfb");
    let root = conn.setup().roots[screen].root;
    let win = find_window(&conn, root);
    conn.configure_window(win, &ConfigureWindowAux::new().width(2 * W).height(2 * H))
        .unwrap();
    conn.flush().unwrap();
    let (diff, size) = wait_for_window(&x.display, 2 * W, 2 * H, |x, y| {
        last.get_pixel(x / 2, y / 2).0
    });
    assert_eq!(
        diff,
        Some(0),
        "after the resize to {}x{} (window {size:?}): twice the image, nearest",
        2 * W,
        2 * H
    );
    // 3 W x 2 H: the image at 2x (320x240), centred, black bars of W/2 left and right.
    conn.configure_window(win, &ConfigureWindowAux::new().width(3 * W).height(2 * H))
        .unwrap();
    conn.flush().unwrap();
    let (diff, size) = wait_for_window(&x.display, 3 * W, 2 * H, |x, y| {
        let bar = W / 2;
        if x < bar || x >= bar + 2 * W {
            [0, 0, 0]
        } else {
            last.get_pixel((x - bar) / 2, y / 2).0
        }
    });
    assert_eq!(diff, Some(0), "pillar-boxed at 3W x 2H (window {size:?})");
    // Closing the window (WM_DELETE_WINDOW, as a window manager sends it) ends the linger.
    close_window(&conn, win);
    let code = wait_exit(&mut child, Duration::from_secs(30));
    let err = stderr_of(&out);
    assert_eq!(code, 0, "exit code after closing the window: {err}");
    assert_no_validation(&err);
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "complete");
}

/// Frames of the slow runs: 1.9 s apart (paced as recorded), so that the run is still
/// going when the test acts.
const SLOW_FRAMES: usize = 6;

/// The image a run showed for `frame`: its `stereo/` PNG (written before it is shown).
fn shown(out: &Path, frame: usize) -> Option<image::RgbImage> {
    let path = out.join("stereo").join(format!("{frame:06}.png"));
    image::open(path).ok().map(|i| i.to_rgb8())
}

/// The frame of a slow run (one view, `--views 1`: W x H) the window shows, if any.
fn showing(display: &str, out: &Path) -> Option<usize> {
    let c = xwd(display)?;
    (0..SLOW_FRAMES).find(|&i| {
        shown(out, i).is_some_and(|f| max_diff(&c, W, H, |x, y| f.get_pixel(x, y).0) == Some(0))
    })
}

/// Waits until the window shows one of the slow run's frames (at most 60 s); returns it.
fn wait_for_any_frame(display: &str, out: &Path) -> usize {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        if let Some(i) = showing(display, out) {
            return i;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // What the window and the outputs held at the end, for the failure's message.
    let pngs: Vec<bool> = (0..SLOW_FRAMES).map(|i| shown(out, i).is_some()).collect();
    let window = xwd(display).map(|c| (c.width, c.height));
    panic!(
        "the window never showed a frame within 60 s (window now {window:?}, stereo PNGs written {pngs:?}); the run's stderr: {}",
        stderr_of(out)
    );
}

/// A slow run (SLOW_FRAMES frames 1.9 s apart, one view) presenting on an Xvfb of its own,
/// with the test's own connection to that display and the run's window.
struct SlowRun {
    child: Child,
    out: std::path::PathBuf,
    conn: x11rb::rust_connection::RustConnection,
    win: u32,
    x: Xvfb,
    _tmp: tempfile::TempDir,
}

fn slow_run(name: &str) -> SlowRun {
    let x = Xvfb::start();
    let tmp = common::temp_dir(name);
    let input = tmp.path().join("tum");
    write_tum(&input, SLOW_FRAMES, 1.9);
    let out = tmp.path().join("out");
    let child = spawn_run(&x.display, &input, &out, &["--views", "1"]);
    let (conn, screen) = x11rb::connect(Some(&x.display)).expect("connect to Xvfb");
    let root = conn.setup().roots[screen].root;
    let win = find_window(&conn, root);
    SlowRun {
        child,
        out,
        conn,
        win,
        x,
        _tmp: tmp,
    }
}

#[test]
fn closing_the_window_ends_the_run_as_if_the_input_had_ended() {
    let _one = one_display();
    let mut r = slow_run("present-close");
    wait_for_any_frame(&r.x.display, &r.out);
    close_window(&r.conn, r.win);
    let code = wait_exit(&mut r.child, Duration::from_secs(60));
    let err = stderr_of(&r.out);
    assert_eq!(code, 0, "exit code after closing the window: {err}");
    assert_no_validation(&err);
    let report = common::read_json(&r.out.join("report.json"));
    assert_eq!(report["status"], "complete");
    let processed = report["frames"]["processed"].as_u64().unwrap();
    assert!(
        (1..SLOW_FRAMES as u64).contains(&processed),
        "closed mid-run, yet {processed} frames of {SLOW_FRAMES} processed"
    );
    let p = &report["present"];
    let shown = p["frames"].as_u64().unwrap() + p["dropped"].as_u64().unwrap();
    assert_eq!(
        shown, processed,
        "every processed frame presented or dropped: {p}"
    );
    assert!(r.out.join("trajectory.txt").is_file() && r.out.join("lights.json").is_file());
}

#[test]
fn a_window_uncovered_between_frames_shows_the_last_frame_again() {
    let _one = one_display();
    // Frames 1.9 s apart (pacing waits for gaps up to 2 s): the window is covered and
    // uncovered within 0.5 s of a frame's showing, well inside its gap.
    let mut r = slow_run("present-expose");
    // Just after a frame is first seen, so that the next one is over a second away.
    let first = wait_for_any_frame(&r.x.display, &r.out);
    let frame = loop {
        match showing(&r.x.display, &r.out) {
            Some(i) if i > first => break i,
            _ if r.child.try_wait().unwrap().is_some() => {
                panic!("the run ended: {}", stderr_of(&r.out))
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    let at = Instant::now();
    // Another window over it (Xvfb keeps no backing store: what it covers is lost), then gone.
    let cover = r.conn.generate_id().unwrap();
    // Xvfb's one screen.
    let (root, white) = (
        r.conn.setup().roots[0].root,
        r.conn.setup().roots[0].white_pixel,
    );
    let aux = CreateWindowAux::new().background_pixel(white);
    r.conn
        .create_window(
            x11rb::COPY_DEPTH_FROM_PARENT,
            cover,
            root,
            0,
            0,
            2 * W as u16,
            2 * H as u16,
            0,
            WindowClass::INPUT_OUTPUT,
            x11rb::COPY_FROM_PARENT,
            &aux,
        )
        .unwrap();
    r.conn.map_window(cover).unwrap();
    r.conn.flush().unwrap();
    std::thread::sleep(Duration::from_millis(150));
    let covered = showing(&r.x.display, &r.out);
    r.conn.destroy_window(cover).unwrap();
    r.conn.flush().unwrap();
    let mut now = None;
    while now.is_none() && at.elapsed() < Duration::from_millis(1500) {
        std::thread::sleep(Duration::from_millis(20));
        now = showing(&r.x.display, &r.out);
    }
    assert_eq!(covered, None, "the cover did not hide the window {}", r.win);
    assert_eq!(
        now,
        Some(frame),
        "uncovered between frames, the window did not show frame {frame} again"
    );
    signal(&r.child, "INT");
    let code = wait_exit(&mut r.child, Duration::from_secs(60));
    let err = stderr_of(&r.out);
    assert_eq!(code, 130, "exit code after SIGINT mid-run: {err}");
    assert_no_validation(&err);
}

/// `arlight run --present` of 6 frames on weston with `shell` (Wayland only: no DISPLAY);
/// report.json's `present`, once the run has ended (exit 0, no validation message).
fn present_on_wayland(shell: &str) -> serde_json::Value {
    let weston = Weston::start(shell);
    let tmp = common::temp_dir("present-wayland");
    let input = tmp.path().join("tum");
    write_tum(&input, SLOW_FRAMES, 0.1);
    let out = tmp.path().join("out");
    let err = std::fs::File::create(out.with_extension("stderr")).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_arlight"))
        .args([
            "run",
            "--present",
            "--views",
            "1",
            "--intrinsics",
            "200,200,79.5,59.5",
        ])
        .arg("--input")
        .arg(format!("tum:{}", input.display()))
        .arg("--out")
        .arg(&out)
        .env_remove("DISPLAY")
        .env("WAYLAND_DISPLAY", "arlight-test")
        .env("XDG_RUNTIME_DIR", weston.runtime.path())
        .env("ARLIGHT_VALIDATION", "1")
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .expect("run arlight");
    let code = wait_exit(&mut child, Duration::from_secs(120));
    let err = stderr_of(&out);
    assert_eq!(code, 0, "exit code on weston's {shell}: {err}");
    assert_no_validation(&err);
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "complete", "{err}");
    assert_eq!(report["frames"]["processed"], SLOW_FRAMES as u64);
    let p = report["present"].clone();
    let shown = p["frames"].as_u64().unwrap() + p["dropped"].as_u64().unwrap();
    assert_eq!(
        shown, SLOW_FRAMES as u64,
        "every frame presented or dropped: {p}"
    );
    p
}

#[test]
fn on_wayland_frames_are_presented_as_the_compositor_takes_them() {
    let _one = one_display();
    let p = present_on_wayland("desktop-shell.so");
    // The first frame, and later ones once weston has shown the one before (its frame
    // callback): more than one shows that the callbacks come.
    assert!(p["frames"].as_u64().unwrap() >= 2, "{p}");
}

#[test]
fn on_wayland_a_surface_the_compositor_never_shows_does_not_stop_the_run() {
    let _one = one_display();
    // weston's kiosk-shell never showed arlight's window (measured: no frame callback came,
    // and FIFO's vkQueuePresentKHR then waited for one for ever, at the second frame). The
    // run goes on, the frames after the first dropped.
    let p = present_on_wayland("kiosk-shell.so");
    assert!(p["frames"].as_u64().unwrap() >= 1, "{p}");
}

/// The stereo PNGs the run has written so far.
fn written(out: &Path) -> usize {
    (0..SLOW_FRAMES)
        .filter(|&i| shown(out, i).is_some())
        .count()
}

/// Sets (or clears) `_NET_WM_STATE_HIDDEN` on window `win`, as a window manager does when it
/// minimises (iconifies) a window and when it restores it.
fn set_minimised(conn: &impl Connection, win: u32, minimised: bool) {
    let atom = |name: &[u8]| conn.intern_atom(false, name).unwrap().reply().unwrap().atom;
    let (state, hidden) = (atom(b"_NET_WM_STATE"), atom(b"_NET_WM_STATE_HIDDEN"));
    let value: &[u32] = if minimised { &[hidden] } else { &[] };
    conn.change_property32(PropMode::REPLACE, win, state, AtomEnum::ATOM, value)
        .unwrap();
    conn.flush().unwrap();
}

#[test]
fn a_minimised_window_is_not_presented_to_and_processing_goes_on() {
    let _one = one_display();
    let mut r = slow_run("present-minimise");
    wait_for_any_frame(&r.x.display, &r.out);
    set_minimised(&r.conn, r.win, true);
    // Frame k's PNG is written after the minimise; once frame k + 1's is, frame k was offered
    // to the presenter (a frame is shown before the next is processed) while minimised.
    let k = written(&r.out);
    assert!(
        k + 2 < SLOW_FRAMES,
        "the first frame was shown only after {k} of {SLOW_FRAMES} frames"
    );
    let start = Instant::now();
    while written(&r.out) < k + 2 && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        written(&r.out) >= k + 2,
        "processing stopped while minimised"
    );
    set_minimised(&r.conn, r.win, false);
    // Restored: the run's last frame is presented again.
    let last = loop {
        if let Some(f) = shown(&r.out, SLOW_FRAMES - 1) {
            break f;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the run never reached its last frame: {}",
            stderr_of(&r.out)
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let (diff, size) = wait_for_window(&r.x.display, W, H, |x, y| last.get_pixel(x, y).0);
    assert!(
        diff.is_some_and(|d| d <= 1),
        "restored, the window (size {size:?}) differs from the last frame by {diff:?}"
    );
    wait_for_status(&mut r.child, &r.out, "complete", Duration::from_secs(60));
    signal(&r.child, "INT");
    let code = wait_exit(&mut r.child, Duration::from_secs(60));
    let err = stderr_of(&r.out);
    assert_eq!(code, 0, "exit code after SIGINT during the linger: {err}");
    assert_no_validation(&err);
    let report = common::read_json(&r.out.join("report.json"));
    assert_eq!(
        report["frames"]["processed"].as_u64(),
        Some(SLOW_FRAMES as u64)
    );
    let p = &report["present"];
    let (frames, dropped) = (
        p["frames"].as_u64().unwrap(),
        p["dropped"].as_u64().unwrap(),
    );
    assert_eq!(frames + dropped, SLOW_FRAMES as u64, "{p}");
    assert!(
        dropped >= 1,
        "frame {k} was offered while minimised, yet none was dropped: {p}"
    );
    assert!(
        frames >= 2,
        "frames presented before the minimise and after it: {p}"
    );
}

#[test]
fn sigint_while_presenting_frames_is_an_interrupted_run() {
    let _one = one_display();
    let mut r = slow_run("present-sigint");
    wait_for_any_frame(&r.x.display, &r.out);
    signal(&r.child, "INT");
    let code = wait_exit(&mut r.child, Duration::from_secs(60));
    let err = stderr_of(&r.out);
    assert_eq!(code, 130, "exit code after SIGINT mid-run: {err}");
    assert_no_validation(&err);
    let report = common::read_json(&r.out.join("report.json"));
    assert_eq!(report["status"], "interrupted");
    assert!(report["frames"]["processed"].as_u64().unwrap() < SLOW_FRAMES as u64);
    assert!(report["present"]["frames"].as_u64().unwrap() >= 1);
}

#[test]
fn present_needs_a_display_and_an_unreachable_one_means_headless() {
    let _one = one_display();
    let tmp = common::temp_dir("present-nodisplay");
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    let run = |args: &[&str], display: Option<&str>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_arlight"));
        c.args(args)
            .env_remove("WAYLAND_DISPLAY")
            .env("ARLIGHT_VALIDATION", "1");
        match display {
            Some(d) => c.env("DISPLAY", d),
            None => c.env_remove("DISPLAY"),
        };
        let r = c.output().unwrap();
        (
            r.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&r.stderr).into_owned(),
        )
    };
    let small = [
        "--set",
        "synthetic.width=64",
        "--set",
        "synthetic.height=48",
        "--frames",
        "1",
    ];
    // --present with no display: exit 2 naming both variables.
    let mut args = vec!["run", "--present", "--out", o];
    args.extend(small);
    let (code, err) = run(&args, None);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("DISPLAY") && err.contains("WAYLAND_DISPLAY") && err.lines().count() == 1,
        "{err}"
    );
    // --present with --headless: exit 2.
    let mut args = vec!["run", "--present", "--headless", "--out", o];
    args.extend(small);
    let (code, err) = run(&args, Some(":1"));
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--present") && err.contains("--headless"),
        "{err}"
    );
    // --present with an unreachable display: exit 2 naming it.
    let mut args = vec!["run", "--present", "--out", o];
    args.extend(small);
    let (code, err) = run(&args, Some(":12345"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("DISPLAY=:12345"), "{err}");
    // Neither flag, an unreachable display: headless, with a warning.
    let mut args = vec!["run", "--out", o];
    args.extend(small);
    let (code, err) = run(&args, Some(":12345"));
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("not presenting") && err.contains("headless"),
        "{err}"
    );
    assert_no_validation(&err);
    let report = common::read_json(&out.join("report.json"));
    assert_eq!(report["status"], "complete");
    assert!(report.get("present").is_none(), "{report}");
}

/// The library's device path, which the views stage will use: `Presenter::show` of a
/// `Frame::Device` buffer. Run in a child (this test binary again, with the Xvfb's DISPLAY in
/// its own environment: winit reads DISPLAY, and one process makes one event loop).
#[test]
fn a_device_buffer_is_shown_pixel_for_pixel() {
    let _one = one_display();
    let x = Xvfb::start();
    let out = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "device_buffer_child",
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("ARLIGHT_PRESENT_CHILD", "1")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success() && text.contains("1 passed"),
        "the child test failed: {text}"
    );
    for line in text
        .lines()
        .filter_map(|l| l.find("present: ").map(|i| &l[i..]))
    {
        println!("{line}");
    }
}

/// The child of [`a_device_buffer_is_shown_pixel_for_pixel`] (fails when run by itself).
#[test]
#[ignore = "run by a_device_buffer_is_shown_pixel_for_pixel, under its Xvfb"]
fn device_buffer_child() {
    use arlight::config::{Pace, PresentConfig};
    use arlight::gpu::{Buffer, Context, ContextOptions, Fit, Memory};
    use arlight::present::{Frame, PresentOptions, Presenter};
    assert!(
        std::env::var("ARLIGHT_PRESENT_CHILD").is_ok(),
        "run by a_device_buffer_is_shown_pixel_for_pixel only"
    );
    let display = std::env::var("DISPLAY").unwrap();
    let config = PresentConfig {
        pace: Pace::Asap,
        linger: 0.0,
    };
    let mut presenter = Presenter::open(PresentOptions::new(&config, Fit::Scale, false)).unwrap();
    let options = ContextOptions {
        validation: true,
        device_filter: None,
    };
    let ctx = Context::with_instance(presenter.instance(true).unwrap(), &options, None).unwrap();
    presenter.attach(&ctx).unwrap();
    // A side-by-side-sized image, as the stereo layout will be: 1280 x 480 fits the screen
    // (1600 x 1200; on 1024 x 768 the window is scaled down, to 921 x 345).
    let (w, h) = (1280u32, 480u32);
    let pattern = |i: u32, x: u32, y: u32| -> [u8; 3] {
        [
            (x % 256) as u8,
            ((y * 3 + i * 40) % 256) as u8,
            ((x / 256 * 50 + y / 2) % 256) as u8,
        ]
    };
    let mut times = Vec::new();
    let frames = 8;
    let mut device =
        Buffer::<u32>::new(&ctx, "test.layout", (w * h) as usize, Memory::Device).unwrap();
    for i in 0..frames {
        let words: Vec<u32> = (0..w * h)
            .map(|p| {
                let c = pattern(i, p % w, p / w);
                c[0] as u32 | (c[1] as u32) << 8 | (c[2] as u32) << 16 | 0xff00_0000
            })
            .collect();
        let up = Buffer::from_slice(&ctx, "test.upload", &words).unwrap();
        // A fresh device buffer each frame, the last one dropped while its copy may be in
        // flight: the presenter's submit keeps it alive.
        device = Buffer::<u32>::new(&ctx, "test.layout", (w * h) as usize, Memory::Device).unwrap();
        ctx.submit(None, |rec| {
            rec.copy(&up, &device);
            Ok(())
        })
        .unwrap();
        let t = Instant::now();
        presenter
            .show(Frame::Device(&device), w, h, i as f64 / 30.0)
            .unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let stats = presenter.stats();
    assert_eq!(stats.frames + stats.dropped, frames as u64);
    let last = frames - 1;
    // The last frame may have been dropped (no image free at once): show it again by waiting
    // (a linger of a moment presents a frame that was not presented).
    let (diff, size) = wait_for_window(&display, w, h, |x, y| pattern(last, x, y));
    assert_eq!(
        diff,
        Some(0),
        "the window ({size:?}) is not the last {w}x{h} buffer (stats {stats:?})"
    );
    common::assert_no_validation_messages(&ctx);
    times.sort_by(f64::total_cmp);
    println!(
        "present: {w}x{h} device buffer, show() host ms median {:.3} (min {:.3}, max {:.3}) over {frames} frames, {} presented, {} dropped",
        times[times.len() / 2],
        times[0],
        times[times.len() - 1],
        stats.frames,
        stats.dropped
    );
    drop(device);
}
