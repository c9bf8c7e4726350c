//! PNG writers: false-colour depth.

use std::path::Path;

use crate::abi::envbox::{cube_face, cube_texel, FACES};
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

/// Writes `width` x `height` packed sRGB8 pixels (RGBA8, r in the low byte, as the GPU
/// stages' colour buffers; alpha dropped) as an RGB PNG: the `stereo/` and `views/` images.
pub fn write_packed(path: &Path, width: u32, height: u32, pixels: &[u32]) -> Result<()> {
    if pixels.len() != (width as usize) * (height as usize) {
        return Err(Error::Internal(format!(
            "{}: {} pixels for a {width}x{height} image",
            path.display(),
            pixels.len()
        )));
    }
    let rgb: Vec<u8> = pixels
        .iter()
        .flat_map(|&c| [c as u8, (c >> 8) as u8, (c >> 16) as u8])
        .collect();
    let img = image::RgbImage::from_raw(width, height, rgb)
        .ok_or_else(|| Error::Internal(format!("{}: bad image size", path.display())))?;
    write_rgb(path, &img)
}

/// Linear to sRGB 8-bit (IEC 61966-2-1).
pub fn linear_to_srgb8(c: f32) -> u8 {
    (crate::abi::colour::linear_to_srgb(c) * 255.0).round() as u8
}

/// Writes an environment box into `dir`: per face `<face>_colour.png` (sRGB),
/// `<face>_distance.png` (16-bit, millimetres, 0 = never observed) and `<face>_coverage.png`
/// (observations, clamped to 255), and `preview.png`, a cross of the six faces seen from the
/// centre (the ceiling above, the floor below) with each light ringed in red.
/// `lights` are unit directions from the centre.
pub fn write_envbox(
    dir: &Path,
    texels: &[[f32; 4]],
    counts: &[u32],
    face_size: u32,
    lights: &[glam::Vec3],
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
    let n = face_size as usize;
    for (f, name) in FACES.iter().enumerate() {
        let mut colour = image::RgbImage::new(face_size, face_size);
        let mut distance =
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(face_size, face_size);
        let mut coverage = image::GrayImage::new(face_size, face_size);
        for j in 0..n {
            for i in 0..n {
                let t = (f * n + j) * n + i;
                if counts[t] == 0 {
                    continue;
                }
                let c = texels[t];
                colour.put_pixel(
                    i as u32,
                    j as u32,
                    image::Rgb([
                        linear_to_srgb8(c[0]),
                        linear_to_srgb8(c[1]),
                        linear_to_srgb8(c[2]),
                    ]),
                );
                distance.put_pixel(
                    i as u32,
                    j as u32,
                    image::Luma([(c[3] * 1000.0).round().clamp(1.0, 65535.0) as u16]),
                );
                coverage.put_pixel(i as u32, j as u32, image::Luma([counts[t].min(255) as u8]));
            }
        }
        write_rgb(&dir.join(format!("{name}_colour.png")), &colour)?;
        let p = dir.join(format!("{name}_distance.png"));
        distance
            .save(&p)
            .map_err(|e| Error::file(&p, format!("cannot write PNG: {e}")))?;
        let p = dir.join(format!("{name}_coverage.png"));
        coverage
            .save(&p)
            .map_err(|e| Error::file(&p, format!("cannot write PNG: {e}")))?;
    }
    // The cross: (column, row, forward, right, down) of each cell, in world axes (y down).
    use glam::Vec3 as V;
    let cells = [
        (1u32, 0u32, V::NEG_Y, V::X, V::Z),
        (0, 1, V::NEG_X, V::Z, V::Y),
        (1, 1, V::Z, V::X, V::Y),
        (2, 1, V::X, V::NEG_Z, V::Y),
        (3, 1, V::NEG_Z, V::NEG_X, V::Y),
        (1, 2, V::Y, V::X, V::NEG_Z),
    ];
    let p = 256u32;
    let mut preview = image::RgbImage::new(4 * p, 3 * p);
    for &(cx, cy, fwd, right, down) in &cells {
        for y in 0..p {
            for x in 0..p {
                let a = (x as f32 + 0.5) / p as f32 * 2.0 - 1.0;
                let b = (y as f32 + 0.5) / p as f32 * 2.0 - 1.0;
                let (face, uv) = cube_face(fwd + right * a + down * b);
                let (i, j) = cube_texel(uv, face_size);
                let t = (face * n + j as usize) * n + i as usize;
                let c = texels[t];
                let rgb = if counts[t] == 0 {
                    [40, 0, 40]
                } else {
                    [
                        linear_to_srgb8(c[0]),
                        linear_to_srgb8(c[1]),
                        linear_to_srgb8(c[2]),
                    ]
                };
                preview.put_pixel(cx * p + x, cy * p + y, image::Rgb(rgb));
            }
        }
    }
    for l in lights {
        let Some(&(cx, cy, fwd, right, down)) = cells
            .iter()
            .max_by(|a, b| a.2.dot(*l).total_cmp(&b.2.dot(*l)))
        else {
            continue;
        };
        let depth = fwd.dot(*l);
        if depth <= 0.0 {
            continue;
        }
        let (a, b) = (right.dot(*l) / depth, down.dot(*l) / depth);
        let (px, py) = (
            (cx * p) as f32 + (a + 1.0) * 0.5 * p as f32,
            (cy * p) as f32 + (b + 1.0) * 0.5 * p as f32,
        );
        for k in 0..64 {
            let phi = k as f32 / 64.0 * std::f32::consts::TAU;
            for r in [5.0f32, 6.0] {
                let (x, y) = ((px + r * phi.cos()) as i64, (py + r * phi.sin()) as i64);
                if x >= 0 && y >= 0 && (x as u32) < preview.width() && (y as u32) < preview.height()
                {
                    preview.put_pixel(x as u32, y as u32, image::Rgb([255, 0, 0]));
                }
            }
        }
    }
    write_rgb(&dir.join("preview.png"), &preview)
}
