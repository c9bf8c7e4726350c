//! The tracker's pose state between frames: the pose, the constant-velocity motion, the model
//! camera, and the lost / re-initialise rules (DESIGN.md stage 4); and what a frame's tracking
//! returns.

use glam::DMat4;

use super::solve::Solve;
use crate::config::TrackingConfig;
use crate::pose::{motion_scale, orthonormal, scale_motion};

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
    /// Found again after lost frames: aligned to a keyframe, in the same world.
    Relocated,
}

impl TrackingState {
    /// `ok`, `lost`, `given` or `relocated` (frames.csv).
    pub fn name(self) -> &'static str {
        match self {
            TrackingState::Ok => "ok",
            TrackingState::Lost => "lost",
            TrackingState::Given => "given",
            TrackingState::Relocated => "relocated",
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
    /// The keyframe the frame is anchored to (its id), when any (`stages::keyframes`).
    pub keyframe: Option<usize>,
    /// For a tracked frame: the information of its motion from the model camera
    /// ([`super::System::information`] of its last system).
    pub information: Option<[[f64; 6]; 6]>,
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
    /// The largest eigenvalue of the system over the smallest of its cross information
    /// ([`super::System::signal_condition`]): how well the structure that both the frame and
    /// the model see constrains the weakest direction; infinite when nothing does.
    /// `None`: not computed (`tracking.check_signal_above`).
    pub signal_condition: Option<f64>,
    pub rejected_distance: u64,
    pub rejected_angle: u64,
    pub rejected_invalid: u64,
    /// Gauss-Newton iterations run, over all levels.
    pub iterations: u32,
    /// Of those, the iterations at full resolution (level 0).
    pub full_iterations: u32,
}

impl TrackingHealth {
    /// Whether the system passes the health rules of `cfg` (DESIGN.md stage 4): enough pairs,
    /// conditioned, and (where computed) constrained by structure both images see.
    pub fn passes(&self, cfg: &TrackingConfig) -> bool {
        self.inlier_share >= cfg.min_inlier_share
            && self.condition <= cfg.max_condition
            && self
                .signal_condition
                .is_none_or(|c| c <= cfg.max_signal_condition)
    }
}

/// The pose state between frames.
#[derive(Clone, Debug)]
pub struct PoseState {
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

/// How a frame's tracking begins: the first frame starts the model (nothing to track against);
/// any other is solved.
#[allow(clippy::large_enum_variant)] // one per frame, moved once: boxing buys nothing
pub enum Begin {
    Started(TrackingResult),
    Solve(Solve),
}

impl Default for PoseState {
    fn default() -> Self {
        PoseState {
            pose: DMat4::IDENTITY,
            velocity: DMat4::IDENTITY,
            velocity_dt: 0.0,
            last_time: None,
            model_time: 0.0,
            model_pose: DMat4::IDENTITY,
            has_model: false,
            lost_run: 0,
        }
    }
}

impl PoseState {
    /// Whether a model exists to track against.
    pub fn has_model(&self) -> bool {
        self.has_model
    }

    /// The camera pose at which the model lives (`T_wc`).
    pub fn model_pose(&self) -> DMat4 {
        self.model_pose
    }

    /// Begins the frame taken at `timestamp` (seconds), whose colour was taken `colour_dt`
    /// seconds after its depth when that is to be corrected for: the first frame starts the
    /// model; any other gets a [`Solve`] from the constant-velocity prediction.
    pub fn begin(
        &mut self,
        timestamp: f64,
        colour_dt: Option<f64>,
        levels: usize,
        cfg: &TrackingConfig,
    ) -> Begin {
        let dt = self.last_time.map_or(0.0, |t| timestamp - t);
        self.last_time = Some(timestamp);
        if !self.has_model {
            self.has_model = true;
            self.model_pose = self.pose;
            self.model_time = timestamp;
            self.velocity = DMat4::IDENTITY;
            return Begin::Started(TrackingResult {
                pose: self.pose,
                state: TrackingState::Ok,
                health: None,
                reinitialised: true,
                colour_from_depth: None,
                keyframe: None,
                information: None,
            });
        }
        // The model camera -> this camera motion took this long.
        let model_dt = timestamp - self.model_time;
        // Constant velocity: the predicted pose repeats the last motion, scaled to this frame's
        // interval (a dropped frame doubles it).
        let predicted =
            self.pose * scale_motion(&self.velocity, motion_scale(dt, self.velocity_dt));
        let t_mc = self.model_pose.inverse() * predicted;
        Begin::Solve(Solve::new(t_mc, dt, model_dt, colour_dt, levels, cfg))
    }

    /// Ends the frame taken at `timestamp` with its finished `solve`: a frame that passes the
    /// health rules moves the pose, the velocity and the model camera; a lost one holds the
    /// pose and forgets the velocity, and after `reinit_after` lost frames in a row the model
    /// starts anew from this frame, at the held pose.
    pub fn finish(
        &mut self,
        solve: &Solve,
        timestamp: f64,
        cfg: &TrackingConfig,
    ) -> TrackingResult {
        let health = solve.health();
        let t_mc = solve.t_mc();
        let pose = self.model_pose * t_mc;
        let ok = health.passes(cfg) && pose.is_finite();
        if ok {
            self.velocity = self.pose.inverse() * pose;
            self.velocity_dt = solve.dt();
            self.pose = pose;
            self.model_pose = pose;
            self.model_time = timestamp;
            self.lost_run = 0;
            return TrackingResult {
                pose,
                state: TrackingState::Ok,
                health: Some(health),
                reinitialised: false,
                colour_from_depth: solve.colour_from_depth(),
                keyframe: None,
                information: solve.last_system().map(|s| s.information()),
            };
        }
        self.velocity = DMat4::IDENTITY;
        self.lost_run += 1;
        let reinitialised = self.lost_run >= cfg.reinit_after;
        if reinitialised {
            self.lost_run = 0;
            self.model_pose = self.pose;
            self.model_time = timestamp;
        }
        TrackingResult {
            pose: self.pose,
            state: TrackingState::Lost,
            health: Some(health),
            reinitialised,
            colour_from_depth: None,
            keyframe: None,
            information: None,
        }
    }

    /// The pose of the last frame (`T_wc`).
    pub fn pose(&self) -> DMat4 {
        self.pose
    }

    /// Moves the world under the tracker by `c` (a pose graph's correction, applied on the
    /// left): the last pose and the model camera; the motion between frames stays.
    pub fn correct(&mut self, c: &DMat4) {
        let c = orthonormal(c);
        self.pose = orthonormal(&(c * self.pose));
        self.model_pose = orthonormal(&(c * self.model_pose));
    }

    /// The frame taken at `timestamp` was found again at `pose` (re-anchored to a keyframe
    /// after lost frames): the pose and the model camera move there, the model starts anew
    /// from this frame, and the motion is unknown.
    pub fn relocate(&mut self, pose: &DMat4, timestamp: f64) {
        self.pose = orthonormal(pose);
        self.model_pose = self.pose;
        self.model_time = timestamp;
        self.velocity = DMat4::IDENTITY;
        self.velocity_dt = 0.0;
        self.lost_run = 0;
        self.has_model = true;
    }
}
