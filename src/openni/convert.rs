//! Pixel conversion of OpenNI2 frames: depth to metres, colour to RGB8.

use super::{PixelFormat, VideoFrame};
use crate::error::{Error, Result};

/// The depth formats arlight converts, preferred first.
pub const DEPTH_FORMATS: [PixelFormat; 2] = [PixelFormat::Depth1Mm, PixelFormat::Depth100Um];

/// The colour formats arlight converts, preferred first.
pub const COLOUR_FORMATS: [PixelFormat; 5] = [
    PixelFormat::Rgb888,
    PixelFormat::Yuyv,
    PixelFormat::Yuv422,
    PixelFormat::Jpeg,
    PixelFormat::Gray8,
];

/// Whether arlight can convert this depth format to metres (`DEPTH_1_MM`, `DEPTH_100_UM`); the
/// raw disparity formats (`SHIFT_9_2`, `SHIFT_9_3`) and everything else are an error saying so.
pub fn check_depth_format(format: PixelFormat) -> Result<()> {
    match format {
        PixelFormat::Depth1Mm | PixelFormat::Depth100Um => Ok(()),
        PixelFormat::Shift9_2 | PixelFormat::Shift9_3 => Err(Error::input(format!(
            "OpenNI2 depth arrives as {} (raw disparity), which arlight cannot convert to metres; \
             expected DEPTH_1_MM or DEPTH_100_UM",
            format.name()
        ))),
        other => Err(Error::input(format!(
            "OpenNI2 depth arrives as {}; expected DEPTH_1_MM or DEPTH_100_UM",
            other.name()
        ))),
    }
}

/// Whether arlight can convert this colour format to RGB8 (one of [`COLOUR_FORMATS`]).
pub fn check_colour_format(format: PixelFormat) -> Result<()> {
    if COLOUR_FORMATS.contains(&format) {
        Ok(())
    } else {
        Err(Error::input(format!(
            "OpenNI2 colour arrives as {}; expected RGB888, YUYV, YUV422, JPEG or GRAY8",
            format.name()
        )))
    }
}

/// Refuses a frame of no pixels (a recording with a corrupted video mode delivers them).
fn check_frame_size(width: u32, height: u32, what: &str) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::input(format!(
            "OpenNI2 {what} frame is {width}x{height}; expected a frame with pixels"
        )));
    }
    Ok(())
}

/// Checks that a frame holds `width` x `height` pixels of `bpp` bytes, and returns its stride.
fn frame_layout(
    frame: &VideoFrame<'_>,
    width: u32,
    height: u32,
    bpp: usize,
    what: &str,
) -> Result<usize> {
    check_frame_size(frame.width(), frame.height(), what)?;
    if frame.width() != width || frame.height() != height {
        return Err(Error::input(format!(
            "OpenNI2 {what} frame is {}x{}, expected {width}x{height}",
            frame.width(),
            frame.height()
        )));
    }
    let row = width as usize * bpp;
    let stride = if frame.stride() == 0 {
        row
    } else {
        frame.stride()
    };
    let needed = if height == 0 {
        0
    } else {
        stride * (height as usize - 1) + row
    };
    if stride < row || frame.data().len() < needed {
        return Err(Error::input(format!(
            "OpenNI2 {what} frame holds {} bytes (stride {stride}), too few for {width}x{height}",
            frame.data().len()
        )));
    }
    Ok(stride)
}

/// A depth frame in metres, row-major, flipped horizontally when `flip` (0 = missing). The
/// frame must be `width` x `height`.
pub fn depth_to_metres(
    frame: &VideoFrame<'_>,
    width: u32,
    height: u32,
    flip: bool,
) -> Result<Vec<f32>> {
    let scale = match frame.format() {
        PixelFormat::Depth1Mm => 0.001f32,
        PixelFormat::Depth100Um => 0.0001f32,
        other => return check_depth_format(other).map(|()| Vec::new()),
    };
    let stride = frame_layout(frame, width, height, 2, "depth")?;
    let (w, h) = (width as usize, height as usize);
    let data = frame.data();
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        let row = &data[y * stride..y * stride + 2 * w];
        let dst = &mut out[y * w..(y + 1) * w];
        for x in 0..w {
            let v = u16::from_le_bytes([row[2 * x], row[2 * x + 1]]);
            let xo = if flip { w - 1 - x } else { x };
            dst[xo] = v as f32 * scale;
        }
    }
    Ok(out)
}

/// RGB8 at `width` x `height` (nearest-pixel resampled if the frame's size differs), flipped
/// horizontally when `flip`.
pub fn colour_to_rgb(
    frame: &VideoFrame<'_>,
    width: u32,
    height: u32,
    flip: bool,
) -> Result<Vec<u8>> {
    let (fw, fh) = (frame.width(), frame.height());
    check_frame_size(fw, fh, "colour")?;
    check_frame_size(width, height, "depth")?;
    let (w, h) = (fw as usize, fh as usize);
    let rgb: Vec<u8> = match frame.format() {
        PixelFormat::Rgb888 => {
            let stride = frame_layout(frame, fw, fh, 3, "colour")?;
            let data = frame.data();
            let mut out = Vec::with_capacity(w * h * 3);
            for y in 0..h {
                out.extend_from_slice(&data[y * stride..y * stride + 3 * w]);
            }
            out
        }
        PixelFormat::Gray8 => {
            let stride = frame_layout(frame, fw, fh, 1, "colour")?;
            let data = frame.data();
            let mut out = Vec::with_capacity(w * h * 3);
            for y in 0..h {
                for &g in &data[y * stride..y * stride + w] {
                    out.extend_from_slice(&[g, g, g]);
                }
            }
            out
        }
        f @ (PixelFormat::Yuv422 | PixelFormat::Yuyv) => {
            let stride = frame_layout(frame, fw, fh, 2, "colour")?;
            let data = frame.data();
            // Byte offsets of y1, u, y2, v in each 4-byte pair of pixels.
            let (y1, u, y2, v) = if f == PixelFormat::Yuyv {
                (0, 1, 2, 3)
            } else {
                (1, 0, 3, 2)
            };
            let mut out = Vec::with_capacity(w * h * 3);
            for y in 0..h {
                let row = &data[y * stride..y * stride + 2 * w];
                for x in 0..w {
                    let pair = &row[(x / 2) * 4..];
                    let luma = if x % 2 == 0 {
                        pair[y1]
                    } else {
                        pair.get(y2).copied().unwrap_or(pair[y1])
                    };
                    let (cu, cv) = (
                        pair.get(u).copied().unwrap_or(128),
                        pair.get(v).copied().unwrap_or(128),
                    );
                    out.extend_from_slice(&yuv_to_rgb(luma, cu, cv));
                }
            }
            out
        }
        PixelFormat::Jpeg => {
            let img = image::load_from_memory_with_format(frame.data(), image::ImageFormat::Jpeg)
                .map_err(|e| {
                    Error::input(format!("OpenNI2 colour frame is not a valid JPEG: {e}"))
                })?
                .into_rgb8();
            if img.width() != fw || img.height() != fh {
                return Err(Error::input(format!(
                    "OpenNI2 colour JPEG is {}x{}, the frame says {fw}x{fh}",
                    img.width(),
                    img.height()
                )));
            }
            img.into_raw()
        }
        other => return check_colour_format(other).map(|()| Vec::new()),
    };
    let (ow, oh) = (width as usize, height as usize);
    let mut out = vec![0u8; ow * oh * 3];
    for y in 0..oh {
        let sy = if oh == h { y } else { y * h / oh };
        for x in 0..ow {
            let sx = if ow == w { x } else { x * w / ow };
            let xo = if flip { ow - 1 - x } else { x };
            let s = (sy * w + sx) * 3;
            out[(y * ow + xo) * 3..(y * ow + xo) * 3 + 3].copy_from_slice(&rgb[s..s + 3]);
        }
    }
    Ok(out)
}

/// BT.601 full-range YUV to RGB.
fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let (y, u, v) = (y as f32, u as f32 - 128.0, v as f32 - 128.0);
    let c = |x: f32| x.round().clamp(0.0, 255.0) as u8;
    [
        c(y + 1.402 * v),
        c(y - 0.344_136 * u - 0.714_136 * v),
        c(y + 1.772 * u),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuv_grey_is_grey() {
        assert_eq!(yuv_to_rgb(100, 128, 128), [100, 100, 100]);
        assert_eq!(yuv_to_rgb(255, 128, 128), [255, 255, 255]);
    }

    #[test]
    fn frames_without_pixels_are_refused() {
        assert!(check_frame_size(0, 480, "colour").is_err());
        assert!(check_frame_size(640, 0, "colour").is_err());
        assert!(check_frame_size(640, 480, "colour").is_ok());
    }

    #[test]
    fn shift_formats_are_refused() {
        let e = check_depth_format(PixelFormat::Shift9_2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("SHIFT_9_2") && e.contains("DEPTH_1_MM"), "{e}");
        assert!(check_depth_format(PixelFormat::Depth100Um).is_ok());
        assert!(check_colour_format(PixelFormat::Gray16).is_err());
    }
}
