//! Stage 1, `source`: uploads a frame's depth (f32 metres) and colour (RGBA8) to the GPU.

use std::sync::Arc;

use crate::error::{Error, Result};
use crate::gpu::{Buffer, Context, Memory, Recorder};
use crate::io::Frame;

/// The uploaded frame: device buffers and their staging twins.
pub struct Source {
    width: u32,
    height: u32,
    depth_upload: Buffer<f32>,
    colour_upload: Buffer<u32>,
    /// Raw depth in metres (0 = missing), row-major, on the device.
    pub depth: Buffer<f32>,
    /// sRGB colour as RGBA8 (r in the low byte), on the device.
    pub colour: Buffer<u32>,
}

impl Source {
    /// Buffers for `width` x `height` frames.
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> Result<Self> {
        let n = (width * height) as usize;
        Ok(Source {
            width,
            height,
            depth_upload: Buffer::new(ctx, "source.depth.upload", n, Memory::Upload)?,
            colour_upload: Buffer::new(ctx, "source.colour.upload", n, Memory::Upload)?,
            depth: Buffer::new(ctx, "source.depth", n, Memory::Device)?.with_texels()?,
            colour: Buffer::new(ctx, "source.colour", n, Memory::Device)?.with_texels()?,
        })
    }

    /// Writes `frame` into the staging buffers (host side; before the frame's submit).
    pub fn stage(&mut self, frame: &Frame) -> Result<()> {
        let n = (self.width * self.height) as usize;
        if frame.width != self.width
            || frame.height != self.height
            || frame.depth.len() != n
            || frame.colour.len() != 3 * n
        {
            return Err(Error::input(format!(
                "frame {} is {}x{}, expected {}x{}",
                frame.index, frame.width, frame.height, self.width, self.height
            )));
        }
        self.depth_upload.write(&frame.depth)?;
        let packed: Vec<u32> = frame
            .colour
            .chunks_exact(3)
            .map(|c| c[0] as u32 | (c[1] as u32) << 8 | (c[2] as u32) << 16 | 0xff00_0000)
            .collect();
        self.colour_upload.write(&packed)
    }

    /// Records the upload under the `source` scope.
    pub fn record(&self, rec: &mut Recorder) {
        rec.scope("source", |rec| {
            rec.copy(&self.depth_upload, &self.depth);
            rec.copy(&self.colour_upload, &self.colour);
        });
    }
}
