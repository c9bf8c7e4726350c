//! Anderson acceleration of one level's Gauss-Newton iterations.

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
