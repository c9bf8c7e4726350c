//! The presenter: a window titled `arlight` (winit, X11 or Wayland opened at run time: no
//! windowing library is linked) that shows one image per frame through the swapchain
//! ([`crate::gpu::Swapchain`]), and the frame pacing (`pace`).
//!
//! How a run uses it:
//! 1. [`Presenter::open`] makes the event loop and a hidden window, before the device;
//! 2. [`Presenter::instance`] makes the Vulkan instance with the window's surface, and
//!    `Context::with_instance` chooses a device whose compute queue family presents to it;
//! 3. [`Presenter::attach`] takes the context;
//! 4. [`Presenter::show`] once per frame (the first one sizes and maps the window);
//! 5. [`Presenter::stats`] for report.json, then [`Presenter::linger`] once the outputs are
//!    written.
//!
//! [`start`] does 1 to 3 for `arlight run`, falling back to headless (with a warning) when the
//! display was only found in the environment and cannot be used.
//!
//! The window is sized to the image it shows, scaled down to 90 % of the screen where it
//! does not fit ([`Fit::Scale`]; [`Fit::OneToOne`], for interleaved layouts, never scales). A
//! resized window gets a new swapchain and the image scaled to fit, its aspect kept. A
//! minimised window is not presented to; processing goes on. Processing waits on the
//! display for nothing: a frame for which no swapchain image is free at once is not shown
//! (counted as dropped); only pacing (`present.pace = "recorded"`) waits, for the recording's
//! timestamps. Events are handled while it waits and at every frame.

mod pace;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::platform::pump_events::{EventLoopExtPumpEvents, PumpStatus};
use winit::raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use winit::window::{Window, WindowAttributes, WindowId};

use crate::config::{Pace, PresentConfig};
use crate::error::{Error, Result};
use crate::gpu::{Buffer, Context, ContextOptions, Fit, Instance, Pixels, Shown, Swapchain};

pub use pace::{Clock, Pacer, SystemClock, MAX_GAP_S};

/// The environment variables that name a display.
pub const DISPLAY_VARS: [&str; 2] = ["DISPLAY", "WAYLAND_DISPLAY"];

/// The display named in the environment (`WAYLAND_DISPLAY` first, as winit chooses), if any.
pub fn display_in_env() -> Option<(&'static str, String)> {
    ["WAYLAND_DISPLAY", "DISPLAY"].into_iter().find_map(|v| {
        std::env::var(v)
            .ok()
            .filter(|s| !s.is_empty())
            .map(|s| (v, s))
    })
}

/// Whether and how `arlight run` presents.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// `--headless`, or no display in the environment.
    Headless,
    /// Neither flag, and a display in the environment: present, or go headless with a
    /// warning when it cannot be used.
    Auto,
    /// `--present`: present, or fail.
    Required,
}

impl Mode {
    /// The mode of `--present` / `--headless` (clap refuses both) in this environment:
    /// `--present` without a display is bad input naming both variables.
    pub fn from_flags(present: bool, headless: bool) -> Result<Mode> {
        if present && headless {
            return Err(Error::input(
                "--present and --headless: expected at most one of them",
            ));
        }
        let display = display_in_env();
        match (present, headless, display) {
            (_, true, _) => Ok(Mode::Headless),
            (true, _, None) => Err(Error::input(
                "--present: neither DISPLAY nor WAYLAND_DISPLAY is set; expected a display to present to (or run with --headless)",
            )),
            (true, _, Some(_)) => Ok(Mode::Required),
            (false, false, Some(_)) => Ok(Mode::Auto),
            (false, false, None) => Ok(Mode::Headless),
        }
    }
}

/// How the presenter shows a run's frames.
#[derive(Clone, Debug)]
pub struct PresentOptions {
    pub pace: Pace,
    /// Seconds to keep the last frame shown after the outputs ([`Presenter::linger`]).
    pub linger_s: f64,
    pub fit: Fit,
    /// A live source (a sensor): frames are shown as they come, whatever the pace.
    pub live: bool,
    /// Once set (SIGINT, SIGTERM), a pacing wait ends at once.
    pub stop: Option<Arc<AtomicBool>>,
}

impl PresentOptions {
    pub fn new(config: &PresentConfig, fit: Fit, live: bool) -> Self {
        PresentOptions {
            pace: config.pace,
            linger_s: config.linger,
            fit,
            live,
            stop: None,
        }
    }
}

/// What report.json says of the presenting: `"present": {"mode", "frames", "dropped",
/// "recreated", "host_ms"}`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PresentStats {
    /// Always "fifo".
    pub mode: &'static str,
    /// Frames presented.
    pub frames: u64,
    /// Frames not presented: no swapchain image free at once, the window minimised, or
    /// closed while the frame waited. `frames + dropped` is the frames shown to the presenter.
    pub dropped: u64,
    /// Swapchains made after the first (resizes, out of date).
    pub recreated: u32,
    /// Median host milliseconds of [`Presenter::show`] per frame, pacing waits excluded.
    pub host_ms: f64,
}

/// An image to show: RGBA8 sRGB words (r in the low byte), or RGB8 bytes, row-major.
pub enum Frame<'a> {
    /// On the device (a layout or colour buffer the kernels wrote).
    Device(&'a Buffer<u32>),
    /// On the host, as words.
    Rgba(&'a [u32]),
    /// On the host, as RGB bytes (a capture's colour).
    Rgb8(&'a [u8]),
}

/// The window's events, as winit hands them over.
struct App {
    attributes: Option<WindowAttributes>,
    window: Option<Arc<Window>>,
    error: Option<String>,
    closed: bool,
    resized: bool,
    /// The window's content was lost (X11: exposed) and wants the last frame again.
    redraw: bool,
    /// A Wayland window, which is never told it was exposed or minimised: the compositor
    /// paces it by frame callbacks instead (`ready`).
    wayland: bool,
    /// Wayland: the compositor has shown the last frame presented (its frame callback came:
    /// winit's RedrawRequested after `pre_present_notify` and `request_redraw`), so the next
    /// present does not block. FIFO's vkQueuePresentKHR waits for the previous frame's
    /// callback, which a compositor never sends for a surface it does not show (minimised,
    /// on another workspace, or as weston's kiosk-shell did: measured, the run hung in
    /// wl_display_dispatch_queue at its second frame): such frames are dropped instead.
    ready: bool,
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(attributes) = self.attributes.take() {
            match event_loop.create_window(attributes) {
                Ok(w) => self.window = Some(Arc::new(w)),
                Err(e) => self.error = Some(e.to_string()),
            }
        }
    }

    fn window_event(&mut self, _: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested | WindowEvent::Destroyed => self.closed = true,
            WindowEvent::Resized(_) => self.resized = true,
            WindowEvent::RedrawRequested if self.wayland => self.ready = true,
            WindowEvent::RedrawRequested => self.redraw = true,
            _ => {}
        }
    }
}

/// The window, its swapchain and the pacing of a run's frames.
pub struct Presenter {
    // Dropped in this order: the swapchain, the context, the window, the event loop.
    swapchain: Option<Swapchain>,
    ctx: Option<Arc<Context>>,
    app: App,
    event_loop: EventLoop<()>,
    options: PresentOptions,
    pacer: Pacer,
    clock: SystemClock,
    /// The size of the images shown, once the window was sized for it.
    sized_for: Option<(u32, u32)>,
    /// Whether the last image offered was presented.
    last_shown: bool,
    /// RGB8 frames, as words.
    rgba: Vec<u32>,
    frames: u64,
    dropped: u64,
    host_ms: Vec<f64>,
}

/// The window size for an image of `image` pixels on a screen of `screen` pixels: the
/// image's, or for [`Fit::Scale`] scaled down to 90 % of the screen where it does not fit.
pub fn window_size(image: (u32, u32), screen: Option<(u32, u32)>, fit: Fit) -> (u32, u32) {
    match (fit, screen) {
        (Fit::Scale, Some((sw, sh))) if sw > 0 && sh > 0 && (image.0 > sw || image.1 > sh) => {
            let s = 0.9 * (sw as f64 / image.0 as f64).min(sh as f64 / image.1 as f64);
            (
                ((image.0 as f64 * s).floor() as u32).max(1),
                ((image.1 as f64 * s).floor() as u32).max(1),
            )
        }
        _ => image,
    }
}

impl Presenter {
    /// Opens the event loop and a hidden window titled `arlight` (shown by the first
    /// [`Presenter::show`]). Fails when no display can be reached.
    pub fn open(options: PresentOptions) -> Result<Presenter> {
        let unreachable = |e: &dyn std::fmt::Display| {
            let named = display_in_env()
                .map(|(v, s)| format!("{v}={s}"))
                .unwrap_or_else(|| "no DISPLAY or WAYLAND_DISPLAY".into());
            Error::NoDevice(format!("cannot open a window on {named}: {e}"))
        };
        let mut builder = EventLoop::builder();
        {
            use winit::platform::x11::EventLoopBuilderExtX11;
            builder.with_any_thread(true);
        }
        {
            use winit::platform::wayland::EventLoopBuilderExtWayland;
            builder.with_any_thread(true);
        }
        let event_loop = builder.build().map_err(|e| unreachable(&e))?;
        let attributes = Window::default_attributes()
            .with_title("arlight")
            .with_visible(false)
            .with_inner_size(PhysicalSize::new(640u32, 480u32));
        let mut presenter = Presenter {
            swapchain: None,
            ctx: None,
            app: App {
                attributes: Some(attributes),
                window: None,
                error: None,
                closed: false,
                resized: false,
                redraw: false,
                wayland: false,
                ready: true,
            },
            event_loop,
            pacer: Pacer::new(options.pace, options.live),
            options,
            clock: SystemClock::new(),
            sized_for: None,
            last_shown: false,
            rgba: Vec::new(),
            frames: 0,
            dropped: 0,
            host_ms: Vec::new(),
        };
        let start = Instant::now();
        while presenter.app.window.is_none() && start.elapsed() < Duration::from_secs(5) {
            if let Some(e) = presenter.app.error.take() {
                return Err(unreachable(&e));
            }
            presenter.pump(Duration::from_millis(10));
        }
        let Some(window) = presenter.app.window.as_ref() else {
            return Err(unreachable(&"the window was not created within 5 s"));
        };
        presenter.app.wayland = matches!(
            window.display_handle().map(|h| h.as_raw()),
            Ok(winit::raw_window_handle::RawDisplayHandle::Wayland(_))
        );
        Ok(presenter)
    }

    fn window(&self) -> Result<&Arc<Window>> {
        self.app
            .window
            .as_ref()
            .ok_or_else(|| Error::Internal("the presenter has no window".into()))
    }

    /// The Vulkan instance with the window's surface (before the device is chosen).
    pub fn instance(&self, validation: bool) -> Result<Instance> {
        let window = self.window()?;
        let display = window
            .display_handle()
            .map_err(|e| Error::NoDevice(format!("the window's display handle: {e}")))?
            .as_raw();
        let handle = window
            .window_handle()
            .map_err(|e| Error::NoDevice(format!("the window's handle: {e}")))?
            .as_raw();
        Instance::with_surface(validation, display, handle, window.clone())
    }

    /// Takes the context made from [`Presenter::instance`].
    pub fn attach(&mut self, ctx: &Arc<Context>) -> Result<()> {
        if !ctx.presents() {
            return Err(Error::Internal(
                "the presenter needs the context made from its instance".into(),
            ));
        }
        self.ctx = Some(ctx.clone());
        Ok(())
    }

    /// Handles the window's events for up to `timeout`.
    fn pump(&mut self, timeout: Duration) {
        if let PumpStatus::Exit(_) = self
            .event_loop
            .pump_app_events(Some(timeout), &mut self.app)
        {
            self.app.closed = true;
        }
        if std::mem::take(&mut self.app.resized) {
            if let Some(s) = self.swapchain.as_mut() {
                s.invalidate();
            }
            self.app.redraw = true;
        }
    }

    /// Whether the window was closed (the run ends as if its input had).
    pub fn closed(&self) -> bool {
        self.app.closed
    }

    /// The window's drawable size, zero when minimised.
    fn drawable(&self) -> Result<(u32, u32)> {
        let w = self.window()?;
        if w.is_minimized() == Some(true) {
            return Ok((0, 0));
        }
        let s = w.inner_size();
        Ok((s.width, s.height))
    }

    /// Sizes the window for `width` x `height` images, maps it and makes the swapchain.
    fn size_window(&mut self, width: u32, height: u32) -> Result<()> {
        let window = self.window()?.clone();
        let screen = window
            .current_monitor()
            .or_else(|| window.primary_monitor())
            .or_else(|| window.available_monitors().next())
            .map(|m| (m.size().width, m.size().height));
        let (w, h) = window_size((width, height), screen, self.options.fit);
        let _ = window.request_inner_size(PhysicalSize::new(w, h));
        window.set_visible(true);
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(2) && !self.app.closed {
            self.pump(Duration::from_millis(5));
            let s = window.inner_size();
            if (s.width, s.height) == (w, h) {
                break;
            }
        }
        self.sized_for = Some((width, height));
        if self.swapchain.is_none() {
            let ctx = self
                .ctx
                .clone()
                .ok_or_else(|| Error::Internal("present: no context attached".into()))?;
            let s = window.inner_size();
            self.swapchain = Some(Swapchain::new(&ctx, (s.width.max(1), s.height.max(1)))?);
        } else if let Some(s) = self.swapchain.as_mut() {
            s.invalidate();
        }
        Ok(())
    }

    /// Shows the frame of `timestamp` (seconds): waits as the pacing says (handling events),
    /// then presents `frame` (`width` x `height`) if a swapchain image is free at once.
    pub fn show(&mut self, frame: Frame, width: u32, height: u32, timestamp: f64) -> Result<()> {
        let n = width as usize * height as usize;
        let enough = match &frame {
            Frame::Device(b) => b.len() >= n,
            Frame::Rgba(w) => w.len() >= n,
            Frame::Rgb8(b) => b.len() >= 3 * n,
        };
        if n == 0 || !enough {
            return Err(Error::Internal(format!(
                "present: too few pixels for a {width}x{height} image"
            )));
        }
        let wait = self.pacer.delay(self.clock.now(), timestamp);
        let until = self.clock.now() + wait;
        let stop = self.options.stop.clone();
        let stopped = || stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
        while !self.app.closed && !stopped() {
            let left = until.saturating_sub(self.clock.now());
            if left.is_zero() {
                break;
            }
            self.pump(left.min(Duration::from_millis(20)));
            // Exposed or resized while it waits (a frame's gap may be seconds): the last frame
            // again, not a blank window until the next.
            if std::mem::take(&mut self.app.redraw) && !self.present_again(Duration::ZERO)? {
                self.app.redraw = true;
            }
        }
        let start = Instant::now();
        self.pump(Duration::ZERO);
        if self.app.closed {
            // The run ends with this frame, which the closed window cannot show.
            self.dropped += 1;
            return Ok(());
        }
        if self.sized_for != Some((width, height)) {
            self.size_window(width, height)?;
        }
        let pixels =
            match frame {
                Frame::Device(b) => Pixels::Device(b),
                Frame::Rgba(w) => Pixels::Host(&w[..n]),
                Frame::Rgb8(bytes) => {
                    self.rgba.clear();
                    self.rgba.extend(bytes[..3 * n].chunks_exact(3).map(|c| {
                        c[0] as u32 | (c[1] as u32) << 8 | (c[2] as u32) << 16 | 0xff00_0000
                    }));
                    Pixels::Host(&self.rgba)
                }
            };
        let drawable = self.drawable()?;
        let fit = self.options.fit;
        let window = self.window()?.clone();
        let swapchain = self
            .swapchain
            .as_mut()
            .ok_or_else(|| Error::Internal("present: no swapchain".into()))?;
        let shown = presented(&window, &mut self.app, || {
            swapchain.present(pixels, width, height, fit, drawable, Duration::ZERO)
        })?;
        self.last_shown = shown == Shown::Presented;
        if self.last_shown {
            self.frames += 1;
            self.app.redraw = false;
        } else {
            self.dropped += 1;
        }
        self.pacer.shown(self.clock.now(), timestamp);
        self.host_ms.push(start.elapsed().as_secs_f64() * 1e3);
        Ok(())
    }

    /// What report.json says of the presenting.
    pub fn stats(&self) -> PresentStats {
        PresentStats {
            mode: "fifo",
            frames: self.frames,
            dropped: self.dropped,
            recreated: self.swapchain.as_ref().map_or(0, |s| s.recreated()),
            host_ms: crate::report::median(&self.host_ms),
        }
    }

    /// Keeps the last frame shown for `present.linger` seconds (infinite: until the window
    /// closes), after the outputs are written: presents it again when the window was resized
    /// or exposed, or when it was not presented. Ends early when the window is closed or
    /// `stop()` (SIGINT, SIGTERM) turns true.
    pub fn linger(&mut self, stop: &dyn Fn() -> bool) -> Result<()> {
        let seconds = self.options.linger_s;
        if seconds.is_nan() || seconds <= 0.0 || self.swapchain.is_none() {
            return Ok(());
        }
        let end = Duration::try_from_secs_f64(seconds)
            .ok()
            .map(|d| Instant::now() + d);
        let mut again = !self.last_shown;
        loop {
            if self.app.closed || stop() || end.is_some_and(|e| Instant::now() >= e) {
                return Ok(());
            }
            self.pump(Duration::from_millis(20));
            again |= std::mem::take(&mut self.app.redraw);
            if again {
                again = !self.present_again(Duration::from_millis(100))?;
            }
        }
    }

    /// Presents the last image shown again (waiting up to `timeout` for a swapchain image),
    /// scaled to the window as it is now; whether it was presented (false: none shown yet, no
    /// image free, or the window is minimised).
    fn present_again(&mut self, timeout: Duration) -> Result<bool> {
        let drawable = self.drawable()?;
        let fit = self.options.fit;
        let window = self.window()?.clone();
        let Some(s) = self.swapchain.as_mut() else {
            return Ok(false);
        };
        let shown = presented(&window, &mut self.app, || {
            s.present(Pixels::Again, 0, 0, fit, drawable, timeout)
        })?;
        Ok(shown == Shown::Presented)
    }
}

/// Runs `present` (one swapchain present to `window`) with what Wayland's pacing needs around
/// it: on Wayland nothing until the compositor took the last frame (`App::ready`; no image
/// then), a frame callback asked for on the commit (`pre_present_notify`), and once presented,
/// a RedrawRequested asked for when it comes.
fn presented(
    window: &Window,
    app: &mut App,
    present: impl FnOnce() -> Result<Shown>,
) -> Result<Shown> {
    if app.wayland && !app.ready {
        return Ok(Shown::NoImage);
    }
    window.pre_present_notify();
    let shown = present()?;
    if shown == Shown::Presented && app.wayland {
        app.ready = false;
        window.request_redraw();
    }
    Ok(shown)
}

/// The context of `arlight run`, with the presenter `mode` asks for: in `Auto`, a display
/// that cannot be used (no window, no device that presents to it) means headless, with a
/// warning; in `Required` it is an error.
pub fn start(
    mode: Mode,
    options: PresentOptions,
    context: &ContextOptions,
) -> Result<(Arc<Context>, Option<Presenter>)> {
    if mode == Mode::Headless {
        return Ok((Context::new(context)?, None));
    }
    let attempt = || -> Result<(Arc<Context>, Presenter)> {
        let mut presenter = Presenter::open(options.clone())?;
        let ctx = Context::with_instance(presenter.instance(context.validation)?, context, None)?;
        presenter.attach(&ctx)?;
        Ok((ctx, presenter))
    };
    match attempt() {
        Ok((ctx, p)) => Ok((ctx, Some(p))),
        Err(e) if mode == Mode::Auto => {
            log::warn!("not presenting ({e}); running headless");
            Ok((Context::new(context)?, None))
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_fits_the_screen_unless_one_to_one() {
        let screen = Some((1600, 1200));
        assert_eq!(window_size((1280, 480), screen, Fit::Scale), (1280, 480));
        assert_eq!(window_size((3200, 480), screen, Fit::Scale), (1440, 216));
        assert_eq!(window_size((3200, 480), screen, Fit::OneToOne), (3200, 480));
        assert_eq!(window_size((3200, 480), None, Fit::Scale), (3200, 480));
    }
}
