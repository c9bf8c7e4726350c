//! Stage 4, `tracking`: projective point-to-plane ICP plus a photometric term, of the current
//! frame against the model (the accumulated depth and intensity at the model camera), coarse to
//! fine. Per level, `glsl/tracking_compact.comp` lists the usable pixels once; each
//! Gauss-Newton iteration is one submit (made by `frame.rs`, driven by [`Solve`]): `glsl/tracking_associate.comp` forms the terms per
//! workgroup over that list, `glsl/tracking_reduce.comp` sums them (deterministically), and
//! the host solves the 6x6 system in f64.

use std::sync::Arc;

use glam::DMat4;

mod anderson;
mod solve;
mod state;
mod system;

pub use anderson::Anderson;
pub use solve::{Iteration, Solve};
pub use state::{
    colour_from_depth, Begin, ColourWarp, PoseState, TrackingHealth, TrackingResult, TrackingState,
};
pub use system::System;

use crate::abi::tracking::{ColourPush, TrackingPush, TERMS};
use crate::camera::{level_intrinsics, Intrinsics};
use crate::config::TrackingConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;
use crate::stages::maps::{MapLevel, MapSet};

crate::push_constants!(TrackingPush {
    t_mc,
    intrinsics,
    colour,
    width,
    height,
    rows,
    colour_scale
});

crate::push_constants!(ColourPush { rot, t, warp });

/// Pixels of the list each associate invocation sums, and of the image each compact
/// invocation looks at (their specialization constant; at most 32, the compact kernel's bit
/// mask). Measured on lavapipe, one 640x480 iteration over the list (tum_fr3_teddy_48): 16
/// pixels 5.6 ms, 32 pixels 4.9 ms; 32 still gives 10 workgroups on the 160x120 level.
pub const PIXELS_PER_THREAD: u32 = 32;
/// Invocations per associate workgroup.
const LOCAL: u32 = 64;

/// The specialization constants of the tracking kernels (`glsl/common/tracking.glsl`): the
/// pixels per invocation, then the configuration, fixed for a run.
fn specialization(cfg: &TrackingConfig) -> Vec<(u32, u32)> {
    let floats = [
        cfg.max_distance,
        cfg.max_angle_deg.to_radians().cos(),
        cfg.huber_k,
        cfg.photometric_weight,
        cfg.photometric_huber,
        cfg.depth_min,
        cfg.depth_max,
    ];
    let mut s = vec![(0, PIXELS_PER_THREAD)];
    s.extend((1..).zip(floats.map(f32::to_bits)));
    s.push((8, u32::from(cfg.depth_noise)));
    s
}

/// The specialization of the associate kernel, with or without the cross information (its
/// constant 9, `CROSS`).
fn associate_specialization(cfg: &TrackingConfig, cross: bool) -> Vec<(u32, u32)> {
    let mut s = specialization(cfg);
    s.push((9, u32::from(cross)));
    s
}

/// The pyramid levels tracking runs: those that the frame, the model and the iteration
/// counts all have.
fn levels_of(frame: &MapSet, model: &MapSet, cfg: &TrackingConfig) -> usize {
    frame
        .levels
        .len()
        .min(model.levels.len())
        .min(cfg.iterations.len())
}

/// Workgroups of the associate kernel over `pixels` pixels.
pub fn associate_groups(pixels: u32) -> u32 {
    pixels.div_ceil(PIXELS_PER_THREAD * LOCAL)
}

/// The tracking stage: kernels, the reduction buffers, and the pose state between frames.
pub struct Tracking {
    compact: Kernel,
    associate: Kernel,
    /// The associate kernel that also sums the cross information (`CROSS`).
    associate_cross: Kernel,
    reduce: Kernel,
    /// The current level's usable pixels, per associate block (`glsl/tracking_compact.comp`).
    list: Buffer<u32>,
    /// Per block: (usable pixels, pixels in range without a normal).
    counts: Buffer<[u32; 2]>,
    partials: Buffer<f32>,
    system: Buffer<f32>,
    system_read: Buffer<f32>,
    cfg: TrackingConfig,
    /// The pose state between frames.
    pub state: PoseState,
}

impl Tracking {
    /// Creates the kernels and buffers for `width` x `height` frames.
    pub fn new(ctx: &Arc<Context>, cfg: &TrackingConfig, width: u32, height: u32) -> Result<Self> {
        let (b, t) = (Binding::Buffer, Binding::Texels);
        let push = Push::of::<TrackingPush>;
        let spec = specialization(cfg);
        let rows = associate_groups(width * height) as usize;
        let block = (PIXELS_PER_THREAD * LOCAL) as usize;
        Ok(Tracking {
            compact: Kernel::new(
                ctx,
                "tracking_compact",
                spirv!("tracking_compact"),
                &[t, t, b, b],
                push(),
                &spec,
            )?
            .with_local_size([LOCAL, 1, 1])?,
            associate: Kernel::new(
                ctx,
                "tracking_associate",
                spirv!("tracking_associate"),
                &[t, t, t, t, t, t, t, b, b],
                push(),
                &associate_specialization(cfg, false),
            )?
            .with_local_size([LOCAL, 1, 1])?,
            associate_cross: Kernel::new(
                ctx,
                "tracking_associate",
                spirv!("tracking_associate"),
                &[t, t, t, t, t, t, t, b, b],
                push(),
                &associate_specialization(cfg, true),
            )?
            .with_local_size([LOCAL, 1, 1])?,
            reduce: Kernel::new(
                ctx,
                "tracking_reduce",
                spirv!("tracking_reduce"),
                &[b, b],
                push(),
                &spec[1..], // no PIXELS_PER_THREAD (constant 0) in the reduction
            )?
            .with_local_size([LOCAL, 1, 1])?,
            list: Buffer::new(ctx, "tracking.list", rows * block, Memory::Device)?.with_texels()?,
            counts: Buffer::new(ctx, "tracking.counts", rows, Memory::Device)?,
            partials: Buffer::new(ctx, "tracking.partials", rows * TERMS, Memory::Device)?,
            system: Buffer::new(ctx, "tracking.system", TERMS, Memory::Device)?,
            system_read: Buffer::new(ctx, "tracking.system.read", TERMS, Memory::Readback)?,
            cfg: cfg.clone(),
            state: PoseState::default(),
        })
    }

    /// Records the list of `frame`'s usable pixels that the following
    /// [`Tracking::record_system`]s of this level read. `k` is the level's intrinsics.
    pub fn record_compact(&self, rec: &mut Recorder, frame: &MapLevel, k: &Intrinsics) {
        let push = TrackingPush::new(&DMat4::IDENTITY, None, k, frame.width, frame.height);
        rec.dispatch(
            &self.compact,
            &[
                &frame.depth.texels(),
                &frame.normal.texels(),
                &self.list,
                &self.counts,
            ],
            &push,
            [associate_groups(frame.width * frame.height), 1, 1],
        );
    }

    /// Records one associate + reduce of `frame` against `model` at `t_mc` into the system
    /// buffer, and its copy to the host. With `colour`, the frame's intensity (its colour's,
    /// taken at another time) is sampled where that warp moves each point; with `cross`, the
    /// system holds the cross information too ([`System::x`], else zero). The level's
    /// [`Tracking::record_compact`] must come first.
    #[allow(clippy::too_many_arguments)]
    pub fn record_system(
        &self,
        rec: &mut Recorder,
        frame: &MapLevel,
        model: &MapLevel,
        t_mc: &DMat4,
        colour: Option<&ColourWarp>,
        k: &Intrinsics,
        cross: bool,
    ) {
        let mut push = TrackingPush::new(t_mc, colour, k, frame.width, frame.height);
        let groups = associate_groups(frame.width * frame.height);
        push.rows = groups;
        rec.dispatch(
            if cross {
                &self.associate_cross
            } else {
                &self.associate
            },
            &[
                &frame.depth.texels(),
                &frame.normal.texels(),
                &frame.intensity.texels(),
                &model.depth.texels(),
                &model.normal.texels(),
                &model.intensity.texels(),
                &self.list.texels(),
                &self.counts,
                &self.partials,
            ],
            &push,
            [groups, 1, 1],
        );
        rec.dispatch(
            &self.reduce,
            &[&self.partials, &self.system],
            &push,
            [1, 1, 1],
        );
        rec.copy(&self.system, &self.system_read);
    }

    /// The system of the last completed [`Tracking::record_system`] submit.
    pub fn read_system(&self) -> Result<System> {
        let t: Vec<f64> = self.system_read.read()?.iter().map(|&v| v as f64).collect();
        Ok(System::from_terms(&t))
    }

    /// Begins tracking the frame taken at `timestamp` against the model (see
    /// [`PoseState::begin`]).
    pub fn begin(
        &mut self,
        frame: &MapSet,
        model: &MapSet,
        timestamp: f64,
        colour_dt: Option<f64>,
    ) -> Begin {
        let levels = levels_of(frame, model, &self.cfg);
        self.state.begin(timestamp, colour_dt, levels, &self.cfg)
    }

    /// Records Gauss-Newton iteration `it` of `frame` against `model` (`k`: full-size
    /// intrinsics): the level's pixel list first when it is the level's first iteration, then
    /// its system.
    pub fn record_iteration(
        &self,
        rec: &mut Recorder,
        it: &Iteration,
        frame: &MapSet,
        model: &MapSet,
        k: &Intrinsics,
    ) {
        let kl = level_intrinsics(k, it.level as u32);
        let (f, m) = (&frame.levels[it.level], &model.levels[it.level]);
        if it.first {
            self.record_compact(rec, f, &kl);
        }
        self.record_system(rec, f, m, &it.t_mc, it.colour.as_ref(), &kl, it.cross);
    }

    /// Ends the frame taken at `timestamp` with its finished `solve` (see
    /// [`PoseState::finish`]).
    pub fn finish(&mut self, solve: &Solve, timestamp: f64) -> TrackingResult {
        self.state.finish(solve, timestamp, &self.cfg)
    }
}

impl TrackingPush {
    /// The push constants for level `k`, `width` x `height`, at `t_mc` (current -> model
    /// camera), with the frame's colour warp when its colour was taken at another time.
    pub fn new(
        t_mc: &DMat4,
        colour: Option<&ColourWarp>,
        k: &Intrinsics,
        width: u32,
        height: u32,
    ) -> Self {
        TrackingPush {
            t_mc: t_mc.as_mat4().to_cols_array(),
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            colour: ColourPush::new(colour.map(|c| &c.from_depth)),
            width,
            height,
            rows: 0,
            colour_scale: colour.map_or(0.0, |c| c.scale as f32),
        }
    }
}
