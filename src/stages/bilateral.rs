//! Stage 2, `bilateral`: the missing-aware edge-preserving depth filter (`glsl/bilateral.comp`).

use std::sync::Arc;

use crate::abi::bilateral::BilateralPush;
use crate::config::BilateralConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Push, Recorder};
use crate::spirv;

crate::push_constants!(BilateralPush {
    width,
    height,
    space_coeff,
    range_coeff,
    range_cutoff
});

/// The bilateral stage.
pub struct Bilateral {
    kernel: Kernel,
    cfg: BilateralConfig,
}

impl Bilateral {
    /// Creates the stage's kernel (the radius is a specialization constant).
    pub fn new(ctx: &Arc<Context>, cfg: &BilateralConfig) -> Result<Self> {
        let kernel = Kernel::new(
            ctx,
            "bilateral",
            spirv!("bilateral"),
            &[Binding::Texels, Binding::Buffer],
            Push::of::<BilateralPush>(),
            &[(0, cfg.radius)],
        )?;
        Ok(Bilateral {
            kernel,
            cfg: cfg.clone(),
        })
    }

    /// Records the filter of `raw` into `filtered` (depth in metres, `width` x `height`).
    pub fn record(
        &self,
        rec: &mut Recorder,
        raw: &Buffer<f32>,
        filtered: &Buffer<f32>,
        width: u32,
        height: u32,
    ) {
        let c = &self.cfg;
        let push = BilateralPush {
            width,
            height,
            space_coeff: -1.0 / (2.0 * c.sigma_space * c.sigma_space),
            range_coeff: -1.0 / (2.0 * c.sigma_range * c.sigma_range),
            range_cutoff: 3.0 * c.sigma_range,
        };
        rec.scope("bilateral", |rec| {
            rec.dispatch(
                &self.kernel,
                &[&raw.texels(), filtered],
                &push,
                self.kernel.groups_for(width.div_ceil(4), height),
            );
        });
    }
}
