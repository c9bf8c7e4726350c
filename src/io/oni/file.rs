//! Recordings: the first read for the timestamps, the pairing plan, and the second read
//! that delivers the planned pairs; one reader per path in a process.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::streams::OpenStreams;
use super::{RawPair, FILE_WAIT_MS, MAX_PAIR_DT, MID_GREY};
use crate::error::{Error, Result};
use crate::io::pairing::associate;
use crate::io::PairingStats;
use crate::openni::{wait_for_any, Device, SensorType, Stream};

/// The timestamps of every frame of a recording, in microseconds, in stream order.
pub(super) struct Scan {
    pub(super) depth_us: Vec<u64>,
    pub(super) colour_us: Option<Vec<u64>>,
}

/// Opens a recording for playback: speed -1 (manual), repeat on (see [`OpenStreams`]), streams
/// started.
pub(super) fn open_file_capture(path: &Path) -> Result<OpenStreams> {
    let in_file = |e: Error| Error::file(path, e.to_string());
    let uri = path
        .to_str()
        .ok_or_else(|| Error::file(path, "the path is not valid UTF-8, which OpenNI2 needs"))?;
    let device = Device::open(uri).map_err(|e| {
        Error::file(
            path,
            format!("cannot be played as an OpenNI recording (corrupt or truncated?): {e}"),
        )
    })?;
    // Quirk (measured on kinect_window.oni): only at speed -1 do all 12 frames of each stream
    // arrive; at 0 the first colour frame is lost, at 1 a slow reader drops some. Repeat is on
    // so that the player never spins at the end of the file (see `OpenStreams`); the readers stop
    // at the announced frame counts.
    device.set_playback_speed(-1.0).map_err(in_file)?;
    device.set_playback_repeat(true).map_err(in_file)?;
    OpenStreams::open(device, false).map_err(in_file)
}

/// The right to play a recording in this process. Quirk (OpenNI2 2.2.0.33, measured and read
/// in its `Context::deviceOpen`): devices are kept by URI, so a second open of the same path
/// while the first is open shares its player; frames then go to whichever reader triggers the
/// next one (a second reader of a recording at its end got no frame at all). One
/// [`OniSource`] per path at a time is therefore enforced here.
pub(super) struct FileLease(String);

pub(super) fn open_files() -> &'static std::sync::Mutex<std::collections::HashSet<String>> {
    static OPEN: std::sync::OnceLock<std::sync::Mutex<std::collections::HashSet<String>>> =
        std::sync::OnceLock::new();
    OPEN.get_or_init(Default::default)
}

impl FileLease {
    pub(super) fn take(path: &Path) -> Result<FileLease> {
        let key = path.to_string_lossy().into_owned();
        let mut open = open_files().lock().unwrap_or_else(|e| e.into_inner());
        if !open.insert(key.clone()) {
            return Err(Error::file(
                path,
                "is already being played in this process (OpenNI2 would share one player between the two readers)",
            ));
        }
        Ok(FileLease(key))
    }
}

impl Drop for FileLease {
    fn drop(&mut self) {
        open_files()
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&self.0);
    }
}

/// Reads a recording once, for its frame timestamps (pixels are not converted).
pub(super) fn scan_file(path: &Path) -> Result<Scan> {
    let capture = open_file_capture(path)?;
    let in_file = |e: Error| Error::file(path, e.to_string());
    // Playback repeats (see `open_file_capture`), so the announced counts are where it ends.
    let count = |stream: &Stream| {
        stream.frame_count().ok_or_else(|| {
            Error::file(
                path,
                format!(
                    "the recording does not say how many {} frames it holds",
                    stream.sensor().name()
                ),
            )
        })
    };
    let mut depth_total = count(&capture.depth)?;
    let mut colour_total = match &capture.colour {
        Some(c) => count(c)?,
        None => 0,
    };
    let announced = (depth_total, colour_total);
    let mut depth_us: Vec<u64> = Vec::new();
    let mut colour_us: Vec<u64> = Vec::new();
    loop {
        let want_depth = depth_us.len() < depth_total;
        let want_colour = colour_us.len() < colour_total;
        let streams = capture.streams(want_depth, want_colour);
        if streams.is_empty() {
            break;
        }
        let handles: Vec<&Stream> = streams.iter().map(|(s, _)| *s).collect();
        let Some(i) = wait_for_any(&handles, FILE_WAIT_MS).map_err(in_file)? else {
            break;
        };
        let frame = handles[i].read_frame().map_err(in_file)?;
        let t = frame.timestamp_us();
        let (stamps, total) = match streams[i].1 {
            SensorType::Depth => (&mut depth_us, &mut depth_total),
            _ => (&mut colour_us, &mut colour_total),
        };
        if stamps.last().is_some_and(|&last| t <= last) {
            // A frame was lost and playback has wrapped around to the start: end here.
            *total = stamps.len();
        } else {
            stamps.push(t);
        }
    }
    for (name, got, n) in [
        ("depth", depth_us.len(), announced.0),
        ("colour", colour_us.len(), announced.1),
    ] {
        if got < n {
            log::warn!(
                "{}: the {name} stream announces {n} frames but delivered {got}",
                path.display()
            );
        }
    }
    if depth_us.is_empty() {
        return Err(Error::file(path, "the recording delivered no depth frame"));
    }
    let colour_us = if capture.colour.is_some() {
        if colour_us.is_empty() {
            log::warn!(
                "{}: the colour stream delivered no frame: frames are mid-grey",
                path.display()
            );
        }
        Some(colour_us)
    } else {
        None
    };
    Ok(Scan {
        depth_us,
        colour_us,
    })
}

/// Pairs depth and colour frames (stream sequence numbers): see the module comment. Returns
/// the pairs in depth order, the counts (`depth` left for the caller) and the offset removed
/// from the colour timestamps to pair them (microseconds, 0 when none was).
pub(super) fn plan_pairs(
    depth_us: &[u64],
    colour_us: Option<&[u64]>,
) -> (Vec<(usize, Option<usize>)>, PairingStats, i64) {
    let d: Vec<f64> = depth_us.iter().map(|&t| t as f64 * 1e-6).collect();
    let colour = match colour_us {
        Some(c) if !c.is_empty() => c,
        _ => {
            // Depth only: every depth frame is delivered, with mid-grey colour.
            let stats = PairingStats {
                depth: d.len(),
                colour: 0,
                paired: 0,
                unpaired_depth: d.len(),
                unpaired_colour: 0,
            };
            return ((0..d.len()).map(|i| (i, None)).collect(), stats, 0);
        }
    };
    let c: Vec<f64> = colour.iter().map(|&t| t as f64 * 1e-6).collect();
    let mut pairs = associate(&d, &c, MAX_PAIR_DT);
    let mut offset_us = 0;
    let n = d.len().min(c.len());
    if pairs.len() * 2 < n {
        let mut offsets: Vec<f64> = (0..n).map(|i| d[i] - c[i]).collect();
        offsets.sort_by(f64::total_cmp);
        let offset = offsets[n / 2];
        let moved: Vec<f64> = c.iter().map(|&t| t + offset).collect();
        let shifted = associate(&d, &moved, MAX_PAIR_DT);
        log::warn!(
            "depth and colour timestamps are offset: only {} of {n} frames pair within {} ms; \
             removing the streams' median in-sequence offset of {:.1} ms pairs {}",
            pairs.len(),
            MAX_PAIR_DT * 1e3,
            offset * 1e3,
            shifted.len()
        );
        if shifted.len() > pairs.len() {
            pairs = shifted;
            offset_us = (offset * 1e6).round() as i64;
        }
    }
    let stats = PairingStats {
        depth: d.len(),
        colour: c.len(),
        paired: pairs.len(),
        unpaired_depth: d.len() - pairs.len(),
        unpaired_colour: c.len() - pairs.len(),
    };
    (
        pairs.into_iter().map(|(i, j)| (i, Some(j))).collect(),
        stats,
        offset_us,
    )
}

/// the frames a later pair still needs.
pub(super) struct FilePlayback {
    path: PathBuf,
    /// Closed once the last pair is delivered, with the lease.
    capture: Option<OpenStreams>,
    lease: Option<FileLease>,
    scan: Scan,
    plan: Vec<(usize, Option<usize>)>,
    /// Colour sequence number -> whether a pair uses it.
    colour_needed: Vec<bool>,
    depth_needed: Vec<bool>,
    /// Added to the colour timestamps (the scan's, as played) to give them on the depth's
    /// clock: the offset removed to pair the streams, 0 when none was.
    colour_offset_us: i64,
    next_pair: usize,
    depth_read: usize,
    colour_read: usize,
    depth: HashMap<usize, Vec<f32>>,
    colour: HashMap<usize, Vec<u8>>,
}

impl FilePlayback {
    pub(super) fn new(
        path: &Path,
        capture: OpenStreams,
        lease: FileLease,
        scan: Scan,
        plan: Vec<(usize, Option<usize>)>,
        colour_offset_us: i64,
    ) -> FilePlayback {
        let mut depth_needed = vec![false; scan.depth_us.len()];
        let mut colour_needed = vec![false; scan.colour_us.as_ref().map_or(0, Vec::len)];
        for &(i, j) in &plan {
            depth_needed[i] = true;
            if let Some(j) = j {
                colour_needed[j] = true;
            }
        }
        FilePlayback {
            path: path.to_path_buf(),
            capture: Some(capture),
            lease: Some(lease),
            scan,
            plan,
            colour_needed,
            colour_offset_us,
            depth_needed,
            next_pair: 0,
            depth_read: 0,
            colour_read: 0,
            depth: HashMap::new(),
            colour: HashMap::new(),
        }
    }

    pub(super) fn next_pair(&mut self) -> Result<Option<RawPair>> {
        let Some(&(di, cj)) = self.plan.get(self.next_pair) else {
            self.close();
            return Ok(None);
        };
        loop {
            let have_depth = self.depth.contains_key(&di);
            let have_colour = cj.is_none_or(|j| self.colour.contains_key(&j));
            if have_depth && have_colour {
                break;
            }
            self.read_one()?;
        }
        self.next_pair += 1;
        if self.next_pair == self.plan.len() {
            self.close();
        }
        let depth = self.depth.remove(&di).unwrap_or_default();
        let depth_us = self.scan.depth_us[di];
        let (colour_us, colour) = match cj {
            Some(j) => (
                // On the depth's clock: the colour-depth interval is then only what remains
                // after the streams' offset (tracking samples the colour by it).
                self.scan
                    .colour_us
                    .as_ref()
                    .map_or(depth_us as i64, |c| c[j] as i64 + self.colour_offset_us),
                self.colour.remove(&j).unwrap_or_default(),
            ),
            None => (depth_us as i64, vec![MID_GREY; depth.len() * 3]),
        };
        Ok(Some((depth_us, colour_us, depth, colour)))
    }

    /// Closes the device (streams first) and then gives the file back.
    fn close(&mut self) {
        self.capture = None;
        self.lease = None;
    }

    /// Reads the next frame of either stream, keeping it if a pair needs it.
    fn read_one(&mut self) -> Result<()> {
        let path = self.path.clone();
        let in_file = |e: Error| Error::file(&path, e.to_string());
        let colour_total = self.scan.colour_us.as_ref().map_or(0, Vec::len);
        let Some(capture) = &self.capture else {
            return Err(Error::file(&path, "the recording was already closed"));
        };
        let streams = capture.streams(
            self.depth_read < self.scan.depth_us.len(),
            self.colour_read < colour_total,
        );
        let handles: Vec<&Stream> = streams.iter().map(|(s, _)| *s).collect();
        let index = wait_for_any(&handles, FILE_WAIT_MS).map_err(in_file)?;
        let Some(i) = index else {
            return Err(Error::file(
                &path,
                format!(
                    "the recording ended early on its second read ({} of {} depth and {} of {colour_total} colour frames)",
                    self.depth_read,
                    self.scan.depth_us.len(),
                    self.colour_read
                ),
            ));
        };
        let frame = handles[i].read_frame().map_err(in_file)?;
        let (seq, expected) = match streams[i].1 {
            SensorType::Depth => (self.depth_read, self.scan.depth_us[self.depth_read]),
            _ => (
                self.colour_read,
                self.scan
                    .colour_us
                    .as_ref()
                    .map_or(0, |c| c[self.colour_read]),
            ),
        };
        let name = streams[i].1.name();
        if frame.timestamp_us() != expected {
            return Err(Error::file(
                &path,
                format!(
                    "the recording played differently on its second read: {name} frame {seq} has timestamp {} us, first {expected} us",
                    frame.timestamp_us()
                ),
            ));
        }
        match streams[i].1 {
            SensorType::Depth => {
                if self.depth_needed[seq] {
                    let d = capture.depth_metres(&frame).map_err(in_file)?;
                    self.depth.insert(seq, d);
                }
                self.depth_read += 1;
            }
            _ => {
                if self.colour_needed[seq] {
                    let c = capture.colour_rgb(&frame).map_err(in_file)?;
                    self.colour.insert(seq, c);
                }
                self.colour_read += 1;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_falls_back_to_offset_pairing() {
        let d: Vec<u64> = (0..10).map(|i| 50_000 + i * 100_000).collect();
        let c: Vec<u64> = (0..10).map(|i| i * 100_000).collect();
        let (plan, stats, offset_us) = plan_pairs(&d, Some(&c));
        assert_eq!(plan.len(), 10);
        assert_eq!(stats.paired, 10);
        assert_eq!(stats.unpaired_depth + stats.unpaired_colour, 0);
        // The offset that moves the colour onto the depth's clock.
        assert_eq!(offset_us, 50_000);
        // Streams that pair as they are keep their timestamps.
        assert_eq!(plan_pairs(&d, Some(&d)).2, 0);
        let (plan, stats, _) = plan_pairs(&d, None);
        assert_eq!(plan.len(), 10);
        assert_eq!(
            (stats.paired, stats.unpaired_depth, stats.colour),
            (0, 10, 0)
        );
    }
}
