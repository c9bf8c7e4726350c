//! The TUM RGB-D reader (`--input tum:DIR`): rgb.txt and depth.txt associated as TUM's
//! `associate.py` does, 16-bit depth PNGs, intrinsics by DESIGN.md's rule, ground truth from
//! `groundtruth.txt` when present.

use std::path::{Path, PathBuf};

use super::files;
use super::pairing::associate;
use super::trajectory::Trajectory;
use super::{FrameSource, PairingStats};
use crate::camera::{Distortion, Intrinsics};
use crate::capture::Capture;
use crate::config::SourceConfig;
use crate::error::{Error, Result};

/// Largest gap between two ground-truth samples to interpolate across, in seconds.
const MAX_GROUND_TRUTH_GAP: f64 = 0.1;

/// One line of rgb.txt or depth.txt: timestamp (s) and a path relative to the folder.
#[derive(Clone, Debug)]
pub struct ListEntry {
    pub timestamp: f64,
    pub file: String,
}

/// Reads a TUM list file (`timestamp filename` per line, `#` comments; a regular file of at
/// most [`files::MAX_LIST_BYTES`]). Every filename must stay inside the folder: relative, with
/// no `..` (TUM's lists are relative to their folder).
pub fn read_list(path: &Path) -> Result<Vec<ListEntry>> {
    let text = files::read_text(path, files::MAX_LIST_BYTES, "a TUM list")?;
    let mut out = Vec::new();
    let mut lines = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(t), Some(f)) = (parts.next(), parts.next()) else {
            return Err(Error::file(
                path,
                format!("line {}: expected 'timestamp filename'", n + 1),
            ));
        };
        if !files::stays_inside(Path::new(f)) {
            return Err(Error::file(
                path,
                format!(
                    "line {}: '{f}' leaves the folder; expected a path relative to it, without '..'",
                    n + 1
                ),
            ));
        }
        let timestamp: f64 = t
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| {
                Error::file(path, format!("line {}: '{t}' is not a timestamp", n + 1))
            })?;
        out.push(ListEntry {
            timestamp,
            file: f.to_string(),
        });
        lines.push(n + 1);
    }
    // Each timestamp once: a repeated one would make two frames of one instant.
    let mut order: Vec<usize> = (0..out.len()).collect();
    order.sort_by(|&a, &b| out[a].timestamp.total_cmp(&out[b].timestamp));
    if let Some(w) = order
        .windows(2)
        .find(|w| out[w[0]].timestamp == out[w[1]].timestamp)
    {
        let (a, b) = (w[0].min(w[1]), w[0].max(w[1]));
        return Err(Error::file(
            path,
            format!(
                "lines {} and {} have the same timestamp {}; expected each timestamp once",
                lines[a], lines[b], out[a].timestamp
            ),
        ));
    }
    Ok(out)
}

/// A TUM camera preset: its intrinsics and its colour camera's lens distortion (TUM's
/// published calibration of the freiburg1/2/3 Kinects; freiburg3's images are already
/// undistorted).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preset {
    pub name: &'static str,
    pub intrinsics: Intrinsics,
    pub colour_distortion: Option<Distortion>,
}

/// The image size the TUM presets were calibrated at.
pub const PRESET_SIZE: (u32, u32) = (640, 480);

/// The TUM presets by folder name (DESIGN.md, intrinsics rule 3).
pub fn preset_for(dir: &Path) -> Option<Preset> {
    let name = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    let name = name.file_name()?.to_string_lossy().to_lowercase();
    let has = |keys: &[&str]| keys.iter().any(|k| name.contains(k));
    let preset = |name, [fx, fy, cx, cy]: [f64; 4], d| Preset {
        name,
        intrinsics: Intrinsics { fx, fy, cx, cy },
        colour_distortion: Distortion::from_coefficients(d),
    };
    if has(&["freiburg1", "fr1"]) {
        Some(preset(
            "freiburg1",
            [517.3, 516.5, 318.6, 255.3],
            [0.2624, -0.9531, -0.0054, 0.0026, 1.1633],
        ))
    } else if has(&["freiburg2", "fr2"]) {
        Some(preset(
            "freiburg2",
            [520.9, 521.0, 325.1, 249.7],
            [0.2312, -0.7849, -0.0033, -0.0001, 0.9172],
        ))
    } else if has(&["freiburg3", "fr3"]) {
        Some(preset("freiburg3", [535.4, 539.2, 320.1, 247.6], [0.0; 5]))
    } else {
        None
    }
}

/// Reads `intrinsics.txt` (`fx fy cx cy` on one line).
pub fn read_intrinsics_file(path: &Path) -> Result<Intrinsics> {
    let text = files::read_text(path, files::MAX_SMALL_BYTES, "intrinsics")?;
    let line = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .unwrap_or("");
    Intrinsics::parse(line).map_err(|e| Error::file(path, format!("expected 'fx fy cx cy': {e}")))
}

/// Reads a 16-bit depth PNG (at most [`files::MAX_IMAGE_SIDE`] a side) into metres (`scale` units per metre; 0 stays 0 = missing).
pub fn read_depth_png(path: &Path, scale: f64) -> Result<(u32, u32, Vec<f32>)> {
    let img = files::read_image(path, "depth PNG")?;
    let (w, h) = (img.width(), img.height());
    let raw = match img {
        image::DynamicImage::ImageLuma16(i) => i.into_raw(),
        other => {
            return Err(Error::file(
                path,
                format!(
                    "expected a 16-bit single-channel depth PNG, got {:?}",
                    other.color()
                ),
            ))
        }
    };
    let k = (1.0 / scale) as f32;
    Ok((w, h, raw.into_iter().map(|d| d as f32 * k).collect()))
}

/// Reads a colour image (PNG or JPEG) as RGB8.
pub fn read_colour(path: &Path) -> Result<(u32, u32, Vec<u8>)> {
    let img = files::read_image(path, "colour image")?;
    let rgb = img.into_rgb8();
    Ok((rgb.width(), rgb.height(), rgb.into_raw()))
}

/// A TUM RGB-D sequence.
pub struct TumSource {
    dir: PathBuf,
    pairs: Vec<(ListEntry, ListEntry)>,
    stats: PairingStats,
    intrinsics: Intrinsics,
    colour_distortion: Option<Distortion>,
    depth_scale: f64,
    size: (u32, u32),
    ground_truth: Option<Trajectory>,
    next: usize,
}

impl TumSource {
    /// Opens `dir`. `intrinsics` is the user's `--intrinsics`, which wins over the folder's.
    pub fn open(
        dir: &Path,
        cfg: &SourceConfig,
        intrinsics: Option<Intrinsics>,
    ) -> Result<TumSource> {
        if !dir.is_dir() {
            return Err(Error::file(
                dir,
                "no such TUM folder (expected rgb.txt, depth.txt, rgb/ and depth/)",
            ));
        }
        let rgb = read_list(&dir.join("rgb.txt"))?;
        let depth = read_list(&dir.join("depth.txt"))?;
        let td: Vec<f64> = depth.iter().map(|e| e.timestamp).collect();
        let tc: Vec<f64> = rgb.iter().map(|e| e.timestamp).collect();
        let matched = associate(&td, &tc, cfg.max_pair_dt);
        let stats = PairingStats {
            depth: depth.len(),
            colour: rgb.len(),
            paired: matched.len(),
            unpaired_depth: depth.len() - matched.len(),
            unpaired_colour: rgb.len() - matched.len(),
        };
        if matched.is_empty() {
            return Err(Error::file(
                dir,
                format!(
                    "empty sequence: no depth/colour pairs within {} ms ({} depth, {} colour frames listed)",
                    cfg.max_pair_dt * 1e3,
                    depth.len(),
                    rgb.len()
                ),
            ));
        }
        let pairs: Vec<(ListEntry, ListEntry)> = matched
            .iter()
            .map(|&(d, c)| (depth[d].clone(), rgb[c].clone()))
            .collect();
        // The lens distortion comes with the preset it was calibrated for (the config's
        // `source.colour_distortion` wins over it, in the engine).
        let first = dir.join(&pairs[0].0.file);
        let (w, h, _) = read_depth_png(&first, cfg.depth_scale)?;
        let (intrinsics, colour_distortion) = match intrinsics {
            Some(k) => (k, None),
            None if dir.join("intrinsics.txt").exists() => {
                (read_intrinsics_file(&dir.join("intrinsics.txt"))?, None)
            }
            None => match preset_for(dir) {
                Some(p) if (w, h) != PRESET_SIZE => {
                    return Err(Error::file(
                        &first,
                        format!(
                            "image is {w}x{h}, but the folder's name gives TUM's {} calibration, \
                             made at {}x{}; give --intrinsics or intrinsics.txt",
                            p.name, PRESET_SIZE.0, PRESET_SIZE.1
                        ),
                    ));
                }
                Some(p) => {
                    log::info!(
                        "{}: {} intrinsics from the folder name",
                        dir.display(),
                        p.name
                    );
                    (p.intrinsics, p.colour_distortion)
                }
                None => {
                    log::warn!(
                        "{}: no --intrinsics, intrinsics.txt or freiburg preset; using the Kinect v1 default 525 525 319.5 239.5",
                        dir.display()
                    );
                    (Intrinsics::KINECT_V1, None)
                }
            },
        };
        let gt_path = dir.join("groundtruth.txt");
        let ground_truth = if gt_path.exists() {
            Some(Trajectory::read(&gt_path)?)
        } else {
            None
        };
        Ok(TumSource {
            dir: dir.to_path_buf(),
            pairs,
            stats,
            intrinsics,
            colour_distortion,
            depth_scale: cfg.depth_scale,
            size: (w, h),
            ground_truth,
            next: 0,
        })
    }
}

impl FrameSource for TumSource {
    fn describe(&self) -> String {
        format!("tum:{}", self.dir.display())
    }

    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn colour_distortion(&self) -> Option<Distortion> {
        self.colour_distortion
    }

    fn len(&self) -> Option<usize> {
        Some(self.pairs.len())
    }

    fn pairing(&self) -> PairingStats {
        self.stats
    }

    fn next_frame(&mut self) -> Result<Option<Capture>> {
        let Some((d, c)) = self.pairs.get(self.next) else {
            return Ok(None);
        };
        let index = self.next;
        self.next += 1;
        let depth_path = self.dir.join(&d.file);
        let colour_path = self.dir.join(&c.file);
        let (w, h, depth) = read_depth_png(&depth_path, self.depth_scale)?;
        let expect = |path: &Path, got: (u32, u32)| -> Result<()> {
            if got != self.size {
                return Err(Error::file(
                    path,
                    format!(
                        "image is {}x{}, expected {}x{} like the first depth image {}",
                        got.0, got.1, self.size.0, self.size.1, self.pairs[0].0.file
                    ),
                ));
            }
            Ok(())
        };
        expect(&depth_path, (w, h))?;
        let (cw, ch, colour) = read_colour(&colour_path)?;
        expect(&colour_path, (cw, ch))?;
        let ground_truth = self
            .ground_truth
            .as_ref()
            .and_then(|g| g.at(d.timestamp, MAX_GROUND_TRUTH_GAP));
        Ok(Some(Capture {
            index,
            timestamp: d.timestamp,
            colour_timestamp: c.timestamp,
            width: w,
            height: h,
            depth,
            colour,
            intrinsics: self.intrinsics,
            colour_distortion: self.colour_distortion,
            ground_truth,
        }))
    }
}
