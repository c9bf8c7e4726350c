//! Stage 4b, `keyframes`: copies of the accumulated model with their poses, re-anchoring of the
//! live frame to them, and their pose graph, so that the world frame does not drift.
//!
//! - **Keyframe**: the model (accumulated depth and intensity at the model camera, and their
//!   pyramid and normals by `maps`' kernels) right after a frame merged into it, with that
//!   frame's pose. A host copy of its coarsest tracked level's depth (160x120 at 3 levels)
//!   serves the overlap test.
//! - **Overlap** of the current view with a keyframe (on the host): of the current depth's
//!   points sampled every `stride` pixels (depth within tracking's range), the share that
//!   land, at the tracked pose, inside the keyframe's image within tracking.max_distance of
//!   its depth there: the share of the view whose points could pair with the keyframe's in
//!   projective ICP.
//! - **Anchor**: the keyframe a frame's pose is tied to. When the view's overlap with every
//!   keyframe is below `overlap`, the frame is aligned to the best one (the consecutive edge)
//!   and becomes a keyframe after it merged into the model. When another keyframe's overlap
//!   beats the anchor's by `switch_margin` (a revisit), the frame is aligned to it with the
//!   same ICP kernels as tracking (scope `keyframes`), an edge joins the two keyframes, the
//!   pose graph is optimised, and the frame re-anchors there. Every `realign_every` frames
//!   the frame is aligned to its anchor again (off by default). An alignment's pose (the
//!   keyframe's pose times the aligned motion) is fused with the tracked pose by their
//!   covariances ([`fuse`]): the tracked pose's grows with each frame's tracking covariance
//!   since the last alignment, carried to the world frame. The tracker's pose and model
//!   camera move by the same correction (kept rigid).
//! - **Edges**: an alignment of frame c to keyframe b gives Z_bc and the 6x6 Gauss-Newton
//!   system H of its last iteration; its information is H / s^2, with s^2 the mean squared
//!   point-to-plane residual of its inliers (the Gauss-Newton covariance,
//!   `System::information`). A new keyframe's edge is its alignment to the best keyframe. A revisit from
//!   anchor a joins b and a by Z_bc (T_a^-1 T_c)^-1, through the tracked motion since a.
//! - **Lost and found**: while tracking is lost, each frame whose view (at the held pose)
//!   overlaps a keyframe by at least tracking.min_inlier_share is aligned to the best one with
//!   the full iteration ladder; on success it is `relocated`: the pose is the keyframe's times
//!   the alignment, in the same world, and the model starts anew from that frame there. For
//!   `relocate_for` lost frames the model is not re-initialised in an unrelated world.
//! - **Eviction**: at `max_keyframes`, the keyframe anchored to least recently is removed
//!   (ties: the oldest), never the first (the world) nor the anchor; the pose graph keeps its
//!   neighbours connected through it ([`graph::PoseGraph::remove_node`]), and its buffers
//!   take the new keyframe, so memory stops growing at the cap.

pub mod graph;

use std::sync::Arc;

use glam::{DMat4, DVec3};
use serde::Serialize;

use crate::camera::{level_intrinsics, level_size, Intrinsics};
use crate::config::{KeyframesConfig, TrackingConfig};
use crate::error::Result;
use crate::gpu::{Buffer, Context, Memory, Profiler};
use crate::pose::{orthonormal, rigid_inverse};
use crate::stages::accumulate::Accumulate;
use crate::stages::maps::{MapSet, Maps};
use crate::stages::tracking::{
    ColourWarp, Solve, Tracking, TrackingHealth, TrackingResult, TrackingState,
};
use graph::{adjoint, congruent6, inverse6, mul6, Edge, PoseGraph};

/// Standard deviation assumed for an edge that no alignment measured (a keyframe made where
/// the alignment to its neighbour failed): 0.01 rad and 0.01 m, a weak tie that any aligned
/// edge outweighs.
const UNALIGNED_SIGMA: f64 = 0.01;

/// Fuses the tracked pose (covariance `tracked_cov`, world frame; `None`: unknown) with a
/// measured one (`measured_cov`) on the tangent space at the tracked pose:
/// `exp(K log(measured tracked^-1)) tracked` with the gain `K = P (P + Q)^-1`. Without a
/// tracked covariance the measurement is taken; without a measured one, the tracked pose.
/// Returns the pose and its covariance.
fn fuse(
    tracked: &DMat4,
    tracked_cov: Option<&[[f64; 6]; 6]>,
    measured: &DMat4,
    measured_cov: Option<&[[f64; 6]; 6]>,
) -> (DMat4, Option<[[f64; 6]; 6]>) {
    let (Some(p), Some(q)) = (tracked_cov, measured_cov) else {
        return match measured_cov {
            Some(q) => (*measured, Some(*q)),
            None => (*tracked, tracked_cov.copied()),
        };
    };
    let sum: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| p[i][j] + q[i][j]));
    let Some(inv) = inverse6(&sum) else {
        return (*measured, Some(*q));
    };
    let gain = mul6(p, &inv);
    let d = graph::log(&(*measured * rigid_inverse(tracked)));
    let step: [f64; 6] = std::array::from_fn(|i| (0..6).map(|j| gain[i][j] * d[j]).sum());
    let kp = mul6(&gain, p);
    let cov = std::array::from_fn(|i| std::array::from_fn(|j| p[i][j] - kp[i][j]));
    (crate::pose::update_matrix(&step) * *tracked, Some(cov))
}

/// One keyframe.
pub struct Keyframe {
    /// Its number, in creation order (keyframes.txt, frames.csv).
    pub id: usize,
    /// The frame it was made from, and that frame's timestamp.
    pub frame: usize,
    pub timestamp: f64,
    maps: MapSet,
    /// The coarse level's depth, on the host (the overlap test).
    grid: Vec<f32>,
    /// The last frame anchored to it (the eviction order).
    last_used: usize,
}

/// What report.json says of the keyframes.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq, Eq)]
pub struct KeyframeStats {
    /// Keyframes kept at the end.
    pub count: usize,
    pub created: usize,
    pub evicted: usize,
    /// Edges between a keyframe and another one revisited.
    pub revisit_edges: usize,
    /// Pose-graph optimisations run.
    pub optimisations: usize,
    /// Alignments of a frame to a keyframe (all kinds), and those refused.
    pub alignments: usize,
    pub refused: usize,
    /// Lost frames found again.
    pub relocations: usize,
}

/// A frame's alignment to a keyframe.
struct Alignment {
    /// Z_kc: the frame's pose in the keyframe's camera frame.
    z: DMat4,
    info: [[f64; 6]; 6],
    health: TrackingHealth,
}

/// A keyframe to make once the frame has merged into the model.
struct Pending {
    pose: DMat4,
    frame: usize,
    timestamp: f64,
    /// The edge from an existing keyframe (index), its measurement and information.
    edge: Option<(usize, DMat4, [[f64; 6]; 6])>,
}

/// The GPU pieces an alignment uses (the engine's).
pub struct Gpu<'a> {
    pub ctx: &'a Arc<Context>,
    pub profiler: &'a mut Profiler,
    pub tracking: &'a mut Tracking,
    pub frame_maps: &'a MapSet,
    pub k: &'a Intrinsics,
}

/// The keyframes stage.
pub struct Keyframes {
    cfg: KeyframesConfig,
    /// Tracking's configuration with the alignment's iterations.
    align: TrackingConfig,
    keyframes: Vec<Keyframe>,
    /// Node k is keyframe k.
    graph: PoseGraph,
    anchor: Option<usize>,
    since_alignment: u32,
    lost_for: u32,
    /// The covariance (world frame) of the live pose against its anchor's, grown by each
    /// tracked frame's motion since the last alignment; `None` when unknown.
    odometry: Option<[[f64; 6]; 6]>,
    pending: Option<Pending>,
    grid_read: Buffer<f32>,
    grid_level: usize,
    width: u32,
    height: u32,
    levels: u32,
    next_id: usize,
    stats: KeyframeStats,
}

impl Keyframes {
    /// The stage for `width` x `height` frames with `levels` pyramid levels.
    pub fn new(
        ctx: &Arc<Context>,
        cfg: &KeyframesConfig,
        tracking: &TrackingConfig,
        width: u32,
        height: u32,
        levels: u32,
    ) -> Result<Self> {
        let grid_level = (levels as usize).clamp(1, 3) - 1;
        let (gw, gh) = level_size(width, height, grid_level as u32);
        let mut align = tracking.clone();
        align.iterations = cfg.iterations.clone();
        Ok(Keyframes {
            cfg: cfg.clone(),
            align,
            keyframes: Vec::new(),
            graph: PoseGraph::default(),
            anchor: None,
            since_alignment: 0,
            lost_for: 0,
            odometry: None,
            pending: None,
            grid_read: Buffer::new(
                ctx,
                "keyframes.grid.read",
                (gw * gh) as usize,
                Memory::Readback,
            )?,
            grid_level,
            width,
            height,
            levels,
            next_id: 0,
            stats: KeyframeStats::default(),
        })
    }

    /// Profiler scopes one frame can add: one alignment, and one keyframe made.
    pub fn scopes(cfg: &KeyframesConfig) -> u32 {
        cfg.iterations.iter().sum::<u32>() + 2
    }

    /// Whether the stage is on (`keyframes.enabled`).
    pub fn enabled(&self) -> bool {
        self.cfg.enabled
    }

    /// The run's figures so far.
    pub fn stats(&self) -> KeyframeStats {
        KeyframeStats {
            count: self.keyframes.len(),
            ..self.stats
        }
    }

    /// Every keyframe's (id, timestamp, pose), in id order.
    pub fn poses(&self) -> Vec<(usize, f64, DMat4)> {
        self.keyframes
            .iter()
            .zip(&self.graph.poses)
            .map(|(kf, p)| (kf.id, kf.timestamp, *p))
            .collect()
    }

    /// The current depth's points (camera frame) sampled every `stride` pixels, with depth in
    /// tracking's range.
    fn sample(&self, depth: &[f32], width: u32, height: u32, k: &Intrinsics) -> Vec<DVec3> {
        let s = self.cfg.stride as usize;
        let (lo, hi) = (self.align.depth_min, self.align.depth_max);
        let (w, h) = (width as usize, height as usize);
        let mut points = Vec::with_capacity((w / s + 1) * (h / s + 1));
        for y in (s / 2..h).step_by(s) {
            for x in (s / 2..w).step_by(s) {
                let z = depth[y * w + x];
                if z >= lo && z <= hi {
                    let z = z as f64;
                    points.push(DVec3::new(
                        (x as f64 - k.cx) / k.fx * z,
                        (y as f64 - k.cy) / k.fy * z,
                        z,
                    ));
                }
            }
        }
        points
    }

    /// The overlap of `points` (camera frame, camera at `pose`) with keyframe `index`.
    fn overlap(&self, index: usize, pose: &DMat4, points: &[DVec3], k: &Intrinsics) -> f64 {
        if points.is_empty() {
            return 0.0;
        }
        let kf = &self.keyframes[index];
        let t = rigid_inverse(&self.graph.poses[index]) * *pose;
        let kl = level_intrinsics(k, self.grid_level as u32);
        let (gw, gh) = level_size(self.width, self.height, self.grid_level as u32);
        let max = self.align.max_distance as f64;
        let hits = points
            .iter()
            .filter(|p| {
                let q = t.transform_point3(**p);
                if q.z <= 0.0 {
                    return false;
                }
                let u = (kl.fx * q.x / q.z + kl.cx + 0.5).floor();
                let v = (kl.fy * q.y / q.z + kl.cy + 0.5).floor();
                if !(u >= 0.0 && v >= 0.0 && u < gw as f64 && v < gh as f64) {
                    return false;
                }
                let d = kf.grid[v as usize * gw as usize + u as usize] as f64;
                d > 0.0 && (q.z - d).abs() <= max
            })
            .count();
        hits as f64 / points.len() as f64
    }

    /// Aligns the current frame to keyframe `index` from `t_kc` (the frame's pose in the
    /// keyframe's camera), with `colour_from_depth` the frame's depth -> colour transform.
    fn align(
        &mut self,
        gpu: &mut Gpu<'_>,
        index: usize,
        t_kc: DMat4,
        colour_from_depth: Option<DMat4>,
    ) -> Result<Option<Alignment>> {
        let kf = &self.keyframes[index];
        let levels = gpu
            .frame_maps
            .levels
            .len()
            .min(kf.maps.levels.len())
            .min(self.align.iterations.len());
        let mut solve = Solve::new(t_kc, 0.0, 0.0, None, levels, &self.align);
        let colour = colour_from_depth.map(|from_depth| ColourWarp {
            from_depth,
            scale: 0.0,
        });
        while let Some(mut it) = solve.next_iteration() {
            it.colour = colour;
            let tracking = &*gpu.tracking;
            let (frame_maps, model, k) = (gpu.frame_maps, &kf.maps, gpu.k);
            gpu.ctx.submit(Some(gpu.profiler), |rec| {
                rec.scope("keyframes", |rec| {
                    tracking.record_iteration(rec, &it, frame_maps, model, k)
                });
                Ok(())
            })?;
            solve.update(gpu.tracking.read_system()?);
        }
        self.stats.alignments += 1;
        let health = solve.health();
        let z = solve.t_mc();
        let ok = health.passes(&self.align) && z.is_finite();
        let Some(s) = solve.last_system().filter(|_| ok) else {
            self.stats.refused += 1;
            return Ok(None);
        };
        Ok(Some(Alignment {
            z,
            info: s.information(),
            health,
        }))
    }

    /// Whether an alignment's pose `aligned` is close enough to the tracked `pose` to trust.
    fn within_correction(&self, aligned: &DMat4, pose: &DMat4) -> bool {
        let d = rigid_inverse(pose) * *aligned;
        d.w_axis.truncate().length() <= self.cfg.max_correction
            && crate::pose::rotation_angle(&d) <= self.cfg.max_correction
    }

    /// The keyframe hook after tracking: re-anchors the tracked frame (`result`, from
    /// `capture`'s depth) to a keyframe when a rule above asks, possibly adds an edge and
    /// optimises the graph, and moves the tracker by the correction; tries to find a lost
    /// frame again. Returns the frame's result as the later stages use it (its pose, its
    /// state, its anchor).
    #[allow(clippy::too_many_arguments)]
    pub fn anchor(
        &mut self,
        gpu: &mut Gpu<'_>,
        depth: &[f32],
        width: u32,
        height: u32,
        frame: usize,
        timestamp: f64,
        mut result: TrackingResult,
    ) -> Result<TrackingResult> {
        if !self.cfg.enabled || result.state == TrackingState::Given {
            return Ok(result);
        }
        let k = *gpu.k;
        let points = self.sample(depth, width, height, &k);
        if result.state == TrackingState::Lost {
            self.anchor = None;
            self.lost_for += 1;
            if let Some(found) = self.relocate(gpu, &points, frame, timestamp, &result)? {
                self.lost_for = 0;
                return Ok(found);
            }
            if result.reinitialised && !self.keyframes.is_empty() {
                if self.lost_for < self.cfg.relocate_for {
                    // Stay lost in this world: keep the model, try again next frame.
                    result.reinitialised = false;
                } else {
                    self.lost_for = 0;
                }
            }
            return Ok(result);
        }
        self.lost_for = 0;
        // The frame's motion from the model camera, as a covariance in the world frame.
        let motion = result
            .information
            .and_then(|i| inverse6(&i))
            .map(|c| congruent6(&adjoint(&result.pose), &c));
        self.odometry = match (self.odometry, motion) {
            (Some(o), Some(m)) => Some(std::array::from_fn(|i| {
                std::array::from_fn(|j| o[i][j] + m[i][j])
            })),
            _ => None,
        };
        if self.keyframes.is_empty() {
            // The first keyframe is this frame's (the world's); it anchors itself.
            self.odometry = Some([[0.0; 6]; 6]);
            self.pending = Some(Pending {
                pose: result.pose,
                frame,
                timestamp,
                edge: None,
            });
            result.keyframe = Some(self.next_id);
            return Ok(result);
        }
        let overlaps: Vec<f64> = (0..self.keyframes.len())
            .map(|i| self.overlap(i, &result.pose, &points, &k))
            .collect();
        // The best keyframe: the largest overlap, the oldest on a tie.
        let best =
            (0..overlaps.len()).fold(0, |b, i| if overlaps[i] > overlaps[b] { i } else { b });
        let anchor_overlap = self.anchor.map(|a| overlaps[a]);
        self.since_alignment += 1;
        let new_keyframe = overlaps[best] < self.cfg.overlap;
        let revisit = !new_keyframe
            && match (self.anchor, anchor_overlap) {
                (Some(a), Some(o)) => a != best && overlaps[best] > o + self.cfg.switch_margin,
                _ => true,
            };
        let realign = self.cfg.realign_every > 0 && self.since_alignment >= self.cfg.realign_every;
        let target = if new_keyframe || revisit {
            Some(best)
        } else if realign {
            self.anchor
        } else {
            None
        };
        let tracked = result.pose;
        let mut aligned = None;
        if let Some(b) = target.filter(|&b| overlaps[b] >= self.align.min_inlier_share) {
            let t_bc = rigid_inverse(&self.graph.poses[b]) * tracked;
            if let Some(al) = self.align(gpu, b, t_bc, result.colour_from_depth)? {
                if self.within_correction(&(self.graph.poses[b] * al.z), &tracked) {
                    aligned = Some((b, al));
                } else {
                    self.stats.refused += 1;
                }
            }
        }
        if let Some((b, al)) = &aligned {
            let b = *b;
            // The tracked pose, moved with its anchor by the optimisation.
            let mut base = tracked;
            if revisit {
                if let Some(a) = self.anchor.filter(|&a| a != b) {
                    // b -> a through the frame: Z_bc (T_a^-1 T_c)^-1.
                    let t_ac = rigid_inverse(&self.graph.poses[a]) * tracked;
                    self.graph.edges.push(Edge {
                        i: b,
                        j: a,
                        z: al.z * rigid_inverse(&t_ac),
                        info: al.info,
                    });
                    self.stats.revisit_edges += 1;
                    let before = self.graph.poses[a];
                    self.graph
                        .optimise(self.cfg.graph_iterations, self.cfg.robust_scale);
                    self.stats.optimisations += 1;
                    base = self.graph.poses[a] * rigid_inverse(&before) * tracked;
                }
            }
            // The alignment's pose, fused with the tracked one by their covariances.
            let measured = self.graph.poses[b] * al.z;
            let aligned_cov =
                inverse6(&al.info).map(|c| congruent6(&adjoint(&self.graph.poses[b]), &c));
            let (pose, cov) = fuse(
                &base,
                self.odometry.as_ref(),
                &measured,
                aligned_cov.as_ref(),
            );
            self.odometry = cov;
            let pose = orthonormal(&pose);
            gpu.tracking
                .state
                .correct(&(pose * rigid_inverse(&tracked)));
            result.pose = pose;
            self.anchor = Some(b);
            self.since_alignment = 0;
            if new_keyframe {
                self.pending = Some(Pending {
                    pose,
                    frame,
                    timestamp,
                    edge: Some((b, al.z, al.info)),
                });
            }
        } else if new_keyframe {
            // Not aligned: a weak edge by the tracked motion from the best keyframe.
            let info = std::array::from_fn(|a| {
                std::array::from_fn(|c| {
                    if a == c {
                        1.0 / (UNALIGNED_SIGMA * UNALIGNED_SIGMA)
                    } else {
                        0.0
                    }
                })
            });
            let z = rigid_inverse(&self.graph.poses[best]) * tracked;
            self.pending = Some(Pending {
                pose: tracked,
                frame,
                timestamp,
                edge: Some((best, z, info)),
            });
        }
        if let Some(a) = self.anchor {
            self.keyframes[a].last_used = frame;
            result.keyframe = Some(self.keyframes[a].id);
        }
        Ok(result)
    }

    /// Tries to find the lost frame (`result`, pose held) again: aligns it to the keyframe its
    /// view overlaps most at the held pose, when that overlap is at least tracking's minimum
    /// inlier share.
    fn relocate(
        &mut self,
        gpu: &mut Gpu<'_>,
        points: &[DVec3],
        frame: usize,
        timestamp: f64,
        result: &TrackingResult,
    ) -> Result<Option<TrackingResult>> {
        if self.keyframes.is_empty() {
            return Ok(None);
        }
        let k = *gpu.k;
        let held = result.pose;
        let overlaps: Vec<f64> = (0..self.keyframes.len())
            .map(|i| self.overlap(i, &held, points, &k))
            .collect();
        let best =
            (0..overlaps.len()).fold(0, |b, i| if overlaps[i] > overlaps[b] { i } else { b });
        if overlaps[best] < self.align.min_inlier_share {
            return Ok(None);
        }
        let t_bc = rigid_inverse(&self.graph.poses[best]) * held;
        let Some(al) = self.align(gpu, best, t_bc, None)? else {
            return Ok(None);
        };
        let pose = self.graph.poses[best] * al.z;
        gpu.tracking.state.relocate(&pose, timestamp);
        self.odometry =
            inverse6(&al.info).map(|c| congruent6(&adjoint(&self.graph.poses[best]), &c));
        self.stats.relocations += 1;
        self.anchor = Some(best);
        self.since_alignment = 0;
        self.keyframes[best].last_used = frame;
        Ok(Some(TrackingResult {
            pose,
            state: TrackingState::Relocated,
            health: Some(al.health),
            reinitialised: false,
            colour_from_depth: None,
            keyframe: Some(self.keyframes[best].id),
            information: None,
        }))
    }

    /// After the frame merged into the model: makes the keyframe the hook asked for, from the
    /// model (`accumulate`'s map at the model camera), its pyramid and normals by `maps`.
    pub fn store(
        &mut self,
        ctx: &Arc<Context>,
        profiler: &mut Profiler,
        maps: &Maps,
        accumulate: &Accumulate,
        k: &Intrinsics,
    ) -> Result<()> {
        let Some(mut p) = self.pending.take() else {
            return Ok(());
        };
        // At the cap: the least recently anchored (never the first, nor the anchor) goes, and
        // its buffers take the new keyframe.
        let mut recycled = None;
        if self.keyframes.len() >= self.cfg.max_keyframes {
            let from = p.edge.map(|e| e.0);
            let victim = (1..self.keyframes.len())
                .filter(|&i| Some(i) != self.anchor && Some(i) != from)
                .min_by_key(|&i| (self.keyframes[i].last_used, i));
            if let Some(v) = victim {
                let kf = self.keyframes.remove(v);
                self.graph.remove_node(v);
                self.anchor = self.anchor.map(|a| if a > v { a - 1 } else { a });
                self.stats.evicted += 1;
                recycled = Some(kf.maps);
                if let Some(e) = p.edge.as_mut().filter(|e| e.0 > v) {
                    e.0 -= 1;
                }
            }
        }
        self.make(ctx, profiler, maps, accumulate, k, p, recycled)
    }

    #[allow(clippy::too_many_arguments)]
    fn make(
        &mut self,
        ctx: &Arc<Context>,
        profiler: &mut Profiler,
        maps: &Maps,
        accumulate: &Accumulate,
        k: &Intrinsics,
        p: Pending,
        recycled: Option<MapSet>,
    ) -> Result<()> {
        let set = match recycled {
            Some(set) => set,
            None => MapSet::new(
                ctx,
                &format!("keyframes.{}", self.next_id),
                self.width,
                self.height,
                self.levels,
            )?,
        };
        let grid_level = self.grid_level;
        let grid_read = &self.grid_read;
        ctx.submit(Some(profiler), |rec| {
            rec.scope("keyframes", |rec| {
                rec.copy(accumulate.depth(), &set.levels[0].depth);
                rec.copy(accumulate.intensity(), &set.levels[0].intensity);
                maps.record(rec, &set, k);
                rec.copy(&set.levels[grid_level].depth, grid_read);
            });
            Ok(())
        })?;
        let grid = self.grid_read.read()?.to_vec();
        let index = self.keyframes.len();
        self.keyframes.push(Keyframe {
            id: self.next_id,
            frame: p.frame,
            timestamp: p.timestamp,
            maps: set,
            grid,
            last_used: p.frame,
        });
        self.next_id += 1;
        self.stats.created += 1;
        self.graph.poses.push(p.pose);
        if let Some((from, z, info)) = p.edge {
            self.graph.edges.push(Edge {
                i: from,
                j: index,
                z,
                info,
            });
        }
        self.anchor = Some(index);
        self.since_alignment = 0;
        Ok(())
    }
}
