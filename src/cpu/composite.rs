//! CPU reference of `composite` (f64): the shadowed background and the object layer over it.

use crate::abi::colour::unpack_rgb8;

/// sRGB-encoded (0..1) to linear, in f64.
fn to_linear(c: f64) -> f64 {
    if c > 0.04045 {
        ((c + 0.055) / 1.055).powf(2.4)
    } else {
        c / 12.92
    }
}

/// Linear to packed sRGB8, in f64.
fn pack(linear: [f64; 3]) -> u32 {
    let b = linear.map(|c| {
        let c = c.clamp(0.0, 1.0);
        let s = if c > 0.003_130_8 {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        } else {
            c * 12.92
        };
        (s * 255.0).round() as u32
    });
    b[0] | (b[1] << 8) | (b[2] << 16) | 0xff00_0000
}

/// The shadowed background and the composite of one pixel: `camera` packed sRGB8, `factor`
/// the shadow factor, `layer` premultiplied linear RGB and coverage.
pub fn composite_pixel(camera: u32, factor: f32, layer: [f32; 4]) -> (u32, u32) {
    let f = factor as f64;
    let lin = unpack_rgb8(camera).map(|c| to_linear(c as f64) * f);
    let background = if factor == 1.0 { camera } else { pack(lin) };
    if layer[3] == 0.0 {
        return (background, background);
    }
    let a = layer[3] as f64;
    let out = [0, 1, 2].map(|c| lin[c] * (1.0 - a) + layer[c] as f64);
    (background, pack(out))
}

/// [`composite_pixel`] over whole images: (background, composite).
pub fn composite(camera: &[u32], factor: &[f32], layer: &[[f32; 4]]) -> (Vec<u32>, Vec<u32>) {
    camera
        .iter()
        .zip(factor)
        .zip(layer)
        .map(|((&c, &f), &l)| composite_pixel(c, f, l))
        .unzip()
}
