//! The plot of `arlight eval --plot`: a small rasteriser (lines, dots, rectangles) and a 5x7
//! font, so that a PNG needs no plotting crate.

use std::path::Path;

use glam::DVec3;
use image::{Rgb, RgbImage};

use super::{run_evaluation, EvalReport, Evaluation, MAX_MATCH_DT};
use crate::error::{Error, Result};
use crate::io::trajectory::Trajectory;

/// The plot's size in pixels.
pub const PLOT_WIDTH: u32 = 1200;
/// The plot's size in pixels.
pub const PLOT_HEIGHT: u32 = 800;

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];
const GREY: [u8; 3] = [150, 150, 150];
/// Ground truth.
pub const GT_COLOUR: [u8; 3] = [31, 119, 180];
/// The aligned estimate.
pub const EST_COLOUR: [u8; 3] = [255, 127, 14];
/// The ATE curve.
pub const ATE_COLOUR: [u8; 3] = [214, 39, 40];

/// Writes a PNG of [`PLOT_WIDTH`] x [`PLOT_HEIGHT`] pixels to `path`: a top view (x right, z
/// up) and a side view (x right, y up) of the ground truth (blue) and of the rigidly aligned
/// estimate (orange), each at equal scale on both axes and labelled with its ranges in metres,
/// and below them the ATE residual (red, metres) over time since the first matched frame
/// (seconds), with its RMSE as a grey line. `report` supplies the figures in the title.
pub fn plot(est: &Trajectory, gt: &Trajectory, report: &EvalReport, path: &Path) -> Result<()> {
    let mut evaluation = run_evaluation(est, gt)?;
    evaluation.report = *report;
    draw(est, gt, &evaluation, path)
}

/// A rectangle of pixels: x0..x1, y0..y1 (exclusive ends).
#[derive(Clone, Copy)]
struct Rect {
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
}

impl Rect {
    fn w(&self) -> f64 {
        (self.x1 - self.x0) as f64
    }
    fn h(&self) -> f64 {
        (self.y1 - self.y0) as f64
    }
}

struct Canvas {
    img: RgbImage,
    /// Scratch coverage, one per pixel, for the polyline being drawn.
    cover: Vec<f32>,
}

impl Canvas {
    fn new(w: u32, h: u32) -> Canvas {
        Canvas {
            img: RgbImage::from_pixel(w, h, Rgb(WHITE)),
            cover: vec![0.0; (w * h) as usize],
        }
    }

    fn blend(&mut self, x: i64, y: i64, colour: [u8; 3], alpha: f32) {
        if x < 0 || y < 0 || x >= self.img.width() as i64 || y >= self.img.height() as i64 {
            return;
        }
        let p = self.img.get_pixel_mut(x as u32, y as u32);
        for (dst, &src) in p.0.iter_mut().zip(&colour) {
            let v = *dst as f32 * (1.0 - alpha) + src as f32 * alpha;
            *dst = v.round().clamp(0.0, 255.0) as u8;
        }
    }

    fn fill(&mut self, r: Rect, colour: [u8; 3]) {
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                self.blend(x, y, colour, 1.0);
            }
        }
    }

    /// A one-pixel rectangle outline.
    fn frame(&mut self, r: Rect, colour: [u8; 3]) {
        for x in r.x0..r.x1 {
            self.blend(x, r.y0, colour, 1.0);
            self.blend(x, r.y1 - 1, colour, 1.0);
        }
        for y in r.y0..r.y1 {
            self.blend(r.x0, y, colour, 1.0);
            self.blend(r.x1 - 1, y, colour, 1.0);
        }
    }

    /// An anti-aliased polyline of half-width `radius` pixels through `points` (pixel
    /// coordinates, pixel centres at +0.5), clipped to `clip`. Overlapping segments do not
    /// darken each other: coverage is the maximum over the segments.
    fn polyline(&mut self, points: &[(f64, f64)], radius: f64, colour: [u8; 3], clip: Rect) {
        if points.is_empty() {
            return;
        }
        let width = self.img.width() as i64;
        let (mut bx0, mut by0, mut bx1, mut by1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        let segments: Vec<((f64, f64), (f64, f64))> = if points.len() == 1 {
            vec![(points[0], points[0])]
        } else {
            points.windows(2).map(|w| (w[0], w[1])).collect()
        };
        for ((ax, ay), (bx, by)) in segments {
            let pad = radius + 1.0;
            let x0 = ((ax.min(bx) - pad).floor() as i64).max(clip.x0);
            let x1 = ((ax.max(bx) + pad).ceil() as i64).min(clip.x1);
            let y0 = ((ay.min(by) - pad).floor() as i64).max(clip.y0);
            let y1 = ((ay.max(by) + pad).ceil() as i64).min(clip.y1);
            let (dx, dy) = (bx - ax, by - ay);
            let len2 = dx * dx + dy * dy;
            for y in y0..y1 {
                for x in x0..x1 {
                    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                    let s = if len2 > 0.0 {
                        (((px - ax) * dx + (py - ay) * dy) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let d = ((px - ax - s * dx).powi(2) + (py - ay - s * dy).powi(2)).sqrt();
                    let c = (radius + 0.5 - d).clamp(0.0, 1.0) as f32;
                    if c > 0.0 {
                        let k = (y * width + x) as usize;
                        self.cover[k] = self.cover[k].max(c);
                    }
                }
            }
            if x0 < x1 && y0 < y1 {
                bx0 = bx0.min(x0);
                by0 = by0.min(y0);
                bx1 = bx1.max(x1);
                by1 = by1.max(y1);
            }
        }
        for y in by0.max(0)..by1 {
            for x in bx0.max(0)..bx1 {
                let k = (y * width + x) as usize;
                let c = self.cover[k];
                if c > 0.0 {
                    self.blend(x, y, colour, c);
                    self.cover[k] = 0.0;
                }
            }
        }
    }

    /// Text in the 5x7 font at `scale` pixels per font pixel; (x, y) is the top left.
    fn text(&mut self, x: i64, y: i64, s: &str, scale: i64, colour: [u8; 3]) {
        let mut cx = x;
        for ch in s.chars() {
            let rows = glyph(ch.to_ascii_uppercase());
            for (r, bits) in rows.iter().enumerate() {
                for c in 0..5 {
                    if bits & (0x10 >> c) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.blend(
                                    cx + c * scale + dx,
                                    y + r as i64 * scale + dy,
                                    colour,
                                    1.0,
                                );
                            }
                        }
                    }
                }
            }
            cx += 6 * scale;
        }
    }
}

/// The width in pixels of `s` in the 5x7 font at `scale`.
fn text_width(s: &str, scale: i64) -> i64 {
    s.chars().count() as i64 * 6 * scale - scale
}

/// 5x7 glyphs, one byte per row, bit 4 the leftmost column. Unknown characters are blank.
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        _ => [0; 7],
    }
}

/// Draws the two trajectories' (u, v) projections into `r` at one scale for both axes.
fn trajectory_panel(
    canvas: &mut Canvas,
    r: Rect,
    title: &str,
    axes: (&str, &str),
    gt: &[(f64, f64)],
    est: &[(f64, f64)],
) {
    canvas.frame(r, BLACK);
    canvas.text(r.x0, r.y0 - 22, title, 2, BLACK);
    let all = gt.iter().chain(est);
    let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(u, v) in all {
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    if u0 > u1 {
        return;
    }
    let margin = 12.0;
    let (du, dv) = ((u1 - u0).max(1e-6), (v1 - v0).max(1e-6));
    let scale = ((r.w() - 2.0 * margin) / du).min((r.h() - 2.0 * margin) / dv);
    let (cu, cv) = (0.5 * (u0 + u1), 0.5 * (v0 + v1));
    let (cx, cy) = (r.x0 as f64 + 0.5 * r.w(), r.y0 as f64 + 0.5 * r.h());
    let map = |&(u, v): &(f64, f64)| (cx + (u - cu) * scale, cy - (v - cv) * scale);
    // The visible ranges of both axes, for the labels.
    let (vu0, vu1) = (cu - 0.5 * r.w() / scale, cu + 0.5 * r.w() / scale);
    let (vv0, vv1) = (cv - 0.5 * r.h() / scale, cv + 0.5 * r.h() / scale);
    let gt_px: Vec<(f64, f64)> = gt.iter().map(map).collect();
    let est_px: Vec<(f64, f64)> = est.iter().map(map).collect();
    let inner = Rect {
        x0: r.x0 + 1,
        y0: r.y0 + 1,
        x1: r.x1 - 1,
        y1: r.y1 - 1,
    };
    canvas.polyline(&gt_px, 1.5, GT_COLOUR, inner);
    canvas.polyline(&est_px, 1.0, EST_COLOUR, inner);
    // Start markers.
    if let Some(&p) = gt_px.first() {
        canvas.polyline(&[p], 4.0, GT_COLOUR, inner);
    }
    if let Some(&p) = est_px.first() {
        canvas.polyline(&[p], 2.5, EST_COLOUR, inner);
    }
    let lo = format!("{vu0:.3}");
    let hi = format!("{vu1:.3}");
    canvas.text(r.x0, r.y1 + 6, &lo, 2, BLACK);
    canvas.text(r.x1 - text_width(&hi, 2), r.y1 + 6, &hi, 2, BLACK);
    let label = format!("{} (M)", axes.0);
    canvas.text(
        (r.x0 + r.x1) / 2 - text_width(&label, 2) / 2,
        r.y1 + 6,
        &label,
        2,
        BLACK,
    );
    let top = format!("{}={vv1:.3}", axes.1);
    let bottom = format!("{}={vv0:.3}", axes.1);
    canvas.text(r.x0 + 6, r.y0 + 6, &top, 1, GREY);
    canvas.text(r.x0 + 6, r.y1 - 14, &bottom, 1, GREY);
}

pub(super) fn draw(
    est: &Trajectory,
    gt: &Trajectory,
    evaluation: &Evaluation,
    path: &Path,
) -> Result<()> {
    let mut canvas = Canvas::new(PLOT_WIDTH, PLOT_HEIGHT);
    let report = &evaluation.report;
    let t_align = evaluation.alignment;

    // The aligned estimate (every pose) and the ground truth over the estimate's time span.
    let est_pos: Vec<DVec3> = est
        .poses
        .iter()
        .map(|p| t_align.transform_point3(p.w_axis.truncate()))
        .collect();
    let (t0, t1) = (
        est.stamps[0] - MAX_MATCH_DT,
        est.stamps[est.len() - 1] + MAX_MATCH_DT,
    );
    let gt_pos: Vec<DVec3> = gt
        .stamps
        .iter()
        .zip(&gt.poses)
        .filter(|(t, _)| **t >= t0 && **t <= t1)
        .map(|(_, p)| p.w_axis.truncate())
        .collect();

    // Title and legend.
    let title = format!(
        "ATE RMSE {:.4} M   RPE {:.2} S: {:.4} M {:.3} DEG   MATCHED {}/{}",
        report.ate.rmse,
        report.rpe_1s.interval_s,
        report.rpe_1s.trans_rmse,
        report.rpe_1s.rot_rmse_deg,
        report.matched,
        report.frames
    );
    canvas.text(20, 12, &title, 2, BLACK);
    let lx = PLOT_WIDTH as i64 - 330;
    canvas.fill(
        Rect {
            x0: lx,
            y0: 12,
            x1: lx + 28,
            y1: 26,
        },
        GT_COLOUR,
    );
    canvas.text(lx + 34, 12, "GT", 2, BLACK);
    canvas.fill(
        Rect {
            x0: lx + 80,
            y0: 12,
            x1: lx + 108,
            y1: 26,
        },
        EST_COLOUR,
    );
    canvas.text(lx + 114, 12, "EST (ALIGNED)", 2, BLACK);

    let top = Rect {
        x0: 40,
        y0: 70,
        x1: 580,
        y1: 490,
    };
    let side = Rect {
        x0: 640,
        y0: 70,
        x1: 1180,
        y1: 490,
    };
    let xz = |p: &DVec3| (p.x, p.z);
    let xy = |p: &DVec3| (p.x, p.y);
    trajectory_panel(
        &mut canvas,
        top,
        "TOP VIEW (X, Z)",
        ("X", "Z"),
        &gt_pos.iter().map(xz).collect::<Vec<_>>(),
        &est_pos.iter().map(xz).collect::<Vec<_>>(),
    );
    trajectory_panel(
        &mut canvas,
        side,
        "SIDE VIEW (X, Y)",
        ("X", "Y"),
        &gt_pos.iter().map(xy).collect::<Vec<_>>(),
        &est_pos.iter().map(xy).collect::<Vec<_>>(),
    );

    // ATE over time.
    let r = Rect {
        x0: 40,
        y0: 560,
        x1: 1180,
        y1: 760,
    };
    canvas.frame(r, BLACK);
    canvas.text(r.x0, r.y0 - 22, "ATE (M) OVER TIME (S)", 2, BLACK);
    let times: Vec<f64> = evaluation
        .matches
        .iter()
        .map(|&(i, _)| est.stamps[i])
        .collect();
    let (ts, te) = (times[0], times[times.len() - 1]);
    let dt = (te - ts).max(1e-6);
    let emax = report
        .ate
        .max
        .max(evaluation.errors.iter().cloned().fold(0.0, f64::max));
    let emax = if emax > 0.0 { emax * 1.1 } else { 1e-3 };
    let margin = 8.0;
    let map = |t: f64, e: f64| {
        (
            r.x0 as f64 + margin + (t - ts) / dt * (r.w() - 2.0 * margin),
            r.y1 as f64 - margin - e / emax * (r.h() - 2.0 * margin),
        )
    };
    let inner = Rect {
        x0: r.x0 + 1,
        y0: r.y0 + 1,
        x1: r.x1 - 1,
        y1: r.y1 - 1,
    };
    // RMSE as a dashed grey line.
    let (_, yr) = map(ts, report.ate.rmse);
    let mut x = r.x0 as f64 + margin;
    while x < r.x1 as f64 - margin {
        canvas.polyline(
            &[(x, yr), ((x + 8.0).min(r.x1 as f64 - margin), yr)],
            0.5,
            GREY,
            inner,
        );
        x += 14.0;
    }
    let curve: Vec<(f64, f64)> = times
        .iter()
        .zip(&evaluation.errors)
        .map(|(&t, &e)| map(t, e))
        .collect();
    canvas.polyline(&curve, 1.0, ATE_COLOUR, inner);
    canvas.text(r.x0 + 6, r.y0 + 6, &format!("{emax:.4}"), 1, GREY);
    canvas.text(r.x0 + 6, r.y1 - 14, "0", 1, GREY);
    let rmse_label = format!("RMSE {:.4}", report.ate.rmse);
    canvas.text(
        r.x1 - 8 - text_width(&rmse_label, 1),
        (yr as i64 - 12).max(r.y0 + 4),
        &rmse_label,
        1,
        GREY,
    );
    canvas.text(r.x0, r.y1 + 6, "0", 2, BLACK);
    let end = format!("{dt:.2}");
    canvas.text(r.x1 - text_width(&end, 2), r.y1 + 6, &end, 2, BLACK);

    canvas
        .img
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("cannot write the plot: {e}")))
}
