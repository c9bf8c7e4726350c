//! Stage 4, `tracking`: projective point-to-plane ICP plus a photometric term, of the current
//! frame against the model (the accumulated depth and intensity at the model camera), coarse to
//! fine. Per level, `glsl/tracking_compact.comp` lists the usable pixels once; each
//! Gauss-Newton iteration is one submit: `glsl/tracking_associate.comp` forms the terms per
//! workgroup over that list, `glsl/tracking_reduce.comp` sums them (deterministically), and
//! the host solves the 6x6 system in f64.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use glam::{DMat3, DMat4, DQuat, DVec3};

use crate::config::TrackingConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Profiler, Push, Recorder};
use crate::io::Intrinsics;
use crate::spirv;
use crate::stages::maps::{level_intrinsics, MapLevel, MapSet};

/// Twin of `TrackingPush` in `glsl/common/tracking.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct TrackingPush {
    pub t_mc: [f32; 16],
    pub intrinsics: [f32; 4],
    /// Where the frame's intensity is sampled.
    pub colour: ColourPush,
    pub width: u32,
    pub height: u32,
    pub rows: u32,
    /// [`ColourWarp::scale`].
    pub colour_scale: f32,
}

crate::push_constants!(TrackingPush {
    t_mc,
    intrinsics,
    colour,
    width,
    height,
    rows,
    colour_scale
});

/// How tracking samples a frame whose colour was taken at another time than its depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourWarp {
    /// The depth camera -> colour camera transform: the estimated motion (model camera ->
    /// current camera) scaled by `scale`, inverted ([`colour_from_depth`]).
    pub from_depth: DMat4,
    /// The colour's interval over the estimated motion's (signed): how the transform follows
    /// an update of the pose, for the Jacobian.
    pub scale: f64,
}

impl ColourWarp {
    /// The warp of a colour taken `colour_dt` seconds after the depth, when the estimated
    /// motion `t_mc` took `motion_dt` seconds; `None` when either interval is unknown or zero.
    /// A motion that is exactly none still gives a warp (the identity transform): the
    /// Jacobian's colour term does not vanish with the motion.
    pub fn new(t_mc: &DMat4, motion_dt: f64, colour_dt: f64) -> Option<Self> {
        let known = motion_dt > 0.0 && colour_dt.is_finite() && colour_dt != 0.0;
        known.then(|| {
            let scale = colour_dt / motion_dt;
            ColourWarp {
                from_depth: scale_motion(t_mc, scale).inverse(),
                scale,
            }
        })
    }
}

/// Floats in one reduced system (`TERMS` in `glsl/common/tracking.glsl`).
pub const TERMS: usize = 36;
/// Pixels of the list each associate invocation sums, and of the image each compact
/// invocation looks at (their specialization constant; at most 32, the compact kernel's bit
/// mask). Measured on lavapipe, one 640x480 iteration over the list (tum_fr3_teddy_48): 16
/// pixels 5.6 ms, 32 pixels 4.9 ms; 32 still gives 10 workgroups on the 160x120 level.
pub const PIXELS_PER_THREAD: u32 = 32;
/// Invocations per associate workgroup.
const LOCAL: u32 = 64;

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

/// A colour image's depth camera -> colour camera transform as push constants (the
/// `colour_rot`, `colour_t`, `warp_colour` members of the tracking, accumulate and envbox
/// update blocks): its rotation as a unit quaternion (x, y, z, w), its translation, and
/// whether there is one (1) or the colour is taken pixel for pixel (0, the identity).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct ColourPush {
    pub rot: [f32; 4],
    pub t: [f32; 3],
    pub warp: u32,
}

crate::push_constants!(ColourPush { rot, t, warp });

impl ColourPush {
    /// The push constants of `colour_from_depth`, or of none.
    pub fn new(colour_from_depth: Option<&DMat4>) -> Self {
        match colour_from_depth {
            Some(m) => ColourPush {
                rot: DQuat::from_mat4(m).normalize().as_quat().to_array(),
                t: m.w_axis.truncate().as_vec3().to_array(),
                warp: 1,
            },
            None => ColourPush {
                rot: [0.0, 0.0, 0.0, 1.0],
                t: [0.0; 3],
                warp: 0,
            },
        }
    }
}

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

/// One reduced Gauss-Newton system with its statistics (the layout of `tracking.glsl`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct System {
    /// J^T W J, rotation (radians) first, then translation (metres).
    pub h: [[f64; 6]; 6],
    /// J^T W r.
    pub b: [f64; 6],
    /// Sum of the weighted squared point-to-plane residuals, m^2.
    pub residual_depth: f64,
    /// Sum of the weighted squared photometric residuals (times the weight).
    pub residual_photo: f64,
    pub inliers: f64,
    pub rejected_distance: f64,
    pub rejected_angle: f64,
    pub rejected_invalid: f64,
    /// Current pixels with depth in range.
    pub source: f64,
    /// Sum of the inliers' depths in the model camera, m.
    pub depth_sum: f64,
    pub photo_pairs: f64,
}

impl System {
    /// Unpacks the reduced terms.
    pub fn from_terms(t: &[f64]) -> System {
        let mut s = System::default();
        let mut k = 0;
        for a in 0..6 {
            for b in a..6 {
                s.h[a][b] = t[k];
                s.h[b][a] = t[k];
                k += 1;
            }
        }
        s.b.copy_from_slice(&t[21..27]);
        s.residual_depth = t[27];
        s.residual_photo = t[28];
        s.inliers = t[29];
        s.rejected_distance = t[30];
        s.rejected_angle = t[31];
        s.rejected_invalid = t[32];
        s.source = t[33];
        s.depth_sum = t[34];
        s.photo_pairs = t[35];
        s
    }

    /// The share of usable current pixels that found a pair (0 when none is usable).
    pub fn inlier_share(&self) -> f64 {
        if self.source > 0.0 {
            self.inliers / self.source
        } else {
            0.0
        }
    }

    /// RMS of the point-to-plane residual over the inliers, in metres (0 without inliers).
    pub fn rms_residual(&self) -> f64 {
        if self.inliers > 0.0 {
            (self.residual_depth.max(0.0) / self.inliers).sqrt()
        } else {
            0.0
        }
    }

    /// The condition number of H with the translation scaled by the inliers' mean depth
    /// (DESIGN.md stage 4); `f64::INFINITY` for a singular or empty system.
    pub fn condition(&self) -> f64 {
        if self.inliers < 1.0 {
            return f64::INFINITY;
        }
        let d = self.depth_sum / self.inliers;
        let mut m = self.h;
        for (a, row) in m.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                let sa = if a >= 3 { d } else { 1.0 };
                let sb = if b >= 3 { d } else { 1.0 };
                *v *= sa * sb;
            }
        }
        let e = symmetric_eigenvalues(m);
        let (lo, hi) = e.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
        if lo.is_nan() || lo <= 0.0 || !hi.is_finite() {
            f64::INFINITY
        } else {
            hi / lo
        }
    }

    /// Solves H x = -b by Cholesky (LL^T) in f64; `None` when H is not positive definite.
    #[allow(clippy::needless_range_loop)] // the textbook index form of the factorisation
    pub fn solve(&self) -> Option<[f64; 6]> {
        let mut l = [[0.0f64; 6]; 6];
        for i in 0..6 {
            for j in 0..=i {
                let mut s = self.h[i][j];
                for k in 0..j {
                    s -= l[i][k] * l[j][k];
                }
                if i == j {
                    if s.is_nan() || s <= 1e-12 * self.h[i][i].abs().max(1e-300) {
                        return None;
                    }
                    l[i][i] = s.sqrt();
                } else {
                    l[i][j] = s / l[j][j];
                }
            }
        }
        let mut y = [0.0f64; 6];
        for i in 0..6 {
            let mut s = -self.b[i];
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        let mut x = [0.0f64; 6];
        for i in (0..6).rev() {
            let mut s = y[i];
            for k in i + 1..6 {
                s -= l[k][i] * x[k];
            }
            x[i] = s / l[i][i];
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

/// Anderson acceleration of depth 1 (Walker & Ni 2011; for ICP, Zhang, Yao & Deng, "Fast and
/// Robust Iterative Closest Point", TPAMI 2022) for one level's Gauss-Newton iterations,
/// seen as the fixed-point iteration T <- exp(f(T)) T with f the Gauss-Newton update.
///
/// Projective ICP converges only linearly here: on tum_fr3_teddy_48 consecutive full-size
/// updates point the same way and shrink by 0.3-0.5, mostly along the weakly constrained
/// rotation-translation direction (a sideways slide with a yaw). Anderson mixing uses the
/// last two updates to step past that: with f_k this update, f_{k-1} the last one and
/// a_{k-1} the step applied then, it applies f_k - g (a_{k-1} + f_k - f_{k-1}), with
/// g = argmin |f_k - g (f_k - f_{k-1})| in the metric of [`System::condition`] (translation
/// over the mean depth). It works in the tangent space at the current pose, exact to first
/// order for these sub-millimetre updates. Safeguards: the first update of a level, and any
/// update longer than the last (the mixing overshot), are applied plain and restart the
/// history; |g| <= 4 (measured: a bound of 1 or 100 gives the same iterations).
#[derive(Debug, Default)]
pub struct Anderson {
    /// The last Gauss-Newton update and the step applied for it.
    last: Option<([f64; 6], [f64; 6])>,
}

impl Anderson {
    /// The step to apply for the Gauss-Newton update `f`; `depth` is the inliers' mean depth.
    pub fn step(&mut self, f: &[f64; 6], depth: f64) -> [f64; 6] {
        let scale = if depth.is_finite() && depth > 0.0 {
            1.0 / depth
        } else {
            1.0
        };
        let dot = |a: &[f64; 6], b: &[f64; 6]| {
            (0..6)
                .map(|i| a[i] * b[i] * if i >= 3 { scale * scale } else { 1.0 })
                .sum::<f64>()
        };
        let mixed = self.last.and_then(|(f0, a0)| {
            let df: [f64; 6] = std::array::from_fn(|i| f[i] - f0[i]);
            let den = dot(&df, &df);
            if den.is_nan() || den <= 0.0 || dot(f, f) > dot(&f0, &f0) {
                return None;
            }
            let g = (dot(&df, f) / den).clamp(-4.0, 4.0);
            Some(std::array::from_fn(|i| f[i] - g * (a0[i] + df[i])))
        });
        let step = mixed.unwrap_or(*f);
        self.last = Some((*f, step));
        step
    }
}

/// Eigenvalues of a symmetric 6x6 matrix by cyclic Jacobi rotations.
#[allow(clippy::needless_range_loop)] // rotations of rows and columns by index
fn symmetric_eigenvalues(mut a: [[f64; 6]; 6]) -> [f64; 6] {
    for _sweep in 0..50 {
        let off: f64 = (0..6)
            .flat_map(|i| (0..6).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..6).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-30 * diag || !off.is_finite() {
            break;
        }
        for p in 0..6 {
            for q in p + 1..6 {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..6 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..6 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
            }
        }
    }
    std::array::from_fn(|i| a[i][i])
}

/// The rigid motion of the update x = (rotation vector, translation): p -> R(w) p + t.
pub fn update_matrix(x: &[f64; 6]) -> DMat4 {
    let w = DVec3::new(x[0], x[1], x[2]);
    let angle = w.length();
    let r = if angle > 0.0 {
        DMat3::from_axis_angle(w / angle, angle)
    } else {
        DMat3::IDENTITY
    };
    DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        DVec3::new(x[3], x[4], x[5]).extend(1.0),
    )
}

/// The factor by which a motion that took `velocity_dt` seconds is scaled to predict one of
/// `dt` seconds: 1 when either interval is unknown or not positive, at most 4.
pub fn motion_scale(dt: f64, velocity_dt: f64) -> f64 {
    if dt > 0.0 && velocity_dt > 0.0 {
        (dt / velocity_dt).min(4.0)
    } else {
        1.0
    }
}

/// The rigid motion `m` scaled by `s`: its rotation angle and its translation times `s` (the
/// screw motion's first-order power, exact for s = 0 and 1).
pub fn scale_motion(m: &DMat4, s: f64) -> DMat4 {
    if s == 1.0 {
        return *m;
    }
    let (axis, angle) = glam::DQuat::from_mat4(m).to_axis_angle();
    let r = DMat3::from_axis_angle(axis, angle * s);
    DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        (m.w_axis.truncate() * s).extend(1.0),
    )
}

/// The depth camera -> colour camera transform of a frame whose colour was taken `colour_dt`
/// seconds after its depth (negative: before), at the constant velocity `velocity` (the last
/// motion, which took `velocity_dt` seconds): the camera moved by `velocity` scaled to
/// `colour_dt`, and a point's coordinates move by its inverse. `None` when there is nothing
/// to correct (no interval, no known motion).
pub fn colour_from_depth(velocity: &DMat4, velocity_dt: f64, colour_dt: f64) -> Option<DMat4> {
    let moved = *velocity != DMat4::IDENTITY;
    ColourWarp::new(velocity, velocity_dt, colour_dt)
        .filter(|_| moved)
        .map(|c| c.from_depth)
}

/// Whether a frame was tracked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackingState {
    /// Tracked (or the first frame, which defines the world).
    Ok,
    /// Not tracked: the pose is held.
    Lost,
    /// Not tracked: the pose was given (`--poses`).
    Given,
}

impl TrackingState {
    /// `ok` or `lost` (frames.csv).
    pub fn name(self) -> &'static str {
        match self {
            TrackingState::Ok => "ok",
            TrackingState::Lost => "lost",
            TrackingState::Given => "given",
        }
    }
}

/// The tracking of one frame.
#[derive(Clone, Copy, Debug)]
pub struct TrackingResult {
    /// The camera-to-world pose `T_wc` of the frame (held when lost).
    pub pose: DMat4,
    pub state: TrackingState,
    /// Tracking health, `None` for a frame that started the model (nothing to track against).
    pub health: Option<TrackingHealth>,
    /// Whether the model starts anew from this frame.
    pub reinitialised: bool,
    /// For a tracked frame whose colour was taken at another time than its depth: the depth
    /// camera -> colour camera transform at the tracked motion (for the intensity merged into
    /// the model).
    pub colour_from_depth: Option<DMat4>,
}

/// The health figures of a tracked frame, from the last system of the finest level.
#[derive(Clone, Copy, Debug)]
pub struct TrackingHealth {
    /// Inliers / current pixels with depth in range.
    pub inlier_share: f64,
    /// RMS point-to-plane residual of the inliers, metres.
    pub residual: f64,
    /// Condition number of the 6x6 system (translation scaled by the mean depth); infinite
    /// when singular.
    pub condition: f64,
    pub rejected_distance: u64,
    pub rejected_angle: u64,
    pub rejected_invalid: u64,
    /// Gauss-Newton iterations run, over all levels.
    pub iterations: u32,
    /// Of those, the iterations at full resolution (level 0).
    pub full_iterations: u32,
}

/// The tracking stage: kernels, the reduction buffers, and the pose state between frames.
pub struct Tracking {
    ctx: Arc<Context>,
    compact: Kernel,
    associate: Kernel,
    reduce: Kernel,
    /// The current level's usable pixels, per associate block (`glsl/tracking_compact.comp`).
    list: Buffer<u32>,
    /// Per block: (usable pixels, pixels in range without a normal).
    counts: Buffer<[u32; 2]>,
    partials: Buffer<f32>,
    system: Buffer<f32>,
    system_read: Buffer<f32>,
    cfg: TrackingConfig,
    /// Pose of the last frame.
    pose: DMat4,
    /// The last tracked motion (previous frame -> last frame), for constant velocity.
    velocity: DMat4,
    /// The time the last motion took, seconds (0 when unknown).
    velocity_dt: f64,
    /// Timestamp of the last frame.
    last_time: Option<f64>,
    /// The time of the frame the model was last merged from (at `model_pose`), seconds.
    model_time: f64,
    /// Pose of the camera at which the model lives.
    model_pose: DMat4,
    has_model: bool,
    lost_run: u32,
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
            ctx: ctx.clone(),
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
                &spec,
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
            pose: DMat4::IDENTITY,
            velocity: DMat4::IDENTITY,
            velocity_dt: 0.0,
            last_time: None,
            model_time: 0.0,
            model_pose: DMat4::IDENTITY,
            has_model: false,
            lost_run: 0,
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
    /// taken at another time) is sampled where that warp moves each point. The level's
    /// [`Tracking::record_compact`] must come first.
    pub fn record_system(
        &self,
        rec: &mut Recorder,
        frame: &MapLevel,
        model: &MapLevel,
        t_mc: &DMat4,
        colour: Option<&ColourWarp>,
        k: &Intrinsics,
    ) {
        let mut push = TrackingPush::new(t_mc, colour, k, frame.width, frame.height);
        let groups = associate_groups(frame.width * frame.height);
        push.rows = groups;
        rec.dispatch(
            &self.associate,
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

    /// Whether a model exists to track against.
    pub fn has_model(&self) -> bool {
        self.has_model
    }

    /// The camera pose at which the model lives (`T_wc`).
    pub fn model_pose(&self) -> DMat4 {
        self.model_pose
    }

    /// Tracks the frame whose maps are `frame` (taken at `timestamp`, seconds) against `model`
    /// (the accumulated map's maps), one submit per iteration under the `tracking` scope, and
    /// advances the pose state. The caller then merges the frame into the model when the
    /// result is ok or reinitialised.
    ///
    /// With `colour_dt`: the frame's colour (its intensity pyramid) was taken `colour_dt`
    /// seconds after its depth. Each iteration samples it where the points were at that time,
    /// by the camera's motion over the interval at the iteration's estimate
    /// ([`colour_from_depth`]).
    pub fn track(
        &mut self,
        profiler: &mut Profiler,
        frame: &MapSet,
        model: &MapSet,
        k: &Intrinsics,
        timestamp: f64,
        colour_dt: Option<f64>,
    ) -> Result<TrackingResult> {
        let dt = self.last_time.map_or(0.0, |t| timestamp - t);
        self.last_time = Some(timestamp);
        if !self.has_model {
            self.has_model = true;
            self.model_pose = self.pose;
            self.model_time = timestamp;
            self.velocity = DMat4::IDENTITY;
            return Ok(TrackingResult {
                pose: self.pose,
                state: TrackingState::Ok,
                health: None,
                reinitialised: true,
                colour_from_depth: None,
            });
        }
        // The model camera -> this camera motion took this long.
        let model_dt = timestamp - self.model_time;
        // Constant velocity: the predicted pose repeats the last motion, scaled to this frame's
        // interval (a dropped frame doubles it).
        let predicted =
            self.pose * scale_motion(&self.velocity, motion_scale(dt, self.velocity_dt));
        let mut t_mc = self.model_pose.inverse() * predicted;
        let mut last = None;
        let mut iterations = 0;
        let mut full_iterations = 0;
        let levels = levels_of(frame, model, &self.cfg);
        for level in (0..levels).rev() {
            let kl = level_intrinsics(k, level as u32);
            let mut anderson = Anderson::default();
            for iteration in 0..self.cfg.iterations[level] {
                let t_push = t_mc;
                let colour = colour_dt.and_then(|dt| ColourWarp::new(&t_push, model_dt, dt));
                self.ctx.submit(Some(profiler), |rec| {
                    rec.scope("tracking", |rec| {
                        if iteration == 0 {
                            self.record_compact(rec, &frame.levels[level], &kl);
                        }
                        self.record_system(
                            rec,
                            &frame.levels[level],
                            &model.levels[level],
                            &t_push,
                            colour.as_ref(),
                            &kl,
                        )
                    });
                    Ok(())
                })?;
                iterations += 1;
                full_iterations += u32::from(level == 0);
                let s = self.read_system()?;
                last = Some(s);
                let condition = s.condition();
                if s.inliers < 6.0 || condition.is_nan() || condition > self.cfg.max_condition {
                    break;
                }
                let Some(x) = s.solve() else { break };
                let step = if self.cfg.anderson {
                    anderson.step(&x, s.depth_sum / s.inliers)
                } else {
                    x
                };
                t_mc = update_matrix(&step) * t_mc;
                let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
                if norm < self.cfg.min_update {
                    break;
                }
            }
        }
        let s = last.unwrap_or_default();
        let condition = s.condition();
        let health = TrackingHealth {
            inlier_share: s.inlier_share(),
            residual: s.rms_residual(),
            condition,
            rejected_distance: s.rejected_distance as u64,
            rejected_angle: s.rejected_angle as u64,
            rejected_invalid: s.rejected_invalid as u64,
            iterations,
            full_iterations,
        };
        let pose = self.model_pose * t_mc;
        let ok = health.inlier_share >= self.cfg.min_inlier_share
            && condition <= self.cfg.max_condition
            && pose.is_finite();
        if ok {
            self.velocity = self.pose.inverse() * pose;
            self.velocity_dt = dt;
            self.pose = pose;
            self.model_pose = pose;
            self.model_time = timestamp;
            self.lost_run = 0;
            return Ok(TrackingResult {
                pose,
                state: TrackingState::Ok,
                health: Some(health),
                reinitialised: false,
                colour_from_depth: colour_dt.and_then(|dt| colour_from_depth(&t_mc, model_dt, dt)),
            });
        }
        // Lost: hold the pose and forget the velocity; after `reinit_after` lost frames in a
        // row the model starts anew from this frame, at the held pose.
        self.velocity = DMat4::IDENTITY;
        self.lost_run += 1;
        let reinitialised = self.lost_run >= self.cfg.reinit_after;
        if reinitialised {
            self.lost_run = 0;
            self.model_pose = self.pose;
            self.model_time = timestamp;
        }
        Ok(TrackingResult {
            pose: self.pose,
            state: TrackingState::Lost,
            health: Some(health),
            reinitialised,
            colour_from_depth: None,
        })
    }
}
