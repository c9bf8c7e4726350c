//! Stage 1, `source`: uploads a frame's depth (f32 metres) and colour (RGBA8) to the GPU, and
//! registers a colour taken through a distorting lens to the depth's pinhole camera
//! (`glsl/source_undistort.comp`).

use std::sync::Arc;

use crate::abi::source::UndistortPush;
use crate::camera::{Distortion, Intrinsics};
use crate::capture::Capture;
use crate::error::{Error, Result};
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;

crate::push_constants!(UndistortPush {
    intrinsics,
    k1_k2_p1_p2,
    k3,
    width,
    height
});

/// The uploaded frame: device buffers and their staging twins.
pub struct Source {
    width: u32,
    height: u32,
    undistort: Kernel,
    depth_upload: Buffer<f32>,
    colour_upload: Buffer<u32>,
    /// The colour as the lens took it, before [`Source::record`] registers it.
    colour_raw: Buffer<u32>,
    /// Raw depth in metres (0 = missing), row-major, on the device.
    pub depth: Buffer<f32>,
    /// sRGB colour as RGBA8 (r in the low byte), on the device, registered to the depth's
    /// pinhole camera.
    pub colour: Buffer<u32>,
}

impl Source {
    /// Buffers for `width` x `height` frames.
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> Result<Self> {
        let n = (width * height) as usize;
        Ok(Source {
            width,
            height,
            undistort: Kernel::new(
                ctx,
                "source_undistort",
                spirv!("source_undistort"),
                &[Binding::Texels, Binding::Buffer, Binding::Buffer],
                Push::of::<UndistortPush>(),
                &[],
            )?,
            depth_upload: Buffer::new(ctx, "source.depth.upload", n, Memory::Upload)?,
            colour_upload: Buffer::new(ctx, "source.colour.upload", n, Memory::Upload)?,
            colour_raw: Buffer::new(ctx, "source.colour.raw", n, Memory::Device)?.with_texels()?,
            depth: Buffer::new(ctx, "source.depth", n, Memory::Device)?.with_texels()?,
            colour: Buffer::new(ctx, "source.colour", n, Memory::Device)?.with_texels()?,
        })
    }

    /// Writes `frame` into the staging buffers (host side; before the frame's submit).
    pub fn upload(&mut self, frame: &Capture) -> Result<()> {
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

    /// Records the upload under the `source` scope. With `distortion` (the colour camera's
    /// lens, against the pinhole `k`), the colour is resampled to the pinhole and the depth
    /// the colour camera did not see is cleared.
    pub fn record(&self, rec: &mut Recorder, k: &Intrinsics, distortion: Option<&Distortion>) {
        rec.scope("source", |rec| {
            rec.copy(&self.depth_upload, &self.depth);
            let Some(d) = distortion else {
                rec.copy(&self.colour_upload, &self.colour);
                return;
            };
            rec.copy(&self.colour_upload, &self.colour_raw);
            let push = UndistortPush {
                intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
                k1_k2_p1_p2: [d.k1 as f32, d.k2 as f32, d.p1 as f32, d.p2 as f32],
                k3: d.k3 as f32,
                width: self.width,
                height: self.height,
            };
            rec.dispatch(
                &self.undistort,
                &[&self.colour_raw.texels(), &self.colour, &self.depth],
                &push,
                self.undistort.groups_for(self.width, self.height),
            );
        });
    }
}
