//! `arlight record`: writes any frame source as a TUM RGB-D folder.
//!
//! ```text
//! OUT/rgb/<ts>.png       8-bit sRGB colour
//! OUT/depth/<ts>.png     16-bit depth, 5000 units per metre, 0 = missing
//! OUT/rgb.txt            "# color images" header, then `timestamp rgb/<ts>.png` lines
//! OUT/depth.txt          "# depth maps" header, then `timestamp depth/<ts>.png` lines
//! OUT/intrinsics.txt     `fx fy cx cy` on one line (pixels of the depth image)
//! ```
//!
//! - `<ts>` is a timestamp in seconds with 6 decimals: the depth image's own in depth.txt, the
//!   colour image's own in rgb.txt, so that tracking can still sample each colour where the
//!   points were when it was taken (its time against the depth's). Only the source's pairs
//!   are written. A recording's pairs are TUM's associate.py's (greedy one-to-one on the
//!   smallest |dt|, under 20 ms), so a TUM reader pairs the written frames again exactly:
//!   every other candidate among them lost, in the source, to one of these pairs. A live
//!   sensor's pairs (each depth frame's nearest colour frame) pair again the same unless a
//!   colour frame is nearer to the next depth frame than to its own, which needs a dropped
//!   frame or uneven frame times. Depth timestamps must increase; colour ones may go back
//!   (two greedy pairs can cross) but not repeat.
//! - Depth beyond 65535 / 5000 = 13.107 m cannot be stored; it is written as 0 (missing) rather
//!   than clamped, which would invent a surface at 13.1 m. Negative or non-finite depth is
//!   written as 0 too.
//! - Each image is complete on disk before its line is appended, and the lists are flushed
//!   frame by frame, so an interrupted recording is a valid (shorter) TUM folder.

use std::collections::HashSet;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use super::FrameSource;
use crate::capture::Capture;
use crate::error::{Error, Result};

/// TUM's depth scale: PNG units per metre.
pub const DEPTH_SCALE: f64 = 5000.0;

/// Records up to `frames` frames (all when `None`) from `source` into the TUM folder `out`
/// (created if needed; it must not already hold a recording). Returns the number of frames
/// written.
pub fn record(source: &mut dyn FrameSource, out: &Path, frames: Option<usize>) -> Result<usize> {
    let depth_list = out.join("depth.txt");
    let rgb_list = out.join("rgb.txt");
    if depth_list.exists() || rgb_list.exists() {
        return Err(Error::file(
            out,
            "already holds a recording (depth.txt or rgb.txt); choose another --out",
        ));
    }
    for dir in [out.to_path_buf(), out.join("rgb"), out.join("depth")] {
        std::fs::create_dir_all(&dir)
            .map_err(|e| Error::file(&dir, format!("cannot create the folder: {e}")))?;
    }

    let k = source.intrinsics();
    let intrinsics_path = out.join("intrinsics.txt");
    std::fs::write(
        &intrinsics_path,
        format!("{} {} {} {}\n", k.fx, k.fy, k.cx, k.cy),
    )
    .map_err(|e| Error::file(&intrinsics_path, format!("cannot write: {e}")))?;

    let describe = source.describe();
    let mut rgb = List::create(&rgb_list, "color images", &describe)?;
    let mut depth = List::create(&depth_list, "depth maps", &describe)?;

    let mut written = 0usize;
    let mut last_depth: Option<String> = None;
    let mut colour_stamps = HashSet::new();
    while frames.is_none_or(|n| written < n) {
        let Some(frame) = source.next_frame()? else {
            break;
        };
        let depth_stamp = format!("{:.6}", frame.timestamp);
        let rgb_stamp = format!("{:.6}", frame.colour_timestamp);
        if let Some(last) = &last_depth {
            if depth_stamp.parse::<f64>().ok() <= last.parse::<f64>().ok() {
                return Err(Error::input(format!(
                    "{describe}: frame {} has depth timestamp {depth_stamp} s, not after the \
                     previous frame's {last} s; a TUM folder needs increasing timestamps",
                    frame.index
                )));
            }
        }
        // Greedy pairs can cross (a colour frame earlier than the previous pair's), which a
        // TUM reader pairs again the same; only a repeated stamp would overwrite an image.
        if !colour_stamps.insert(rgb_stamp.clone()) {
            return Err(Error::input(format!(
                "{describe}: frame {} has colour timestamp {rgb_stamp} s, as an earlier frame \
                 does; a TUM folder needs each timestamp once",
                frame.index
            )));
        }
        let depth_name = format!("depth/{depth_stamp}.png");
        let rgb_name = format!("rgb/{rgb_stamp}.png");
        write_depth_png(&out.join(&depth_name), &frame)?;
        write_rgb_png(&out.join(&rgb_name), &frame)?;
        rgb.line(&rgb_stamp, &rgb_name)?;
        depth.line(&depth_stamp, &depth_name)?;
        last_depth = Some(depth_stamp);
        written += 1;
    }
    log::info!(
        "recorded {written} frames from {describe} into {}",
        out.display()
    );
    Ok(written)
}

/// Depth in metres as 16-bit TUM units (see the module comment for what cannot be stored).
pub fn depth_to_tum(metres: f32) -> u16 {
    let units = (metres as f64 * DEPTH_SCALE).round();
    if units.is_finite() && units > 0.0 && units <= u16::MAX as f64 {
        units as u16
    } else {
        0
    }
}

/// The error for a frame whose buffer does not hold `width` x `height` values.
fn size_error(frame: &Capture, what: &str, len: usize) -> Error {
    Error::Internal(format!(
        "frame {} has {len} {what} for {}x{}",
        frame.index, frame.width, frame.height
    ))
}

fn write_depth_png(path: &Path, frame: &Capture) -> Result<()> {
    let pixels: Vec<u16> = frame.depth.iter().map(|&d| depth_to_tum(d)).collect();
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        frame.width,
        frame.height,
        pixels,
    )
    .ok_or_else(|| size_error(frame, "depth values", frame.depth.len()))?;
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("cannot write the depth PNG: {e}")))
}

fn write_rgb_png(path: &Path, frame: &Capture) -> Result<()> {
    let img = image::RgbImage::from_raw(frame.width, frame.height, frame.colour.clone())
        .ok_or_else(|| size_error(frame, "colour bytes", frame.colour.len()))?;
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("cannot write the colour PNG: {e}")))
}

/// A TUM list file (`rgb.txt`, `depth.txt`), flushed line by line.
struct List {
    path: std::path::PathBuf,
    file: BufWriter<File>,
}

impl List {
    fn create(path: &Path, what: &str, source: &str) -> Result<List> {
        let file =
            File::create(path).map_err(|e| Error::file(path, format!("cannot create: {e}")))?;
        let mut list = List {
            path: path.to_path_buf(),
            file: BufWriter::new(file),
        };
        list.write(&format!(
            "# {what}\n# recorded by arlight from {source}\n# timestamp filename\n"
        ))?;
        Ok(list)
    }

    fn line(&mut self, stamp: &str, name: &str) -> Result<()> {
        self.write(&format!("{stamp} {name}\n"))
    }

    fn write(&mut self, text: &str) -> Result<()> {
        self.file
            .write_all(text.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|e| Error::file(&self.path, format!("cannot write: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_units() {
        assert_eq!(depth_to_tum(0.0), 0);
        assert_eq!(depth_to_tum(2.869), 14345);
        assert_eq!(depth_to_tum(13.107), 65535);
        assert_eq!(depth_to_tum(13.2), 0);
        assert_eq!(depth_to_tum(-1.0), 0);
        assert_eq!(depth_to_tum(f32::NAN), 0);
    }
}
