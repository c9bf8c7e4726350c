//! The per-frame schedule: runs the stages in DESIGN.md's order on the one queue.
//!
//! Submits per frame: one for source, bilateral and maps; one per Gauss-Newton iteration of
//! tracking (each reads its 6x6 system back); one for accumulate, envbox and lights (whose cell
//! sums are read back); after the host's light update, one for objects, shadows and composite,
//! so that a frame is shaded with its own lights. The profiler adds up each stage's scopes
//! across them.

use std::sync::Arc;

use glam::DMat4;

use crate::camera::Intrinsics;
use crate::capture::Capture;
use crate::config::{Config, VirtualObject};
use crate::error::Result;
use crate::gpu::{Buffer, Context, FrameTimings, Memory, Profiler};
use crate::stages::accumulate::Accumulate;
use crate::stages::bilateral::Bilateral;
use crate::stages::composite::Composite;
use crate::stages::envbox::Envbox;
use crate::stages::keyframes::{self, Keyframes};
use crate::stages::lights::{cell_angle, Lights, ObjectLights};
use crate::stages::maps::{MapSet, Maps};
use crate::stages::objects::{out_of_memory, scene_object, ObjectLayer, Objects};
use crate::stages::shadows::Shadows;
use crate::stages::source::Source;
use crate::stages::tracking::{Begin, Tracking, TrackingResult, TrackingState};
use crate::stages::views::{objects_bounds, ViewObjects, Views};

/// Profiler scopes in one frame besides tracking's one per Gauss-Newton iteration (7 stages
/// now, with room to spare).
const STAGE_SCOPES: u32 = 32;

/// What the host reads back of a frame.
#[derive(Clone, Debug, Default)]
pub struct Readback {
    /// The filtered depth (metres), when asked for (the raw depth is the frame's own).
    pub filtered_depth: Option<Vec<f32>>,
    /// The composite (packed sRGB8, r in the low byte), with `output.composite_png` (or
    /// `output.stereo_png` and one view).
    pub composite: Option<Vec<u32>>,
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
    /// Lights the frame's shading and shadows used (the union over the boxes).
    pub lights_used: usize,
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
    composite: Composite,
    composite_read: Buffer<u32>,
    views: Views,
    /// The shadow factor per pixel (1: not shadowed).
    factor: Buffer<f32>,
    /// The objects' layer: premultiplied linear colour and coverage per pixel.
    layer: Buffer<[f32; 4]>,
    /// With `--poses`: the camera pose the accumulated model is at (none before the first
    /// frame). Tracked runs keep it in the tracking state.
    given_model: Option<DMat4>,
    /// The model's level 0 depth and normals hold the accumulated model as it is now (the
    /// render submit wrote them for the shadows, and no merge has run since): the next
    /// prepare need not compute them again.
    model_level0_current: bool,
    config: Config,
    /// The environment boxes and their lights, once the objects are placed.
    boxes: Option<(Envbox, Lights)>,
    /// The objects' shading and shadows, once the objects are placed.
    scene: Option<Scene>,
}

/// The stages that render the virtual objects into the frame.
struct Scene {
    objects: Objects,
    layer: ObjectLayer,
    shadows: Shadows,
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
            composite: Composite::new(ctx, width, height)?,
            composite_read: Buffer::new(ctx, "readback.composite", n, Memory::Readback)?,
            views: Views::new(ctx, &config.views, width, height)?,
            factor: Buffer::new(ctx, "shadows.factor", n, Memory::Device)?.with_texels()?,
            layer: Buffer::new(ctx, "objects.layer", n, Memory::Device)?.with_texels()?,
            given_model: None,
            model_level0_current: false,
            config: config.clone(),
            boxes: None,
            scene: None,
        })
    }

    /// Places the virtual objects: from now on every frame updates their environment boxes
    /// and lights.
    pub fn set_objects(&mut self, objects: &[VirtualObject]) -> Result<()> {
        let (ctx, cfg, w, h) = (&self.ctx, &self.config, self.width, self.height);
        let n = objects.len();
        let points = (w * h) as usize;
        let envbox =
            Envbox::new(ctx, &cfg.envbox, objects, points).map_err(|e| out_of_memory(n, e))?;
        let lights = Lights::new(ctx, &cfg.lights, &envbox).map_err(|e| out_of_memory(n, e))?;
        let records: Vec<_> = (objects.iter().enumerate())
            .map(|(i, o)| scene_object(o, i, cfg.objects.colour))
            .collect();
        let scene = (|| -> Result<Scene> {
            Ok(Scene {
                objects: Objects::new(ctx, &cfg.objects, objects, cfg.envbox.face_size, w, h)?,
                layer: ObjectLayer::new(ctx, "objects.layer", w, h)?,
                shadows: Shadows::new(ctx, &cfg.shadows, &records, w, h)?,
            })
        })()
        .map_err(|e| out_of_memory(n, e))?;
        self.boxes = Some((envbox, lights));
        self.scene = Some(scene);
        Ok(())
    }

    /// The environment boxes, once the objects are placed.
    pub fn envbox(&self) -> Option<&Envbox> {
        self.boxes.as_ref().map(|b| &b.0)
    }

    /// The last frame's composite (packed sRGB8), on the device.
    pub fn composite_image(&self) -> &Buffer<u32> {
        &self.composite.image
    }

    /// The views stage: its layout and views of the last frame (read back with
    /// `output.stereo_png`).
    pub fn views(&self) -> &Views {
        &self.views
    }

    /// The image to show: the views' layout, or the composite with one view.
    pub fn shown_image(&self) -> (&Buffer<u32>, u32, u32) {
        if self.views.active() {
            let (w, h) = self.views.layout_size();
            (&self.views.layout, w, h)
        } else {
            (&self.composite.image, self.width, self.height)
        }
    }

    /// The Vulkan context.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Runs every stage on `frame`, in DESIGN.md's order: [`Engine::prepare`],
    /// [`Engine::track`], [`Engine::integrate`]. With `given` (a `--poses` pose, camera to
    /// world), the pose replaces tracking; otherwise the frame is tracked against the
    /// accumulated model. Reads back the filtered depth when `read_depth`, the composite with
    /// `output.composite_png` and the views with `output.stereo_png`.
    pub fn process(
        &mut self,
        frame: &Capture,
        given: Option<&DMat4>,
        read_depth: bool,
    ) -> Result<FrameOutput> {
        // With one view the composite is also the stereo image.
        let out = &self.config.output;
        let read_composite = out.composite_png || (out.stereo_png && !self.views.active());
        self.source.upload(frame)?;
        self.profiler.begin_frame();
        let k = frame.intrinsics;
        let track = given.is_none();
        // The model's pose before this frame moves it: the camera its maps are seen from.
        let model_pose = match given {
            Some(_) => self.given_model,
            None => self
                .tracking
                .state
                .has_model()
                .then(|| self.tracking.state.model_pose()),
        };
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
        // A tracked frame may be re-anchored to a keyframe (given poses are the truth).
        let result = match track {
            true => self.anchor(frame, result)?,
            false => result,
        };
        // Eq. 1 merges a frame into the model when its pose is trusted (tracked, at the
        // tracked motion, or given), or starts the model (also where a lost frame was found
        // again); the boxes take every such frame, never a lost one.
        let merge = match (result.state, result.reinitialised, model_pose) {
            // A re-initialisation starts the model anew, whatever the frame's state.
            (_, true, _) => Some(None),
            (TrackingState::Lost, ..) => None,
            (TrackingState::Relocated, ..) | (_, _, None) => Some(None),
            (TrackingState::Given, false, Some(model)) => Some(Some(result.pose.inverse() * model)),
            (_, false, Some(model)) => Some(Some(tracked_pose.inverse() * model)),
        };
        if given.is_some() {
            self.given_model = Some(result.pose);
        }
        let update_boxes = result.state != TrackingState::Lost;
        self.integrate(&result, merge, update_boxes, &k)?;
        if track {
            let Engine {
                ctx,
                profiler,
                maps,
                accumulate,
                keyframes,
                ..
            } = self;
            keyframes.store(ctx, profiler, maps, accumulate, &k)?;
        }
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
        let lights_used = self.render(frame, &result, &lights, read_composite)?;
        let timings = self.profiler.end_frame()?;
        let composite = if read_composite {
            Some(self.composite_read.read()?.to_vec())
        } else {
            None
        };
        Ok(FrameOutput {
            timings,
            readback: Readback {
                filtered_depth,
                composite,
            },
            tracking: result,
            lights,
            lights_used,
        })
    }

    /// Submit 1: `source` (the upload's resampling), `bilateral` and `maps`: when tracking,
    /// of the frame and of the model (its pyramid); with given poses, only the model's normals,
    /// which eq. 1's warp needs.
    fn prepare(&mut self, frame: &Capture, track: bool, read_depth: bool) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let k = frame.intrinsics;
        let has_model = match track {
            true => self.tracking.state.has_model(),
            false => self.given_model.is_some(),
        };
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
            model_level0_current,
            ..
        } = self;
        // Level 0 of the model as the last render wrote it (its depth and normals): then only
        // the normals from level 1 on are computed.
        let current = *model_level0_current;
        let first_normal = usize::from(current);
        ctx.submit(Some(profiler), |rec| {
            source.record(rec, &k, lens.as_ref());
            let filtered = &frame_maps.levels[0].depth;
            bilateral.record(rec, &source.depth, filtered, w, h);
            if track || has_model {
                rec.scope("maps", |rec| {
                    if track {
                        maps.record_intensity(rec, &source.colour, frame_maps, &k);
                        maps.record(rec, frame_maps, &k);
                    }
                    if has_model {
                        let l0 = &model_maps.levels[0];
                        if !current {
                            rec.copy(accumulate.depth(), &l0.depth);
                        }
                        if track {
                            rec.copy(accumulate.intensity(), &l0.intensity);
                            maps.record_levels(rec, model_maps, &k, first_normal);
                        } else if !current {
                            maps.record_normal(rec, l0, &k);
                        }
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
            model_level0_current,
            ..
        } = self;
        if merge.is_none() && !(update_boxes && boxes.is_some()) {
            return Ok(());
        }
        if merge.is_some() {
            *model_level0_current = false;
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

    /// The last submit, after the host's light update (so that a frame is shaded with its own
    /// lights): `objects`, `shadows`, `composite`, then `views` (each view's mesh of the
    /// shadowed background, the objects rendered anew from its camera over it). A lost frame's
    /// composite is the plain camera image, and its views that image meshed on its own
    /// filtered depth. Returns the lights used.
    fn render(
        &mut self,
        frame: &Capture,
        result: &TrackingResult,
        lights: &[ObjectLights],
        read: bool,
    ) -> Result<usize> {
        let k = frame.intrinsics;
        let size = (self.width, self.height);
        let shade = result.state != TrackingState::Lost;
        let mut lights_used = 0;
        if let (true, Some(scene), Some((_, cells))) = (shade, self.scene.as_mut(), &self.boxes) {
            let ambient = (0..lights.len())
                .map(|i| cells.observed_mean(i))
                .collect::<Result<Vec<_>>>()?;
            let frame_mean = || mean_linear_colour(&frame.colour);
            scene.objects.update(lights, &ambient, frame_mean)?;
            let cell_angle = cell_angle(self.config.envbox.face_size, self.config.lights.cell);
            lights_used = scene.shadows.set_lights(lights, cell_angle)?;
        }
        let read_views = self.config.output.stereo_png;
        let Engine {
            ctx,
            profiler,
            source,
            composite,
            composite_read,
            views,
            factor,
            boxes,
            scene,
            accumulate,
            maps,
            model_maps,
            frame_maps,
            layer: empty_layer,
            model_level0_current,
            ..
        } = self;
        // The objects and their boxes, on a frame that shades them.
        let shading = match (shade, scene.as_ref(), boxes.as_ref()) {
            (true, Some(scene), Some((envbox, _))) => Some((scene, envbox)),
            _ => None,
        };
        ctx.submit(Some(profiler), |rec| {
            let layer = match shading {
                Some((scene, envbox)) => {
                    let depth = accumulate.depth();
                    let out = &scene.layer;
                    let pose = &result.pose;
                    scene
                        .objects
                        .record(rec, pose, &k, size, depth, envbox, out)?;
                    // The accumulated depth's normals, into the model's level 0, which the
                    // next frame's tracking then reads (model_level0_current).
                    let l0 = &model_maps.levels[0];
                    *model_level0_current = true;
                    rec.scope("shadows", |rec| {
                        rec.copy(depth, &l0.depth);
                        maps.record_normal(rec, l0, &k);
                        scene
                            .shadows
                            .record(rec, depth, &l0.normal, pose, &k, factor);
                    });
                    &out.colour
                }
                None => {
                    rec.fill(factor, 1f32.to_bits());
                    rec.fill(empty_layer, 0);
                    &*empty_layer
                }
            };
            composite.record(rec, &source.colour, factor, layer);
            if read {
                rec.copy(&composite.image, composite_read);
            }
            let mut failed = Ok(());
            let background = &composite.background;
            // A lost frame's pose is not the model's: its views mesh its own filtered depth
            // (with the plain camera image, no objects).
            let depth = match shade {
                true => accumulate.depth(),
                false => &frame_maps.levels[0].depth,
            };
            views.record_with(rec, depth, background, &k, |rec, v| {
                let (Some((scene, envbox)), Ok(())) = (shading, &failed) else {
                    return None;
                };
                let pose = result.pose * v.pose;
                let bounds = objects_bounds(scene.objects.records(), &pose, &k, size.0, size.1)?;
                let out = &scene.layer;
                failed = scene
                    .objects
                    .record(rec, &pose, &k, size, v.depth, envbox, out);
                Some(ViewObjects {
                    layer: &out.colour,
                    bounds,
                })
            });
            failed?;
            if read_views {
                views.record_readback(rec);
            }
            Ok(())
        })?;
        Ok(lights_used)
    }
}

/// The mean linear colour of an sRGB8 RGB image (L_a while a box has no observed texel).
fn mean_linear_colour(rgb: &[u8]) -> [f64; 3] {
    let table: Vec<f64> = (0..256)
        .map(|b| crate::abi::colour::srgb_to_linear(b as f32 / 255.0) as f64)
        .collect();
    let mut sum = [0.0f64; 3];
    for px in rgb.chunks_exact(3) {
        for c in 0..3 {
            sum[c] += table[px[c] as usize];
        }
    }
    let n = (rgb.len() / 3).max(1) as f64;
    sum.map(|s| s / n)
}
