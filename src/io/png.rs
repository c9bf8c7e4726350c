//! PNG writers: false-colour depth.

use std::path::Path;

use crate::error::{Error, Result};

/// The Turbo colormap (Mikhailov 2019, Google), polynomial approximation; `t` in [0, 1].
pub fn turbo(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) as f64;
    let r = 0.13572138
        + t * (4.61539260
            + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))));
    let g = 0.09140261
        + t * (2.19418839
            + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))));
    let b = 0.10667330
        + t * (12.64194608
            + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))));
    let q = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(r), q(g), q(b)]
}

/// Writes `maps` (depth in metres, each `width` x `height`) side by side in false colour:
/// near is blue, `max_m` and beyond is red, missing is black.
pub fn write_depth_side_by_side(
    path: &Path,
    maps: &[&[f32]],
    width: u32,
    height: u32,
    max_m: f32,
) -> Result<()> {
    let total_w = width * maps.len() as u32;
    let mut img = image::RgbImage::new(total_w, height);
    for (k, map) in maps.iter().enumerate() {
        for y in 0..height {
            for x in 0..width {
                let d = map[(y * width + x) as usize];
                let c = if d > 0.0 { turbo(d / max_m) } else { [0, 0, 0] };
                img.put_pixel(k as u32 * width + x, y, image::Rgb(c));
            }
        }
    }
    write_rgb(path, &img)
}

/// Writes an RGB image as PNG with fast compression.
pub fn write_rgb(path: &Path, img: &image::RgbImage) -> Result<()> {
    use image::ImageEncoder;
    let file = std::fs::File::create(path)
        .map_err(|e| Error::file(path, format!("cannot create: {e}")))?;
    let writer = std::io::BufWriter::new(file);
    image::codecs::png::PngEncoder::new_with_quality(
        writer,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| Error::file(path, format!("cannot write PNG: {e}")))
}
