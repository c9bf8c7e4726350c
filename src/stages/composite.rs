//! Stage 10, `composite`: the camera image darkened by the shadow factor (the shadowed
//! background, kept for `views`), then the object layer over it by its coverage
//! (`glsl/composite.comp`, one pass per pixel).

use std::sync::Arc;

use crate::abi::composite::CompositePush;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;

crate::push_constants!(CompositePush { width, height });

/// The composite stage: its kernel and its two images (packed sRGB8, as the camera's).
pub struct Composite {
    kernel: Kernel,
    width: u32,
    height: u32,
    /// The camera image times the shadow factor, without objects.
    pub background: Buffer<u32>,
    /// The augmented camera image.
    pub image: Buffer<u32>,
}

impl Composite {
    /// Creates the kernel and the images for `width` x `height` frames.
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> Result<Self> {
        let (b, t) = (Binding::Buffer, Binding::Texels);
        let n = (width * height) as usize;
        Ok(Composite {
            kernel: Kernel::new(
                ctx,
                "composite",
                spirv!("composite"),
                &[t, t, t, b, b],
                Push::of::<CompositePush>(),
                &[],
            )?,
            width,
            height,
            background: Buffer::new(ctx, "composite.background", n, Memory::Device)?
                .with_texels()?,
            image: Buffer::new(ctx, "composite.image", n, Memory::Device)?.with_texels()?,
        })
    }

    /// Records the composite of `camera` (packed sRGB8), shadowed by `factor` (1: untouched),
    /// and the objects' `layer` (premultiplied linear RGB and coverage per pixel).
    pub fn record(
        &self,
        rec: &mut Recorder,
        camera: &Buffer<u32>,
        factor: &Buffer<f32>,
        layer: &Buffer<[f32; 4]>,
    ) {
        let (w, h) = (self.width, self.height);
        let push = CompositePush {
            width: w,
            height: h,
        };
        let groups = self.kernel.groups_for(w * h, 1);
        rec.scope("composite", |rec| {
            rec.dispatch(
                &self.kernel,
                &[
                    &camera.texels(),
                    &factor.texels(),
                    &layer.texels(),
                    &self.background,
                    &self.image,
                ],
                &push,
                groups,
            );
        });
    }
}
