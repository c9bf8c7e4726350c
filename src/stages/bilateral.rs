//! Stage 2, `bilateral`: the missing-aware edge-preserving depth filter (`glsl/bilateral.comp`).

use std::sync::Arc;

use crate::abi::bilateral::BilateralPush;
use crate::config::BilateralConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Push, Recorder};
use crate::spirv;

/// Rows of the image filtered by one invocation of `glsl/bilateral.comp` (its constant 1): a
/// strip 8 pixels wide walked down with its window in registers, from 3 rows above it (which
/// each strip reads and pairs again). Measured with `ci/bench/run` on lavapipe (2 cores,
/// quiet, runs alternated, ratio to OpenCV's bilateralFilter in the same run): 64 rows
/// 1.61-1.78x, 240 rows 1.47-1.58x, 480 rows 1.52-1.58x. 640x480 still gives 160 invocations.
const ROWS_PER_INVOCATION: u32 = 240;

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
