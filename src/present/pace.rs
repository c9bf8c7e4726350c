//! Frame pacing (`present.pace`): a recording is shown no faster than its timestamps, a live
//! sensor as its frames come, and `asap` never waits.
//!
//! Each frame is shown no sooner than the previous one's showing time plus the timestamps'
//! difference: a stretch where processing was slower than the recording is not made up by
//! showing later frames faster. A gap in the timestamps longer than [`MAX_GAP_S`] (a pause
//! in a recording), or a step back, is not waited for.

use std::time::Duration;

use crate::config::Pace;

/// The longest gap between two frames' timestamps that pacing waits for, in seconds.
pub const MAX_GAP_S: f64 = 2.0;

/// A monotonic clock: the time since some fixed instant.
pub trait Clock {
    fn now(&self) -> Duration;
}

/// The host's monotonic clock.
pub struct SystemClock(std::time::Instant);

impl SystemClock {
    pub fn new() -> Self {
        SystemClock(std::time::Instant::now())
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.0.elapsed()
    }
}

/// When to show each frame.
#[derive(Clone, Debug)]
pub struct Pacer {
    pace: Pace,
    /// A live source: frames are shown as they come.
    live: bool,
    /// The last frame shown: (when, its timestamp in seconds).
    last: Option<(Duration, f64)>,
}

impl Pacer {
    pub fn new(pace: Pace, live: bool) -> Self {
        Pacer {
            pace,
            live,
            last: None,
        }
    }

    /// How long to wait, at `now`, before showing the frame of `timestamp` (seconds).
    pub fn delay(&self, now: Duration, timestamp: f64) -> Duration {
        if self.pace == Pace::Asap || self.live {
            return Duration::ZERO;
        }
        let Some((then, before)) = self.last else {
            return Duration::ZERO;
        };
        let gap = timestamp - before;
        if !(gap > 0.0 && gap <= MAX_GAP_S) {
            return Duration::ZERO;
        }
        (then + Duration::from_secs_f64(gap)).saturating_sub(now)
    }

    /// Notes that the frame of `timestamp` was shown (or offered, when it was dropped) at
    /// `now`.
    pub fn shown(&mut self, now: Duration, timestamp: f64) {
        self.last = Some((now, timestamp));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// A clock the test moves by hand.
    struct FakeClock(Cell<Duration>);

    impl Clock for FakeClock {
        fn now(&self) -> Duration {
            self.0.get()
        }
    }

    impl FakeClock {
        fn advance(&self, d: Duration) {
            self.0.set(self.0.get() + d);
        }
    }

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    /// Shows frames of `timestamps` with `process` ms of work before each, waiting as the
    /// pacer says; returns the showing times in ms.
    fn run(pacer: &mut Pacer, clock: &FakeClock, timestamps: &[f64], process: &[u64]) -> Vec<u64> {
        let mut shown = Vec::new();
        for (&t, &p) in timestamps.iter().zip(process) {
            clock.advance(ms(p));
            let wait = pacer.delay(clock.now(), t);
            clock.advance(wait);
            pacer.shown(clock.now(), t);
            shown.push(clock.now().as_millis() as u64);
        }
        shown
    }

    #[test]
    fn a_recording_is_shown_no_faster_than_its_timestamps() {
        let clock = FakeClock(Cell::new(Duration::ZERO));
        let mut pacer = Pacer::new(Pace::Recorded, false);
        // 30 Hz-ish timestamps (1/30 s apart would round; use 40 ms), processing 10 ms.
        let ts = [100.0, 100.04, 100.08, 100.12];
        let shown = run(&mut pacer, &clock, &ts, &[10, 10, 10, 10]);
        assert_eq!(shown, vec![10, 50, 90, 130]);
    }

    #[test]
    fn slow_processing_is_not_made_up_by_showing_faster() {
        let clock = FakeClock(Cell::new(Duration::ZERO));
        let mut pacer = Pacer::new(Pace::Recorded, false);
        let ts = [0.0, 0.04, 0.08, 0.12, 0.16];
        // The second frame takes 200 ms; the later ones are fast again, and still 40 ms apart.
        let shown = run(&mut pacer, &clock, &ts, &[5, 200, 5, 5, 5]);
        assert_eq!(shown, vec![5, 205, 245, 285, 325]);
    }

    #[test]
    fn asap_and_live_never_wait() {
        for (pace, live) in [
            (Pace::Asap, false),
            (Pace::Recorded, true),
            (Pace::Asap, true),
        ] {
            let clock = FakeClock(Cell::new(Duration::ZERO));
            let mut pacer = Pacer::new(pace, live);
            let shown = run(&mut pacer, &clock, &[0.0, 1.0, 2.0], &[10, 10, 10]);
            assert_eq!(shown, vec![10, 20, 30], "{pace:?} live {live}");
        }
    }

    #[test]
    fn pauses_and_steps_back_are_not_waited_for() {
        let clock = FakeClock(Cell::new(Duration::ZERO));
        let mut pacer = Pacer::new(Pace::Recorded, false);
        // A 10 s pause in the recording, then a timestamp that steps back, then 0.5 s.
        let shown = run(&mut pacer, &clock, &[0.0, 10.0, 9.0, 9.5], &[1, 1, 1, 1]);
        assert_eq!(shown, vec![1, 2, 3, 503]);
        // Exactly MAX_GAP_S is still waited for.
        let clock = FakeClock(Cell::new(Duration::ZERO));
        let mut pacer = Pacer::new(Pace::Recorded, false);
        let shown = run(&mut pacer, &clock, &[0.0, MAX_GAP_S], &[0, 0]);
        assert_eq!(shown, vec![0, (MAX_GAP_S * 1e3) as u64]);
    }
}
