//! Live sensors, paired on the fly.

use std::collections::VecDeque;

use super::streams::OpenStreams;
use super::{RawPair, LIVE_MAX_PENDING, LIVE_WAIT_MS, MAX_PAIR_DT, MID_GREY};
use crate::error::{Error, Result};
use crate::io::PairingStats;
use crate::openni::{wait_for_any, SensorType, Stream};

/// A live sensor paired on the fly.
pub(super) struct LiveCapture {
    pub(super) capture: OpenStreams,
    /// Depth frames waiting for colour: (timestamp in us, metres).
    pub(super) depth_q: VecDeque<(u64, Vec<f32>)>,
    /// Colour frames not yet paired: (timestamp in us, RGB8).
    pub(super) colour_q: VecDeque<(u64, Vec<u8>)>,
    pub(super) colour: bool,
}

impl LiveCapture {
    pub(super) fn next_pair(&mut self, stats: &mut PairingStats) -> Result<Option<RawPair>> {
        let max_us = (MAX_PAIR_DT * 1e6) as u64;
        loop {
            if let Some(&(dt_us, _)) = self.depth_q.front() {
                if !self.colour {
                    let (t, d) = self.depth_q.pop_front().unwrap_or_default();
                    stats.unpaired_depth += 1;
                    let grey = vec![MID_GREY; d.len() * 3];
                    return Ok(Some((t, t as i64, d, grey)));
                }
                // Colour frames too old for this depth frame are too old for every later one.
                while self
                    .colour_q
                    .front()
                    .is_some_and(|(c, _)| c + max_us <= dt_us)
                {
                    self.colour_q.pop_front();
                    stats.unpaired_colour += 1;
                }
                // Once a colour frame at or after the depth frame has arrived, no later one can
                // be nearer: decide.
                if self.colour_q.back().is_some_and(|(c, _)| *c >= dt_us) {
                    let (t, d) = self.depth_q.pop_front().unwrap_or_default();
                    let best = self
                        .colour_q
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, (c, _))| c.abs_diff(t))
                        .map(|(k, (c, _))| (k, c.abs_diff(t)));
                    match best {
                        Some((k, diff)) if diff < max_us => {
                            for _ in 0..k {
                                self.colour_q.pop_front();
                                stats.unpaired_colour += 1;
                            }
                            let (c, rgb) = self.colour_q.pop_front().unwrap_or_default();
                            stats.paired += 1;
                            return Ok(Some((t, c as i64, d, rgb)));
                        }
                        _ => {
                            stats.unpaired_depth += 1;
                            continue;
                        }
                    }
                }
                if self.depth_q.len() > LIVE_MAX_PENDING {
                    self.depth_q.pop_front();
                    stats.unpaired_depth += 1;
                    continue;
                }
            }
            self.read_one(stats)?;
        }
    }

    fn read_one(&mut self, stats: &mut PairingStats) -> Result<()> {
        let streams = self.capture.streams(true, self.colour);
        let handles: Vec<&Stream> = streams.iter().map(|(s, _)| *s).collect();
        let Some(i) = wait_for_any(&handles, LIVE_WAIT_MS)? else {
            return Err(Error::input(format!(
                "the OpenNI2 sensor '{}' delivered no frame for {} s",
                self.capture.device.info().uri,
                LIVE_WAIT_MS / 1000
            )));
        };
        let frame = handles[i].read_frame()?;
        match streams[i].1 {
            SensorType::Depth => {
                let d = self.capture.depth_metres(&frame)?;
                stats.depth += 1;
                self.depth_q.push_back((frame.timestamp_us(), d));
            }
            _ => {
                let c = self.capture.colour_rgb(&frame)?;
                stats.colour += 1;
                self.colour_q.push_back((frame.timestamp_us(), c));
            }
        }
        Ok(())
    }
}
