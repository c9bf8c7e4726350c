//! Stage 2, `bilateral`: the missing-aware edge-preserving depth filter (`glsl/bilateral.comp`).

use std::sync::Arc;

use crate::abi::bilateral::BilateralPush;
use crate::config::BilateralConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Push, Recorder};
use crate::spirv;

/// Rows of the image filtered by one invocation of `glsl/bilateral.comp` (its constant 1): a
/// strip 8 pixels wide walked down with its window in registers, from 3 rows above it.
/// Measured on lavapipe (640x480, noisy): 64 rows 0.93 to 1.05x the time of 32 (the 3 rows
/// above a strip are read and paired again by each strip), 16 rows 1.07x.
const ROWS_PER_INVOCATION: u32 = 64;

/// Pixels of a row filtered by one invocation.
const PIXELS_PER_INVOCATION: u32 = 8;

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
    /// Creates the stage's kernel (the radius and the rows per invocation are specialization
    /// constants).
    pub fn new(ctx: &Arc<Context>, cfg: &BilateralConfig) -> Result<Self> {
        let kernel = Kernel::new(
            ctx,
            "bilateral",
            spirv!("bilateral"),
            &[Binding::Texels, Binding::Buffer],
            Push::of::<BilateralPush>(),
            &[(0, cfg.radius), (1, ROWS_PER_INVOCATION)],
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
        // exp(x) = exp2(x log2(e)): the shader calls exp2 (on lavapipe exp is exp2 after a
        // multiply by log2(e), here folded into the coefficients).
        let log2e = std::f32::consts::LOG2_E;
        let push = BilateralPush {
            width,
            height,
            space_coeff: -log2e / (2.0 * c.sigma_space * c.sigma_space),
            range_coeff: -log2e / (2.0 * c.sigma_range * c.sigma_range),
            range_cutoff: 3.0 * c.sigma_range,
        };
        rec.scope("bilateral", |rec| {
            rec.dispatch(
                &self.kernel,
                &[&raw.texels(), filtered],
                &push,
                self.kernel.groups_for(
                    width.div_ceil(PIXELS_PER_INVOCATION),
                    height.div_ceil(ROWS_PER_INVOCATION),
                ),
            );
        });
    }
}
