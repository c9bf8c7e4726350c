//! SE(3) helpers and the small dense solvers, one of each: used by tracking (the 6x6
//! Gauss-Newton systems), eval (Horn's alignment) and io (trajectory interpolation). Poses are
//! camera-to-world `T_wc` as glam `DMat4`, in metres and radians.

use glam::{DMat3, DMat4, DQuat, DVec3};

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
    let (axis, angle) = DQuat::from_mat4(m).to_axis_angle();
    let r = DMat3::from_axis_angle(axis, angle * s);
    DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        (m.w_axis.truncate() * s).extend(1.0),
    )
}

/// The angle of the rotation block of a rigid transform, in radians, in [0, pi]. Computed
/// with atan2 of the sine and cosine, so that it stays accurate near 0.
pub fn rotation_angle(m: &DMat4) -> f64 {
    let r = DMat3::from_mat4(*m);
    let cos = 0.5 * (r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0);
    // The axis vector (R32 - R23, R13 - R31, R21 - R12) / 2 has length sin(angle).
    let axis = DVec3::new(
        r.y_axis.z - r.z_axis.y,
        r.z_axis.x - r.x_axis.z,
        r.x_axis.y - r.y_axis.x,
    ) * 0.5;
    axis.length().atan2(cos)
}

/// The 4x4 transform with rotation block `r` and translation `t`.
pub fn rigid(r: DMat3, t: DVec3) -> DMat4 {
    let mut m = DMat4::from_mat3(r);
    m.w_axis = t.extend(1.0);
    m
}

/// The nearest rigid transform to `m` (its rotation block through a unit quaternion, its
/// translation kept): products of rigid transforms drift from orthonormal by rounding, and a
/// correction `a * rigid_inverse(b)` of transforms that are not quite rigid is not rigid
/// either; applied frame after frame, that error compounds.
pub fn orthonormal(m: &DMat4) -> DMat4 {
    DMat4::from_rotation_translation(rotation_of(m), m.w_axis.truncate())
}

/// The inverse of a rigid transform (rotation transposed), exact to rounding.
pub fn rigid_inverse(m: &DMat4) -> DMat4 {
    let r = DMat3::from_mat4(*m).transpose();
    rigid(r, -(r * m.w_axis.truncate()))
}

/// Interpolates two rigid poses at `s` in [0, 1]: translation linearly, rotation by slerp.
pub fn interpolate(a: &DMat4, b: &DMat4, s: f64) -> DMat4 {
    let qa = rotation_of(a);
    let qb = rotation_of(b);
    let ta = a.w_axis.truncate();
    let tb = b.w_axis.truncate();
    DMat4::from_rotation_translation(qa.slerp(qb, s).normalize(), ta.lerp(tb, s))
}

/// The unit quaternion of a pose's rotation block.
pub fn rotation_of(m: &DMat4) -> DQuat {
    DQuat::from_mat3(&DMat3::from_mat4(*m)).normalize()
}

/// Eigen decomposition of a symmetric N x N matrix by cyclic Jacobi rotations (Golub & Van
/// Loan, 8.5). Returns the eigenvalues and the matrix whose columns are the matching unit
/// eigenvectors. Stops when the off-diagonal norm is below 1e-15 of the diagonal's (or is not
/// finite), after at most 64 sweeps.
#[allow(clippy::needless_range_loop)] // rotations of rows and columns by index
pub fn symmetric_eigen<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    let mut v = [[0.0f64; N]; N];
    for (k, row) in v.iter_mut().enumerate() {
        row[k] = 1.0;
    }
    for _sweep in 0..64 {
        let off: f64 = (0..N)
            .flat_map(|i| (0..N).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..N).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-30 * diag || !off.is_finite() {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                // The smaller root of t^2 + 2 theta t - 1 = 0.
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // a <- J^T a J, with J the rotation in the (p, q) plane; v <- v J.
                for k in 0..N {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..N {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    (std::array::from_fn(|i| a[i][i]), v)
}

/// Solves H x = -b for a symmetric positive definite H by Cholesky (LL^T) in f64; `None` when
/// H is not positive definite (a pivot at most 1e-12 of its diagonal) or x is not finite.
#[allow(clippy::needless_range_loop)] // the textbook index form of the factorisation
pub fn solve_spd<const N: usize>(h: &[[f64; N]; N], b: &[f64; N]) -> Option<[f64; N]> {
    let mut l = [[0.0f64; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut s = h[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s.is_nan() || s <= 1e-12 * h[i][i].abs().max(1e-300) {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0f64; N];
    for i in 0..N {
        let mut s = -b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = [0.0f64; N];
    for i in (0..N).rev() {
        let mut s = y[i];
        for k in i + 1..N {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A v = lambda v for every returned pair, and the eigenvectors are orthonormal.
    fn check_eigen<const N: usize>(a: [[f64; N]; N]) {
        let (vals, vecs) = symmetric_eigen(a);
        for k in 0..N {
            for r in 0..N {
                let av: f64 = (0..N).map(|c| a[r][c] * vecs[c][k]).sum();
                assert!((av - vals[k] * vecs[r][k]).abs() < 1e-12, "A v != lambda v");
            }
            for j in 0..N {
                let dot: f64 = (0..N).map(|r| vecs[r][k] * vecs[r][j]).sum();
                let want = if j == k { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-12, "eigenvectors not orthonormal");
            }
        }
    }

    #[test]
    fn jacobi_diagonalises_4x4_and_6x6() {
        check_eigen([
            [4.0, 1.0, -2.0, 2.0],
            [1.0, 2.0, 0.0, 1.0],
            [-2.0, 0.0, 3.0, -2.0],
            [2.0, 1.0, -2.0, -1.0],
        ]);
        // A 6x6 B^T B + I (symmetric positive definite, like a Gauss-Newton system).
        let b: [[f64; 6]; 6] =
            std::array::from_fn(|i| std::array::from_fn(|j| ((i * 7 + j * 3) % 11) as f64 - 5.0));
        let h = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                (0..6).map(|k| b[k][i] * b[k][j]).sum::<f64>() + if i == j { 1.0 } else { 0.0 }
            })
        });
        check_eigen(h);
        // Cholesky: H x = -b, checked by substitution.
        let rhs = [1.0, -2.0, 0.5, 3.0, 0.0, -1.0];
        let x = solve_spd(&h, &rhs).expect("H is positive definite");
        for i in 0..6 {
            let hx: f64 = (0..6).map(|j| h[i][j] * x[j]).sum();
            assert!((hx + rhs[i]).abs() < 1e-9);
        }
        let mut singular = h;
        singular[5] = [0.0; 6];
        for row in singular.iter_mut() {
            row[5] = 0.0;
        }
        assert!(solve_spd(&singular, &rhs).is_none());
    }
}
