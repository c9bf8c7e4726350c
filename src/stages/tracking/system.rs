//! One reduced Gauss-Newton system of `glsl/tracking_reduce.comp`, as the host reads it back:
//! its terms unpacked, its health figures, and its solution.

use crate::pose;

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
    /// The cross information X (`T_CROSS` in `glsl/common/tracking.glsl`), laid out as `h`.
    pub x: [[f64; 6]; 6],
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
        k = 36;
        for a in 0..6 {
            for b in a..6 {
                s.x[a][b] = t[k];
                s.x[b][a] = t[k];
                k += 1;
            }
        }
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
        self.condition_against(&self.h)
    }

    /// The largest eigenvalue of H over the smallest of `m` (H or X), both with the translation
    /// scaled by the inliers' mean depth d (the rotation in metres of motion at d, up to the
    /// common factor d^2, which the ratio drops); `f64::INFINITY` when `m` has no positive
    /// smallest eigenvalue, or there are no inliers.
    fn condition_against(&self, m: &[[f64; 6]; 6]) -> f64 {
        if self.inliers < 1.0 {
            return f64::INFINITY;
        }
        let d = self.depth_sum / self.inliers;
        let eigen = |m: &[[f64; 6]; 6]| {
            let mut m = *m;
            for (a, row) in m.iter_mut().enumerate() {
                for (b, v) in row.iter_mut().enumerate() {
                    let sa = if a >= 3 { d } else { 1.0 };
                    let sb = if b >= 3 { d } else { 1.0 };
                    *v *= sa * sb;
                }
            }
            pose::symmetric_eigen(m).0
        };
        let hi = eigen(&self.h).iter().fold(0.0f64, |h, &x| h.max(x));
        let lo = eigen(m).iter().fold(f64::INFINITY, |l, &x| l.min(x));
        if lo.is_nan() || lo <= 0.0 || !hi.is_finite() {
            f64::INFINITY
        } else {
            hi / lo
        }
    }

    /// The signal condition: the largest eigenvalue of H over the smallest of the cross
    /// information X, both with the rotation in metres of motion at the inliers' mean depth d
    /// (its rows and columns over d); `f64::INFINITY` when X has no positive smallest
    /// eigenvalue (or there are no inliers).
    ///
    /// Why X: every row's Jacobian J_m holds the model's normal (or intensity gradient), and
    /// their spread is what constrains a direction. On a plane only tz, rx and ry are
    /// constrained by the geometry; the noise of the normals (and of the image, for the
    /// photometric rows) adds information in the other directions as well, so that H alone
    /// looks well conditioned (cond 1.2e4-1.3e4 on the synthetic ceiling with Kinect noise):
    /// the solve then has nothing real to correct the prediction with along them, and the pose
    /// slides with the constant velocity. X pairs each J_m with the same row's Jacobian from
    /// the frame's own normal or gradient, J_c: the structure both see adds to X as to H, but
    /// the noise of the model and that of the frame are independent and zero-mean, so it adds
    /// to X only a fluctuation about zero. A direction that only noise constrains has an X
    /// eigenvalue near zero, of either sign.
    pub fn signal_condition(&self) -> f64 {
        self.condition_against(&self.x)
    }

    /// The information of the solution (the Gauss-Newton covariance's inverse): H over the
    /// inliers' mean squared point-to-plane residual (at least 1 mm^2), in the update's
    /// coordinates (rotation first, in the model camera's frame).
    pub fn information(&self) -> [[f64; 6]; 6] {
        let var = (self.residual_depth / self.inliers.max(1.0)).max(1e-6);
        std::array::from_fn(|a| std::array::from_fn(|b| self.h[a][b] / var))
    }

    /// Solves H x = -b ([`pose::solve_spd`]); `None` when H is not positive definite.
    pub fn solve(&self) -> Option<[f64; 6]> {
        pose::solve_spd(&self.h, &self.b)
    }
}
