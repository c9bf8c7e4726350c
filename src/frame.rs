//! The per-frame schedule: runs the stages in DESIGN.md's order on the one queue.
//!
//! Submits per frame: one for source, bilateral and maps; one per Gauss-Newton iteration of
//! tracking (each reads its 6x6 system back); one for accumulate, envbox and lights (whose cell
//! sums are read back). The profiler adds up each stage's scopes across them.

use std::sync::Arc;

use glam::DMat4;

use crate::camera::Intrinsics;
use crate::capture::Capture;
use crate::config::{Config, VirtualObject};
use crate::error::Result;
use crate::gpu::{Buffer, Context, FrameTimings, Memory, Profiler};
use crate::stages::accumulate::Accumulate;
use crate::stages::bilateral::Bilateral;
use crate::stages::envbox::Envbox;
use crate::stages::keyframes::{self, Keyframes};
use crate::stages::lights::{Lights, ObjectLights};
use crate::stages::maps::{MapSet, Maps};
use crate::stages::source::Source;
use crate::stages::tracking::{Begin, Tracking, TrackingResult, TrackingState};

/// Profiler scopes in one frame besides tracking's one per Gauss-Newton iteration (7 stages
/// now, with room to spare).
const STAGE_SCOPES: u32 = 32;

/// What the host reads back of a frame.
#[derive(Clone, Debug, Default)]
pub struct Readback {
    /// The filtered depth (metres), when asked for (the raw depth is the frame's own).
    pub filtered_depth: Option<Vec<f32>>,
}

/// Everything a frame produced.
#[derive(Clone, Debug)]
pub struct FrameOutput {
    pub timings: FrameTimings,
    pub readback: Readback,
    /// The frame's pose and tracking health (state `Given` for a pose from `--poses`).
    pub tracking: TrackingResult,
    /// Per object: its lights after this frame, and its box's coverage.
    pub lights: Vec<ObjectLights>,
}

impl FrameOutput {
    /// The camera-to-world pose `T_wc` of the frame.
    pub fn pose(&self) -> DMat4 {
        self.tracking.pose
    }
}

/// The engine: every stage's kernels and persistent state for one image size.
pub struct Engine {
    ctx: Arc<Context>,
    profiler: Profiler,
    width: u32,
    height: u32,
    source: Source,
    bilateral: Bilateral,
    maps: Maps,
    tracking: Tracking,
    accumulate: Accumulate,
    keyframes: Keyframes,
    /// The current frame's maps; level 0's depth is the bilateral output.
    frame_maps: MapSet,
    /// The model's maps (the accumulated map at the model camera).
    model_maps: MapSet,
    filtered_read: Buffer<f32>,
    config: Config,
    /// The environment boxes and their lights, once the objects are placed.
    boxes: Option<(Envbox, Lights)>,
}

impl Engine {
    /// Creates every stage for `width` x `height` frames, after checking `config`'s values.
    pub fn new(ctx: &Arc<Context>, config: &Config, width: u32, height: u32) -> Result<Self> {
        config.validate()?;
        let n = (width * height) as usize;
        let levels = config.maps.levels;
        Ok(Engine {
            ctx: ctx.clone(),
            profiler: Profiler::new(
                ctx,
                STAGE_SCOPES
                    + config.tracking.iterations.iter().sum::<u32>()
                    + Keyframes::scopes(&config.keyframes),
            )?,
            width,
            height,
            source: Source::new(ctx, width, height)?,
            bilateral: Bilateral::new(ctx, &config.bilateral)?,
            maps: Maps::new(ctx, &config.maps)?,
            tracking: Tracking::new(ctx, &config.tracking, width, height)?,
            accumulate: Accumulate::new(ctx, &config.accumulate, width, height)?,
            keyframes: Keyframes::new(
                ctx,
                &config.keyframes,
                &config.tracking,
                width,
                height,
                levels,
            )?,
            frame_maps: MapSet::new(ctx, "maps.frame", width, height, levels)?,
            model_maps: MapSet::new(ctx, "maps.model", width, height, levels)?,
            filtered_read: Buffer::new(ctx, "readback.filtered_depth", n, Memory::Readback)?,
            config: config.clone(),
            boxes: None,
        })
    }

    /// Places the virtual objects: from now on every frame updates their environment boxes
    /// and lights.
    pub fn set_objects(&mut self, objects: &[VirtualObject]) -> Result<()> {
        let points = (self.width * self.height) as usize;
        let envbox = Envbox::new(&self.ctx, &self.config.envbox, objects, points)?;
        let lights = Lights::new(&self.ctx, &self.config.lights, &envbox)?;
        self.boxes = Some((envbox, lights));
        Ok(())
    }

    /// The environment boxes, once the objects are placed.
    pub fn envbox(&self) -> Option<&Envbox> {
        self.boxes.as_ref().map(|b| &b.0)
    }

    /// The Vulkan context.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Runs every stage on `frame`, in DESIGN.md's order: [`Engine::prepare`],
    /// [`Engine::track`], [`Engine::integrate`]. With `given` (a `--poses` pose, camera to
    /// world), the pose replaces tracking; otherwise the frame is tracked against the
    /// accumulated model. Reads back the filtered depth when `read_depth`.
    pub fn process(
        &mut self,
        frame: &Capture,
        given: Option<&DMat4>,
        read_depth: bool,
    ) -> Result<FrameOutput> {
        self.source.upload(frame)?;
        self.profiler.begin_frame();
        let k = frame.intrinsics;
        let track = given.is_none();
        // The model's pose before this frame moves it: the camera its maps are seen from.
        let model_pose = self.tracking.state.model_pose();
        self.prepare(frame, track, read_depth)?;
        let result = match given {
            Some(pose) => TrackingResult {
                pose: *pose,
                state: TrackingState::Given,
                health: None,
                reinitialised: false,
                colour_from_depth: None,
                keyframe: None,
                information: None,
            },
            None => self.track(frame)?,
        };
        let tracked_pose = result.pose;
        let result = self.anchor(frame, result)?;
        // Eq. 1 merges a frame into the model when it was tracked, at the tracked motion (or
        // starts the model, also where a lost frame was found again); the boxes take every
        // frame whose pose is trusted, never a lost one.
        let merge = match (track, result.state, result.reinitialised) {
            (true, _, true) | (true, TrackingState::Relocated, _) => Some(None),
            (true, TrackingState::Ok, false) => Some(Some(tracked_pose.inverse() * model_pose)),
            _ => None,
        };
        let update_boxes = result.state != TrackingState::Lost;
        self.integrate(&result, merge, update_boxes, &k)?;
        let Engine {
            ctx,
            profiler,
            maps,
            accumulate,
            keyframes,
            ..
        } = self;
        keyframes.store(ctx, profiler, maps, accumulate, &k)?;
        let timings = self.profiler.end_frame()?;
        let filtered_depth = if read_depth {
            Some(self.filtered_read.read()?.to_vec())
        } else {
            None
        };
        let lights = match self.boxes.as_mut() {
            Some((envbox, lights)) if update_boxes => lights.update(frame.index, envbox)?,
            Some((_, lights)) => lights.last().to_vec(),
            None => Vec::new(),
        };
        Ok(FrameOutput {
            timings,
            readback: Readback { filtered_depth },
            tracking: result,
            lights,
        })
    }

    /// Submit 1: `source` (the upload's resampling), `bilateral` and, when tracking, `maps` of
    /// the frame and of the model.
    fn prepare(&mut self, frame: &Capture, track: bool, read_depth: bool) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let k = frame.intrinsics;
        let has_model = track && self.tracking.state.has_model();
        let lens = self.config.source.colour_lens(frame.colour_distortion).0;
        let Engine {
            ctx,
            profiler,
            source,
            bilateral,
            maps,
            frame_maps,
            model_maps,
            accumulate,
            filtered_read,
            ..
        } = self;
        ctx.submit(Some(profiler), |rec| {
            source.record(rec, &k, lens.as_ref());
            let filtered = &frame_maps.levels[0].depth;
            bilateral.record(rec, &source.depth, filtered, w, h);
            if track {
                rec.scope("maps", |rec| {
                    maps.record_intensity(rec, &source.colour, frame_maps, &k);
                    maps.record(rec, frame_maps, &k);
                    if has_model {
                        rec.copy(accumulate.depth(), &model_maps.levels[0].depth);
                        rec.copy(accumulate.intensity(), &model_maps.levels[0].intensity);
                        maps.record(rec, model_maps, &k);
                    }
                });
            }
            if read_depth {
                rec.copy(filtered, filtered_read);
            }
            Ok(())
        })
    }

    /// Submits 2 to n: `tracking`, one submit per Gauss-Newton iteration (each reads its 6x6
    /// system back), coarse to fine.
    fn track(&mut self, frame: &Capture) -> Result<TrackingResult> {
        let k = frame.intrinsics;
        // The colour's time against the depth's, when tracking is to correct for it.
        let colour_dt = frame.colour_timestamp - frame.timestamp;
        let colour_dt =
            (self.config.maps.colour_time_warp && colour_dt != 0.0).then_some(colour_dt);
        let Engine {
            ctx,
            profiler,
            tracking,
            frame_maps,
            model_maps,
            ..
        } = self;
        let mut solve = match tracking.begin(frame_maps, model_maps, frame.timestamp, colour_dt) {
            Begin::Started(result) => return Ok(result),
            Begin::Solve(solve) => solve,
        };
        while let Some(it) = solve.next_iteration() {
            ctx.submit(Some(profiler), |rec| {
                rec.scope("tracking", |rec| {
                    tracking.record_iteration(rec, &it, frame_maps, model_maps, &k)
                });
                Ok(())
            })?;
            solve.update(tracking.read_system()?);
        }
        Ok(tracking.finish(&solve, frame.timestamp))
    }

    /// The keyframe hook (`stages::keyframes`): re-anchors the tracked frame to a keyframe,
    /// or finds a lost one again; its alignments are submits of their own.
    fn anchor(&mut self, frame: &Capture, result: TrackingResult) -> Result<TrackingResult> {
        let k = frame.intrinsics;
        let Engine {
            ctx,
            profiler,
            tracking,
            frame_maps,
            keyframes,
            ..
        } = self;
        let mut gpu = keyframes::Gpu {
            ctx,
            profiler,
            tracking,
            frame_maps,
            k: &k,
        };
        let (w, h) = (frame.width, frame.height);
        keyframes.anchor(
            &mut gpu,
            &frame.depth,
            w,
            h,
            frame.index,
            frame.timestamp,
            result,
        )
    }

    /// The keyframes' figures and final poses (report.json, keyframes.txt).
    pub fn keyframes(&self) -> &Keyframes {
        &self.keyframes
    }

    /// The last submit: `accumulate` (eq. 1, when `merge`: `Some(None)` starts the model,
    /// `Some(Some(t_cm))` merges at the current -> model camera motion), then `envbox` and
    /// `lights` of every object when `update_boxes`.
    fn integrate(
        &mut self,
        result: &TrackingResult,
        merge: Option<Option<DMat4>>,
        update_boxes: bool,
        k: &Intrinsics,
    ) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let Engine {
            ctx,
            profiler,
            accumulate,
            frame_maps,
            model_maps,
            source,
            boxes,
            ..
        } = self;
        if merge.is_none() && !(update_boxes && boxes.is_some()) {
            return Ok(());
        }
        let l0 = &frame_maps.levels[0];
        ctx.submit(Some(profiler), |rec| {
            if let Some(t_cm) = merge {
                // The model takes the intensity at the depth's time, by the tracked motion.
                let motion = t_cm.as_ref().map(|t| (t, &model_maps.levels[0].normal));
                let colour = result.colour_from_depth.as_ref();
                accumulate.record(rec, &l0.depth, &l0.intensity, motion, colour, k);
            }
            if let Some((envbox, lights)) = boxes.as_ref().filter(|_| update_boxes) {
                let colour = result.colour_from_depth.as_ref();
                let (depth, pose) = (&l0.depth, &result.pose);
                envbox.record(rec, depth, &source.colour, colour, pose, k, (w, h));
                lights.record(rec, envbox);
            }
            Ok(())
        })
    }
}
