//! The pose graph of the keyframes, optimised on the host in f64: nodes are keyframe poses
//! `T_wk`, edges are measured relative poses `Z_ij ~ T_i^-1 T_j` with a 6x6 information
//! matrix. Levenberg-Marquardt on SE(3) with a Cauchy robust kernel (iteratively reweighted),
//! the first node held fixed (it defines the world).
//!
//! Local coordinates are those of tracking's update ([`update_matrix`]: a rotation vector,
//! then a translation): an edge's error is `e = log(T_i^-1 T_j Z_ij^-1)`, the motion that
//! would have to be applied, on the left in node i's camera frame, to the measurement. This
//! is the frame in which tracking's 6x6 system linearises its update (`t_mc <- exp(x) t_mc`,
//! with m the keyframe), so an alignment's system is the edge's information as it stands.

use glam::{DMat3, DMat4, DQuat, DVec3};

use crate::pose::{rigid_inverse, update_matrix};

/// A measured relative pose between two nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// Node indices (into [`PoseGraph::poses`]).
    pub i: usize,
    pub j: usize,
    /// `Z_ij`: node j's pose in node i's camera frame.
    pub z: DMat4,
    /// Information of the error in node i's frame (rotation first, then translation).
    pub info: [[f64; 6]; 6],
}

/// The outcome of one optimisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Optimised {
    /// Levenberg-Marquardt iterations run.
    pub iterations: u32,
    /// Robust cost before and after.
    pub cost_before: f64,
    pub cost_after: f64,
}

/// Nodes (poses `T_wk`) and edges.
#[derive(Clone, Debug, Default)]
pub struct PoseGraph {
    pub poses: Vec<DMat4>,
    pub edges: Vec<Edge>,
}

/// The local coordinates of a rigid transform, inverse of [`update_matrix`]: the rotation
/// vector of its rotation block (accurate near 0, from the quaternion by atan2) and its
/// translation.
pub fn log(m: &DMat4) -> [f64; 6] {
    let mut q = DQuat::from_mat3(&DMat3::from_mat4(*m)).normalize();
    if q.w < 0.0 {
        q = -q;
    }
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    let w = if s > 1e-300 {
        v * (2.0 * s.atan2(q.w) / s)
    } else {
        v * 2.0
    };
    let t = m.w_axis;
    [w.x, w.y, w.z, t.x, t.y, t.z]
}

/// Cauchy weight of a squared Mahalanobis error `chi2` at scale `c` (in sigmas).
fn cauchy_weight(chi2: f64, c: f64) -> f64 {
    1.0 / (1.0 + chi2 / (c * c))
}

/// Cauchy cost of `chi2` at scale `c`.
fn cauchy_cost(chi2: f64, c: f64) -> f64 {
    c * c * (chi2 / (c * c)).ln_1p()
}

fn quad(e: &[f64; 6], info: &[[f64; 6]; 6]) -> f64 {
    (0..6)
        .map(|a| (0..6).map(|b| e[a] * info[a][b] * e[b]).sum::<f64>())
        .sum()
}

impl Edge {
    /// The error of this edge at node poses `ti`, `tj`.
    pub fn error(&self, ti: &DMat4, tj: &DMat4) -> [f64; 6] {
        log(&(rigid_inverse(ti) * *tj * rigid_inverse(&self.z)))
    }

    /// The squared Mahalanobis error at `poses`.
    pub fn chi2(&self, poses: &[DMat4]) -> f64 {
        quad(&self.error(&poses[self.i], &poses[self.j]), &self.info)
    }
}

/// Solves the dense symmetric positive definite system `a x = b` (n x n, row-major) by
/// Cholesky; `None` when `a` is not positive definite or `x` is not finite.
pub fn solve_dense_spd(a: &[f64], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut l = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if s.is_nan() || s <= 1e-12 * a[i * n + i].abs().max(1e-300) {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    let mut y = vec![0.0f64; n];
    for i in 0..n {
        let s = b[i] - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>();
        y[i] = s / l[i * n + i];
    }
    let mut x = vec![0.0f64; n];
    for i in (0..n).rev() {
        let s = y[i] - (i + 1..n).map(|k| l[k * n + i] * x[k]).sum::<f64>();
        x[i] = s / l[i * n + i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The adjoint of rigid transform `m` in these coordinates: a left perturbation x in m's
/// frame (`m exp(x)`) is the left perturbation `adjoint(m) x` in the outer frame
/// (`exp(adjoint(m) x) m`), to first order: rotation R w, translation R t + t_m x (R w).
#[allow(clippy::needless_range_loop)] // the blocks' index form
pub fn adjoint(m: &DMat4) -> [[f64; 6]; 6] {
    let r = DMat3::from_mat4(*m);
    let t = m.w_axis.truncate();
    let rm = |i: usize, j: usize| r.col(j)[i];
    let tx = [[0.0, -t.z, t.y], [t.z, 0.0, -t.x], [-t.y, t.x, 0.0]];
    let mut a = [[0.0; 6]; 6];
    for i in 0..3 {
        for j in 0..3 {
            a[i][j] = rm(i, j);
            a[i + 3][j + 3] = rm(i, j);
            a[i + 3][j] = (0..3).map(|k| tx[i][k] * rm(k, j)).sum();
        }
    }
    a
}

/// The 6x6 product `a b`.
pub fn mul6(a: &[[f64; 6]; 6], b: &[[f64; 6]; 6]) -> [[f64; 6]; 6] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..6).map(|k| a[i][k] * b[k][j]).sum()))
}

/// `a m a^T`: a covariance `m` carried through the linear map `a`.
pub fn congruent6(a: &[[f64; 6]; 6], m: &[[f64; 6]; 6]) -> [[f64; 6]; 6] {
    let at: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]));
    mul6(&mul6(a, m), &at)
}

/// The inverse of a symmetric positive definite 6x6 matrix; `None` when it is not.
#[allow(clippy::needless_range_loop)]
pub fn inverse6(m: &[[f64; 6]; 6]) -> Option<[[f64; 6]; 6]> {
    let flat: Vec<f64> = m.iter().flatten().copied().collect();
    let mut inv = [[0.0; 6]; 6];
    for c in 0..6 {
        let mut e = vec![0.0; 6];
        e[c] = 1.0;
        let x = solve_dense_spd(&flat, &e)?;
        for r in 0..6 {
            inv[r][c] = x[r];
        }
    }
    Some(inv)
}

impl PoseGraph {
    /// The robust cost at `poses`.
    fn cost(&self, poses: &[DMat4], c: f64) -> f64 {
        self.edges
            .iter()
            .map(|e| cauchy_cost(e.chi2(poses), c))
            .sum()
    }

    /// At most `iterations` Levenberg-Marquardt steps with node 0 fixed and a Cauchy kernel of
    /// scale `c` (sigmas of the edges' information): each step reweights the edges by their
    /// current error, linearises them (numerical Jacobians of the error against a left
    /// perturbation of each node, central differences), and solves the damped normal
    /// equations. A step that does not lower the robust cost is undone and the damping raised.
    /// Stops when the step is below 1e-9 (radians and metres).
    #[allow(clippy::needless_range_loop)] // the blocks' index form
    pub fn optimise(&mut self, iterations: u32, c: f64) -> Optimised {
        let n = self.poses.len();
        let before = self.cost(&self.poses, c);
        let mut out = Optimised {
            iterations: 0,
            cost_before: before,
            cost_after: before,
        };
        if n < 2 || self.edges.is_empty() {
            return out;
        }
        let dim = 6 * (n - 1);
        let mut lambda = 1e-6;
        let mut cost = before;
        for _ in 0..iterations {
            out.iterations += 1;
            let mut h = vec![0.0f64; dim * dim];
            let mut g = vec![0.0f64; dim];
            for e in &self.edges {
                let (ti, tj) = (self.poses[e.i], self.poses[e.j]);
                let r = e.error(&ti, &tj);
                let w = cauchy_weight(quad(&r, &e.info), c);
                // Jacobians of r against a left perturbation of node i and of node j.
                let eps = 1e-6;
                let mut jac = [[[0.0f64; 6]; 6]; 2];
                for (side, node) in [e.i, e.j].into_iter().enumerate() {
                    if node == 0 {
                        continue;
                    }
                    for k in 0..6 {
                        let mut d = [0.0; 6];
                        d[k] = eps;
                        let plus = update_matrix(&d);
                        d[k] = -eps;
                        let minus = update_matrix(&d);
                        let (rp, rm) = if side == 0 {
                            (e.error(&(plus * ti), &tj), e.error(&(minus * ti), &tj))
                        } else {
                            (e.error(&ti, &(plus * tj)), e.error(&ti, &(minus * tj)))
                        };
                        for a in 0..6 {
                            jac[side][a][k] = (rp[a] - rm[a]) / (2.0 * eps);
                        }
                    }
                }
                // J^T W Omega J and J^T W Omega r, into the blocks of the free nodes.
                let nodes = [e.i, e.j];
                for s in 0..2 {
                    if nodes[s] == 0 {
                        continue;
                    }
                    let bs = 6 * (nodes[s] - 1);
                    // (Omega J_s) and (Omega r).
                    let mut oj = [[0.0f64; 6]; 6];
                    for a in 0..6 {
                        for k in 0..6 {
                            oj[a][k] = (0..6).map(|m| e.info[a][m] * jac[s][m][k]).sum();
                        }
                    }
                    for k in 0..6 {
                        g[bs + k] += w * (0..6).map(|a| oj[a][k] * r[a]).sum::<f64>();
                    }
                    for t in 0..2 {
                        if nodes[t] == 0 {
                            continue;
                        }
                        let bt = 6 * (nodes[t] - 1);
                        for k in 0..6 {
                            for l in 0..6 {
                                let v: f64 = (0..6).map(|a| jac[t][a][k] * oj[a][l]).sum();
                                h[(bt + k) * dim + bs + l] += w * v;
                            }
                        }
                    }
                }
            }
            let mut accepted = false;
            while lambda < 1e12 {
                let mut damped = h.clone();
                for d in 0..dim {
                    damped[d * dim + d] += lambda * h[d * dim + d].max(1e-12);
                }
                let neg: Vec<f64> = g.iter().map(|v| -v).collect();
                let Some(x) = solve_dense_spd(&damped, &neg) else {
                    lambda *= 10.0;
                    continue;
                };
                let trial: Vec<DMat4> = (0..n)
                    .map(|k| {
                        if k == 0 {
                            self.poses[0]
                        } else {
                            let s: [f64; 6] = std::array::from_fn(|a| x[6 * (k - 1) + a]);
                            update_matrix(&s) * self.poses[k]
                        }
                    })
                    .collect();
                let new_cost = self.cost(&trial, c);
                let step = x.iter().map(|v| v * v).sum::<f64>().sqrt();
                if new_cost <= cost {
                    self.poses = trial;
                    cost = new_cost;
                    lambda = (lambda * 0.1).max(1e-9);
                    accepted = step >= 1e-9;
                    break;
                }
                lambda *= 10.0;
                if step < 1e-12 {
                    break;
                }
            }
            if !accepted {
                break;
            }
        }
        out.cost_after = cost;
        out
    }

    /// Removes node `k` (never node 0), keeping the graph connected: every pair of its
    /// neighbours gets an edge through it, its relative pose from the current estimates and
    /// its covariance the sum of the two edges' (the information of the composed edge, to
    /// first order, ignoring the frame change of the second edge's covariance). Node indices
    /// above `k` move down by one.
    pub fn remove_node(&mut self, k: usize) {
        if k == 0 || k >= self.poses.len() {
            return;
        }
        let (touching, mut kept): (Vec<Edge>, Vec<Edge>) =
            self.edges.iter().partition(|e| e.i == k || e.j == k);
        // Per neighbour: the strongest edge to it (largest information trace).
        let mut neighbours: Vec<(usize, [[f64; 6]; 6])> = Vec::new();
        for e in &touching {
            let other = if e.i == k { e.j } else { e.i };
            let trace: f64 = (0..6).map(|a| e.info[a][a]).sum();
            match neighbours.iter_mut().find(|(n, _)| *n == other) {
                Some((_, info)) => {
                    if trace > (0..6).map(|a| info[a][a]).sum::<f64>() {
                        *info = e.info;
                    }
                }
                None => neighbours.push((other, e.info)),
            }
        }
        neighbours.sort_by_key(|(n, _)| *n);
        for a in 0..neighbours.len() {
            for b in a + 1..neighbours.len() {
                let (u, iu) = neighbours[a];
                let (w, iw) = neighbours[b];
                let (Some(cu), Some(cw)) = (inverse6(&iu), inverse6(&iw)) else {
                    continue;
                };
                let sum: [[f64; 6]; 6] =
                    std::array::from_fn(|r| std::array::from_fn(|c| cu[r][c] + cw[r][c]));
                let Some(info) = inverse6(&sum) else {
                    continue;
                };
                kept.push(Edge {
                    i: u,
                    j: w,
                    z: rigid_inverse(&self.poses[u]) * self.poses[w],
                    info,
                });
            }
        }
        for e in kept.iter_mut() {
            if e.i > k {
                e.i -= 1;
            }
            if e.j > k {
                e.j -= 1;
            }
        }
        self.edges = kept;
        self.poses.remove(k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_inverts_update_matrix() {
        for x in [
            [0.0, 0.0, 0.0, 0.1, -0.2, 0.3],
            [1e-7, -2e-7, 3e-8, 0.0, 0.0, 0.0],
            [0.3, -1.2, 0.7, 1.0, 2.0, -3.0],
        ] {
            let l = log(&update_matrix(&x));
            for k in 0..6 {
                assert!((l[k] - x[k]).abs() < 1e-12, "{l:?} != {x:?}");
            }
        }
    }

    #[test]
    fn dense_cholesky_solves() {
        let a = [4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let b = [1.0, -2.0, 0.5];
        let x = solve_dense_spd(&a, &b).unwrap();
        for i in 0..3 {
            let ax: f64 = (0..3).map(|j| a[i * 3 + j] * x[j]).sum();
            assert!((ax - b[i]).abs() < 1e-12);
        }
        assert!(solve_dense_spd(&[1.0, 2.0, 2.0, 1.0], &[1.0, 1.0]).is_none());
    }
}
