//! One frame's Gauss-Newton solve, coarse to fine: which iteration comes next, and what each
//! reduced system does to the estimate. The frame schedule (`frame.rs`) submits each
//! iteration and hands its system back, so that every submit of a frame is in one place.

use glam::DMat4;

use super::anderson::Anderson;
use super::state::{colour_from_depth, ColourWarp, TrackingHealth};
use super::system::System;
use crate::config::TrackingConfig;
use crate::pose::update_matrix;

/// One Gauss-Newton iteration to record.
#[derive(Clone, Copy, Debug)]
pub struct Iteration {
    /// The pyramid level (0 = full size).
    pub level: usize,
    /// The first iteration of its level (which lists the level's usable pixels first).
    pub first: bool,
    /// The current -> model camera estimate to linearise at.
    pub t_mc: DMat4,
    /// The frame's colour warp at that estimate, when its colour was taken at another time.
    pub colour: Option<ColourWarp>,
    /// Whether its system is to hold the cross information: the iterations of the finest level
    /// run (the health's signal condition is of the last of them).
    pub cross: bool,
}

/// The state of one frame's solve.
pub struct Solve {
    t_mc: DMat4,
    /// Seconds since the last frame (0 when unknown).
    dt: f64,
    /// Seconds since the model's frame.
    model_dt: f64,
    colour_dt: Option<f64>,
    /// Iterations per level, finest first.
    iterations: Vec<u32>,
    max_condition: f64,
    min_update: f64,
    use_anderson: bool,
    /// The level being solved; `None` before the first and after the last.
    level: Option<usize>,
    /// Iterations run at `level`, and whether it stopped early.
    at_level: u32,
    level_done: bool,
    anderson: Anderson,
    last: Option<System>,
    /// The finest level with iterations.
    cross_level: Option<usize>,
    /// Whether the cross level sums the cross information (`check_signal_above`), and above
    /// what condition of the level before it does.
    cross_wanted: bool,
    check_above: f64,
    /// The last system with the cross information.
    cross: Option<System>,
    total: u32,
    full: u32,
}

impl Solve {
    /// A solve from `t_mc` over the coarsest `levels` levels, down to full size.
    pub fn new(
        t_mc: DMat4,
        dt: f64,
        model_dt: f64,
        colour_dt: Option<f64>,
        levels: usize,
        cfg: &TrackingConfig,
    ) -> Self {
        Solve {
            t_mc,
            dt,
            model_dt,
            colour_dt,
            iterations: cfg.iterations[..levels].to_vec(),
            max_condition: cfg.max_condition,
            min_update: cfg.min_update,
            use_anderson: cfg.anderson,
            level: None,
            at_level: 0,
            level_done: true,
            anderson: Anderson::default(),
            last: None,
            cross_level: cfg.iterations[..levels].iter().position(|&n| n > 0),
            cross_wanted: true,
            check_above: cfg.check_signal_above,
            cross: None,
            total: 0,
            full: 0,
        }
    }

    /// The next iteration to record, or `None` when the solve is over.
    pub fn next_iteration(&mut self) -> Option<Iteration> {
        loop {
            let level = match self.level {
                Some(l) if !self.level_done && self.at_level < self.iterations[l] => l,
                Some(0) => return None,
                Some(l) => self.start_level(l - 1),
                None if self.iterations.is_empty() => return None,
                None => self.start_level(self.iterations.len() - 1),
            };
            if self.at_level >= self.iterations[level] {
                self.level_done = true;
                continue;
            }
            let colour = self
                .colour_dt
                .and_then(|dt| ColourWarp::new(&self.t_mc, self.model_dt, dt));
            return Some(Iteration {
                level,
                first: self.at_level == 0,
                t_mc: self.t_mc,
                colour,
                cross: self.sums_cross(Some(level)),
            });
        }
    }

    /// Whether the iterations of `level` sum the cross information.
    fn sums_cross(&self, level: Option<usize>) -> bool {
        self.cross_wanted && level.is_some() && level == self.cross_level
    }

    fn start_level(&mut self, level: usize) -> usize {
        if self.cross_level == Some(level) {
            // The coarser level's last system (none: no level ran before).
            self.cross_wanted = self
                .last
                .is_none_or(|s| s.condition().is_nan() || s.condition() > self.check_above);
        }
        self.level = Some(level);
        self.at_level = 0;
        self.level_done = false;
        self.anderson = Anderson::default();
        level
    }

    /// Takes the reduced system of the iteration last returned: stops the level on a system
    /// too weak to solve (fewer than 6 inliers, ill-conditioned, not positive definite) or on
    /// an update below `min_update`; otherwise moves the estimate by the (Anderson-mixed)
    /// update.
    pub fn update(&mut self, s: System) {
        let level = self.level.unwrap_or(0);
        self.at_level += 1;
        self.total += 1;
        self.full += u32::from(level == 0);
        self.last = Some(s);
        if self.sums_cross(self.level) {
            self.cross = Some(s);
        }
        let condition = s.condition();
        if s.inliers < 6.0 || condition.is_nan() || condition > self.max_condition {
            self.level_done = true;
            return;
        }
        let Some(x) = s.solve() else {
            self.level_done = true;
            return;
        };
        let step = if self.use_anderson {
            self.anderson.step(&x, s.depth_sum / s.inliers)
        } else {
            x
        };
        self.t_mc = update_matrix(&step) * self.t_mc;
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm < self.min_update {
            self.level_done = true;
        }
    }

    /// The last reduced system (of the finest level run), when any.
    pub fn last_system(&self) -> Option<System> {
        self.last
    }

    /// The current -> model camera estimate.
    pub fn t_mc(&self) -> DMat4 {
        self.t_mc
    }

    /// Seconds since the last frame (0 when unknown).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The health figures of the last system (of the finest level run), the signal condition
    /// with them. (Of the last system, at the converged estimate: the photometric rows' cross
    /// terms pair gradients of the model and of the frame at the same point, which a
    /// misalignment of a pixel or more decorrelates. Measured on tum_fr1_xyz_every3: taken at
    /// the first full-size iteration instead, 6 frames' cross information had no positive
    /// eigenvalue.)
    pub fn health(&self) -> TrackingHealth {
        let s = self.last.unwrap_or_default();
        TrackingHealth {
            inlier_share: s.inlier_share(),
            residual: s.rms_residual(),
            condition: s.condition(),
            signal_condition: self
                .cross_wanted
                .then(|| self.cross.map_or(f64::INFINITY, |c| c.signal_condition())),
            rejected_distance: s.rejected_distance as u64,
            rejected_angle: s.rejected_angle as u64,
            rejected_invalid: s.rejected_invalid as u64,
            iterations: self.total,
            full_iterations: self.full,
        }
    }

    /// The depth camera -> colour camera transform at the final estimate, for a colour taken
    /// at another time than its depth.
    pub fn colour_from_depth(&self) -> Option<DMat4> {
        self.colour_dt
            .and_then(|dt| colour_from_depth(&self.t_mc, self.model_dt, dt))
    }
}
