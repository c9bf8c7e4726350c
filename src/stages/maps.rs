//! Stage 3, `maps`: the intensity of the registered colour, a pyramid of depth and intensity
//! (2x2 blocks), and per level the normal map (camera frame), packed in one word per pixel
//! (`glsl/maps_*.comp`, `glsl/common/packing.glsl`). Tracking uses two sets: the current
//! frame's and the model's; it back-projects the depth and differentiates the intensity
//! itself, so there are no vertex or gradient maps.
//!
//! A frame's intensity stays at its colour's time: when that differs from the depth's,
//! tracking samples it through the camera's motion over the interval, and so does
//! `accumulate` when it merges it into the model.

use std::sync::Arc;

use crate::abi::maps::MapsPush;
use crate::camera::{level_intrinsics, level_size, Intrinsics};
use crate::config::MapsConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;

crate::push_constants!(MapsPush {
    intrinsics,
    width,
    height,
    src_width,
    src_height,
    range_cutoff,
    normal_step
});

/// One level of a [`MapSet`]: every map is `width` x `height`, row-major.
pub struct MapLevel {
    pub width: u32,
    pub height: u32,
    /// Depth, metres, 0 = missing.
    pub depth: Buffer<f32>,
    /// Intensity 0..1 (never missing).
    pub intensity: Buffer<f32>,
    /// Unit normals towards the camera, camera frame, as `abi::packing::pack_normal`; 0 where
    /// there is none.
    pub normal: Buffer<u32>,
}

/// The maps of one depth + intensity image at every pyramid level (level 0 = full size).
pub struct MapSet {
    pub levels: Vec<MapLevel>,
}

impl MapSet {
    /// Device buffers for `levels` levels of a `width` x `height` image. `name` prefixes the
    /// buffers' names.
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        width: u32,
        height: u32,
        levels: u32,
    ) -> Result<Self> {
        let levels = (0..levels)
            .map(|l| {
                let (w, h) = level_size(width, height, l);
                let n = (w * h) as usize;
                Ok(MapLevel {
                    width: w,
                    height: h,
                    depth: Buffer::new(ctx, &format!("{name}.{l}.depth"), n, Memory::Device)?
                        .with_texels()?,
                    intensity: Buffer::new(
                        ctx,
                        &format!("{name}.{l}.intensity"),
                        n,
                        Memory::Device,
                    )?
                    .with_texels()?,
                    normal: Buffer::new(ctx, &format!("{name}.{l}.normal"), n, Memory::Device)?
                        .with_texels()?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(MapSet { levels })
    }
}

/// The maps stage's kernels.
pub struct Maps {
    intensity: Kernel,
    pyramid: Kernel,
    normal: Kernel,
    cfg: MapsConfig,
}

impl Maps {
    /// Creates the stage's kernels.
    pub fn new(ctx: &Arc<Context>, cfg: &MapsConfig) -> Result<Self> {
        let push = Push::of::<MapsPush>;
        let (b, t) = (Binding::Buffer, Binding::Texels);
        let kernel = |name: &'static str, spirv: &[u8], bindings: &[Binding]| {
            Kernel::new(ctx, name, spirv, bindings, push(), &[])
        };
        Ok(Maps {
            intensity: kernel("maps_intensity", spirv!("maps_intensity"), &[b, b])?,
            pyramid: kernel("maps_pyramid", spirv!("maps_pyramid"), &[t, t, b, b])?,
            normal: kernel("maps_normal", spirv!("maps_normal"), &[t, b])?,
            cfg: cfg.clone(),
        })
    }

    /// Records the intensity (luma) of `colour` (sRGB RGBA8) into level 0 of `set`, pixel for
    /// pixel: at the colour's time.
    pub fn record_intensity(
        &self,
        rec: &mut Recorder,
        colour: &Buffer<u32>,
        set: &MapSet,
        k: &Intrinsics,
    ) {
        let l0 = &set.levels[0];
        let push = self.push(k, l0.width, l0.height, l0.width, l0.height);
        rec.dispatch(
            &self.intensity,
            &[colour, &l0.intensity],
            &push,
            // Four pixels per invocation.
            self.intensity
                .groups_for((l0.width * l0.height).div_ceil(4), 1),
        );
    }

    /// Records the pyramid and every level's normal map of `set`, whose
    /// level 0 depth and intensity are filled. `k` is the camera's full-size intrinsics.
    pub fn record(&self, rec: &mut Recorder, set: &MapSet, k: &Intrinsics) {
        self.record_levels(rec, set, k, 0);
    }

    /// As `record`, the normal maps from level `first_normal` on only (the levels below it
    /// already hold the normals of their depth).
    pub fn record_levels(
        &self,
        rec: &mut Recorder,
        set: &MapSet,
        k: &Intrinsics,
        first_normal: usize,
    ) {
        self.record_pyramid(rec, set, k, set.levels.len());
        for (l, lv) in set.levels.iter().enumerate().skip(first_normal) {
            self.record_normal(rec, lv, &level_intrinsics(k, l as u32));
        }
    }

    /// Records the normal map of one level from its depth; `k` is that level's intrinsics.
    pub fn record_normal(&self, rec: &mut Recorder, level: &MapLevel, k: &Intrinsics) {
        let (w, h) = (level.width, level.height);
        rec.dispatch(
            &self.normal,
            &[&level.depth.texels(), &level.normal],
            &self.push(k, w, h, w, h),
            self.normal.groups_for(w.div_ceil(4), h),
        );
    }

    /// Records the pyramid of `set` (depth and intensity of its levels 1 to `levels - 1`),
    /// whose level 0 depth and intensity are filled.
    pub fn record_pyramid(&self, rec: &mut Recorder, set: &MapSet, k: &Intrinsics, levels: usize) {
        for l in 1..levels.min(set.levels.len()) {
            let (src, dst) = (&set.levels[l - 1], &set.levels[l]);
            let push = self.push(
                &level_intrinsics(k, l as u32),
                dst.width,
                dst.height,
                src.width,
                src.height,
            );
            rec.dispatch(
                &self.pyramid,
                &[
                    &src.depth.texels(),
                    &src.intensity.texels(),
                    &dst.depth,
                    &dst.intensity,
                ],
                &push,
                self.pyramid.groups_for(dst.width.div_ceil(4), dst.height),
            );
        }
    }

    fn push(
        &self,
        k: &Intrinsics,
        width: u32,
        height: u32,
        src_width: u32,
        src_height: u32,
    ) -> MapsPush {
        MapsPush {
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            width,
            height,
            src_width,
            src_height,
            range_cutoff: 3.0 * self.cfg.sigma_range,
            normal_step: self.cfg.normal_step as i32,
        }
    }
}
