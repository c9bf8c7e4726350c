//! Stage 5, `accumulate`: eq. 1, the temporal depth (and intensity) map. The accumulated map
//! of the last frame is forward-warped into the current camera with a depth test
//! (`glsl/accumulate_warp.comp`) and merged per pixel with the new filtered depth
//! (`glsl/accumulate_merge.comp`), which takes the new intensity at the depth's time. The map
//! is the tracking's model. Its buffers are made once: memory stays constant over a run.

use std::sync::Arc;

use glam::DMat4;

use crate::abi::accumulate::{AccumulatePush, EMPTY};
use crate::abi::tracking::ColourPush;
use crate::camera::Intrinsics;
use crate::config::AccumulateConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;

crate::push_constants!(AccumulatePush {
    t_cm,
    intrinsics,
    width,
    height,
    delta,
    blend,
    colour
});

/// The accumulate stage: its kernels and the accumulated map (two copies, read and written in
/// turn).
pub struct Accumulate {
    warp: Kernel,
    merge: Kernel,
    cfg: AccumulateConfig,
    width: u32,
    height: u32,
    depth: [Buffer<f32>; 2],
    intensity: [Buffer<f32>; 2],
    current: usize,
    warp_depth: Buffer<u32>,
}

impl Accumulate {
    /// Creates the kernels and the map's buffers for `width` x `height` frames.
    pub fn new(
        ctx: &Arc<Context>,
        cfg: &AccumulateConfig,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        let (b, t) = (Binding::Buffer, Binding::Texels);
        let push = Push::of::<AccumulatePush>;
        let n = (width * height) as usize;
        let buf = |name: &str| Buffer::<f32>::new(ctx, name, n, Memory::Device)?.with_texels();
        Ok(Accumulate {
            warp: Kernel::new(
                ctx,
                "accumulate_warp",
                spirv!("accumulate_warp"),
                &[t, t, b],
                push(),
                &[],
            )?,
            merge: Kernel::new(
                ctx,
                "accumulate_merge",
                spirv!("accumulate_merge"),
                &[t, t, t, t, b, b],
                push(),
                &[],
            )?,
            cfg: cfg.clone(),
            width,
            height,
            depth: [buf("accumulate.depth.0")?, buf("accumulate.depth.1")?],
            intensity: [
                buf("accumulate.intensity.0")?,
                buf("accumulate.intensity.1")?,
            ],
            current: 0,
            warp_depth: Buffer::new(ctx, "accumulate.warp_depth", n, Memory::Device)?
                .with_texels()?,
        })
    }

    /// The accumulated depth (metres, 0 = missing) at the model camera.
    pub fn depth(&self) -> &Buffer<f32> {
        &self.depth[self.current]
    }

    /// The accumulated intensity (0..1) at the model camera.
    pub fn intensity(&self) -> &Buffer<f32> {
        &self.intensity[self.current]
    }

    /// Records eq. 1: warps the map by `motion` = (`t_cm`, `normal`): `t_cm` the model camera
    /// -> current camera transform, `normal` the map's normals (`maps`' packed normals of
    /// [`Accumulate::depth`]), and merges the new filtered `depth` and `intensity` into it.
    /// With `motion` `None`, the map starts anew from the new frame (the first frame, or a
    /// re-initialisation). With `colour_from_depth` (the new intensity's colour was taken at
    /// another time than its depth), the new intensity is sampled where that depth camera ->
    /// colour camera transform moves each point with depth.
    pub fn record(
        &mut self,
        rec: &mut Recorder,
        depth: &Buffer<f32>,
        intensity: &Buffer<f32>,
        motion: Option<(&DMat4, &Buffer<u32>)>,
        colour_from_depth: Option<&DMat4>,
        k: &Intrinsics,
    ) {
        let t_cm = motion.map(|m| m.0);
        let (w, h) = (self.width, self.height);
        let push = AccumulatePush {
            t_cm: t_cm
                .copied()
                .unwrap_or(DMat4::IDENTITY)
                .as_mat4()
                .to_cols_array(),
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            width: w,
            height: h,
            delta: self.cfg.delta,
            blend: self.cfg.blend,
            colour: ColourPush::new(colour_from_depth),
        };
        let grid = self.merge.groups_for(w, h);
        let (old, new) = (self.current, 1 - self.current);
        rec.scope("accumulate", |rec| {
            rec.fill(&self.warp_depth, EMPTY);
            if let Some((_, normal)) = motion {
                rec.dispatch(
                    &self.warp,
                    &[
                        &self.depth[old].texels(),
                        &normal.texels(),
                        &self.warp_depth,
                    ],
                    &push,
                    grid,
                );
            }
            rec.dispatch(
                &self.merge,
                &[
                    &depth.texels(),
                    &intensity.texels(),
                    &self.warp_depth.texels(),
                    &self.intensity[old].texels(),
                    &self.depth[new],
                    &self.intensity[new],
                ],
                &push,
                grid,
            );
        });
        self.current = new;
    }
}
