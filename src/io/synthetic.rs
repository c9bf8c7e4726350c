//! The built-in synthetic room (the default input): boxes ray cast by `glsl/synthetic.comp`
//! from a known camera path, with Kinect-like depth noise. World = the first camera's frame
//! (x right, y down, z forward); the ground truth starts at the identity. The camera stands
//! 1.2 m above the floor. On the tour (the default path) it looks at the table, up at each
//! ceiling panel, at the ceiling alone, across to the window and at the red box, and back to
//! the table; "two-laps" walks twice around the table; "ceiling" looks straight up at the
//! ceiling alone and comes back (`synthetic.path`).

use std::sync::Arc;

use glam::{DMat3, DMat4, DVec3, Vec4};

use super::{FrameSource, PairingStats};
use crate::abi::synthetic::{SceneBox, SyntheticPush};
use crate::camera::Intrinsics;
use crate::capture::Capture;
use crate::config::{SyntheticConfig, SyntheticPath};
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push};
use crate::spirv;

/// A named axis-aligned box of the room, in world metres.
#[derive(Clone, Debug, serde::Serialize)]
pub struct NamedBox {
    pub name: &'static str,
    pub centre: [f64; 3],
    pub half_extent: [f64; 3],
    /// Linear RGB: albedo, or emitted colour for emitters and distractors.
    pub colour: [f64; 3],
}

/// What the room holds, for `scene.json` and the tests.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Scene {
    /// Light sources: the two ceiling panels and the window.
    pub emitters: Vec<NamedBox>,
    /// Bright things that are not lights: the white paper (within 1.5 m of the default object)
    /// and the saturated red box.
    pub distractors: Vec<NamedBox>,
    /// Everything else: the room (walls, floor, ceiling) and the furniture.
    #[serde(skip)]
    pub surfaces: Vec<(NamedBox, f32)>,
    /// The default virtual object: a sphere on the table (centre, radius), world metres.
    #[serde(skip)]
    pub default_object: ([f64; 3], f64),
}

/// The room's inner walls: x from -2.5 to 2.5, y from -1.4 (ceiling) to 1.2 (floor), z from
/// -1.5 to 4.0 (the back wall with the window).
pub const ROOM_MIN: [f64; 3] = [-2.5, -1.4, -1.5];
pub const ROOM_MAX: [f64; 3] = [2.5, 1.2, 4.0];
/// Height (y) of the table top; the table spans x in [-0.6, 0.6], z in [1.3, 2.1].
pub const TABLE_TOP_Y: f64 = 0.43;

fn nb(name: &'static str, centre: [f64; 3], half_extent: [f64; 3], colour: [f64; 3]) -> NamedBox {
    NamedBox {
        name,
        centre,
        half_extent,
        colour,
    }
}

impl Scene {
    /// The room.
    pub fn room() -> Scene {
        let c = |lo: [f64; 3], hi: [f64; 3]| {
            (
                [
                    (lo[0] + hi[0]) / 2.0,
                    (lo[1] + hi[1]) / 2.0,
                    (lo[2] + hi[2]) / 2.0,
                ],
                [
                    (hi[0] - lo[0]) / 2.0,
                    (hi[1] - lo[1]) / 2.0,
                    (hi[2] - lo[2]) / 2.0,
                ],
            )
        };
        let (room_c, room_h) = c(ROOM_MIN, ROOM_MAX);
        let top = TABLE_TOP_Y;
        let mut surfaces = vec![
            (nb("room", room_c, room_h, [0.72, 0.66, 0.58]), 0.6),
            (
                nb(
                    "table",
                    [0.0, top + 0.02, 1.7],
                    [0.6, 0.02, 0.4],
                    [0.55, 0.36, 0.2],
                ),
                0.5,
            ),
            (
                nb(
                    "sofa",
                    [-1.6, 0.95, 1.0],
                    [0.7, 0.25, 0.4],
                    [0.25, 0.3, 0.42],
                ),
                0.7,
            ),
            (
                nb(
                    "sofa_back",
                    [-1.6, 0.55, 1.33],
                    [0.7, 0.2, 0.07],
                    [0.25, 0.3, 0.42],
                ),
                0.7,
            ),
            (
                nb(
                    "cabinet",
                    [2.1, 0.7, 2.6],
                    [0.35, 0.5, 0.6],
                    [0.5, 0.42, 0.3],
                ),
                0.8,
            ),
            (
                nb(
                    "shelf",
                    [-2.3, -0.2, 3.3],
                    [0.18, 0.9, 0.5],
                    [0.4, 0.3, 0.22],
                ),
                0.8,
            ),
        ];
        for (i, (x, z)) in [(-0.55, 1.35), (0.55, 1.35), (-0.55, 2.05), (0.55, 2.05)]
            .into_iter()
            .enumerate()
        {
            let name = ["leg0", "leg1", "leg2", "leg3"][i];
            let h = (ROOM_MAX[1] - (top + 0.04)) / 2.0;
            surfaces.push((
                nb(
                    name,
                    [x, top + 0.04 + h, z],
                    [0.03, h, 0.03],
                    [0.3, 0.2, 0.12],
                ),
                0.0,
            ));
        }
        Scene {
            emitters: vec![
                nb(
                    "panel_a",
                    [-0.8, -1.38, 1.5],
                    [0.3, 0.02, 0.3],
                    [1.0, 1.0, 0.97],
                ),
                nb(
                    "panel_b",
                    [0.9, -1.38, 2.6],
                    [0.3, 0.02, 0.3],
                    [1.0, 0.99, 0.95],
                ),
                nb(
                    "window",
                    [0.8, -0.3, 3.99],
                    [0.6, 0.45, 0.02],
                    [0.93, 0.96, 1.0],
                ),
            ],
            distractors: vec![
                // Over-exposed (V >= 0.95, S <= 0.25) but 0.3 m from the default object.
                nb(
                    "white_paper",
                    [0.25, top - 0.003, 1.55],
                    [0.105, 0.003, 0.148],
                    [1.0, 1.0, 0.98],
                ),
                // Bright (V = 1) but saturated (S ~ 0.65 in sRGB).
                nb(
                    "red_box",
                    [-2.1, 0.9, 3.2],
                    [0.2, 0.3, 0.2],
                    [1.0, 0.12, 0.1],
                ),
            ],
            surfaces,
            default_object: ([0.0, top - 0.05, 1.7], 0.05),
        }
    }

    /// The room as a path sees it: on the "ceiling" path the ceiling above the camera is plain
    /// plaster (a 1 mm board without the texture, x in +-1.3 m, z in -1.0..1.15 m, clear of
    /// the panels), so that looking at it alone gives the tracker a plane of one colour:
    /// nothing to lock onto, in depth or in intensity.
    pub fn for_path(path: SyntheticPath) -> Scene {
        let mut scene = Scene::room();
        if path == SyntheticPath::Ceiling {
            let y = ROOM_MIN[1] + 0.0005;
            scene.surfaces.push((
                nb(
                    "plaster",
                    [0.0, y, 0.075],
                    [1.3, 0.0005, 1.075],
                    [0.8, 0.8, 0.78],
                ),
                0.0,
            ));
        }
        scene
    }

    fn gpu_boxes(&self) -> Vec<SceneBox> {
        let mk = |b: &NamedBox, kind: f32, texture: f32, emissive: f32| {
            let lo = DVec3::from(b.centre) - DVec3::from(b.half_extent);
            let hi = DVec3::from(b.centre) + DVec3::from(b.half_extent);
            SceneBox {
                lo: [lo.x as f32, lo.y as f32, lo.z as f32, kind],
                hi: [hi.x as f32, hi.y as f32, hi.z as f32, texture],
                colour: [
                    b.colour[0] as f32,
                    b.colour[1] as f32,
                    b.colour[2] as f32,
                    emissive,
                ],
            }
        };
        let mut v: Vec<SceneBox> = self
            .surfaces
            .iter()
            .map(|(b, tex)| mk(b, if b.name == "room" { 1.0 } else { 0.0 }, *tex, 0.0))
            .collect();
        v.extend(
            self.emitters
                .iter()
                .chain(&self.distractors)
                .map(|b| mk(b, 0.0, 0.0, 1.0)),
        );
        v
    }
}

crate::push_constants!(SyntheticPush {
    t_wc,
    intrinsics,
    width,
    height,
    frame,
    seed,
    noise,
    box_count
});

/// Camera keyframes: (time as a share of the path, position, yaw and pitch in degrees).
/// Yaw turns right (+x), pitch looks up (-y).
const KEYS: [(f64, [f64; 3], f64, f64); 8] = [
    (0.00, [0.0, 0.0, 0.0], 0.0, 0.0),     // the table and the window
    (0.12, [0.12, 0.0, 0.1], 2.0, -4.0),   // a slow start
    (0.30, [0.1, 0.0, 0.25], -32.0, 38.0), // panel A
    (0.46, [0.2, 0.0, 0.4], 16.0, 30.0),   // panel B
    (0.55, [0.2, 0.0, 0.4], 5.0, 66.0),    // the ceiling alone
    (0.68, [0.3, 0.0, 0.5], 8.0, 5.0),     // the window
    (0.84, [0.0, 0.0, 0.4], -38.0, -14.0), // the red box and the sofa
    (1.00, [0.0, 0.0, 0.3], 0.0, -17.0),   // back to the table
];

/// The "ceiling" path's keyframes: (frame at 30 Hz, position, yaw and pitch in degrees). The
/// camera starts at the table as the tour does, tilts up in 1.5 s until it looks straight up
/// (pitch 90), drifts 6 cm and turns 6 degrees there for 40 frames, and tilts back down to
/// the table. From about pitch 62 up, it sees only the ceiling between the two panels (at
/// pitch 90 a patch x in +-0.86 m, z in 0.1 +- 0.64 m, 1.4 m above the camera; the panels
/// start at z = 1.2): no less than 20 frames of a plane alone, before and after the hold.
const CEILING_KEYS: [(f64, [f64; 3], f64, f64); 6] = [
    (0.0, [0.0, 0.0, 0.0], 0.0, 0.0),      // the table and the window
    (30.0, [0.05, 0.0, 0.05], 2.0, -4.0),  // a slow start
    (75.0, [0.05, 0.0, 0.1], 0.0, 90.0),   // straight up: the ceiling alone
    (115.0, [0.1, 0.0, 0.12], 6.0, 90.0),  // held there, drifting
    (160.0, [0.06, 0.0, 0.06], 2.0, -6.0), // back down to the table
    (200.0, [0.0, 0.0, 0.0], 0.0, -10.0),  // and on it
];

/// Frames of the "ceiling" path.
pub const CEILING_FRAMES: usize = 200;

/// The "two-laps" path: frames of its smooth start (the walk speeds up from rest and the
/// camera tilts down to the table), and of each lap after it.
pub const RAMP_FRAMES: usize = 30;
pub const LAP_FRAMES: usize = 320;
/// Frames of the "two-laps" path: the start plus two laps (21.8 s at 30 Hz).
pub const TWO_LAPS_FRAMES: usize = RAMP_FRAMES / 2 + 2 * LAP_FRAMES;
/// The ellipse the "two-laps" camera walks, 1.2 m above the floor: semi-axes in x and z, about
/// the point (0, 0, LAP_AXES[1]) so that it starts at the origin; 6.9 m around (0.65 m/s, 22 mm
/// and 1.1 degrees per frame on average; the tour turns up to 3.7 degrees per frame).
const LAP_AXES: [f64; 2] = [1.0, 1.2];
/// What the "two-laps" camera looks at: the middle of the table top (the table spans z in
/// 1.3..2.1).
const LAP_TARGET: [f64; 3] = [0.0, TABLE_TOP_Y, 1.6];

/// The camera-to-world pose at `pos` with `yaw` and `pitch` (radians).
fn camera(pos: DVec3, yaw: f64, pitch: f64) -> DMat4 {
    // Camera axes: x right, y down, z forward. Yaw about world -y (up), then pitch about the
    // camera's x axis (a positive rotation about x lifts z towards -y).
    let r = DMat3::from_rotation_y(yaw) * DMat3::from_rotation_x(pitch);
    DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        pos.extend(1.0),
    )
}

/// The pose at time `s` on a path of smoothstep-eased keys (time, position, yaw, pitch in
/// degrees): zero velocity at each key, no jump in velocity anywhere.
fn eased(keys: &[(f64, [f64; 3], f64, f64)], s: f64) -> DMat4 {
    let k = keys
        .iter()
        .rposition(|k| k.0 <= s)
        .unwrap_or(0)
        .min(keys.len() - 2);
    let (a, b) = (keys[k], keys[k + 1]);
    let u = ((s - a.0) / (b.0 - a.0)).clamp(0.0, 1.0);
    let u = u * u * (3.0 - 2.0 * u); // smoothstep: no jumps in velocity at keyframes
    let lerp = |x: f64, y: f64| x + (y - x) * u;
    let pos = DVec3::new(
        lerp(a.1[0], b.1[0]),
        lerp(a.1[1], b.1[1]),
        lerp(a.1[2], b.1[2]),
    );
    camera(
        pos,
        lerp(a.2, b.2).to_radians(),
        lerp(a.3, b.3).to_radians(),
    )
}

/// The ground-truth pose `T_wc` of frame `i` of `n` on the tour (the default path).
pub fn pose(i: usize, n: usize) -> DMat4 {
    let s = if n <= 1 {
        0.0
    } else {
        i as f64 / (n - 1) as f64
    };
    eased(&KEYS, s)
}

/// The "two-laps" phase at frame `t` (radians; 2 pi a lap): its rate rises from 0 by a
/// smoothstep over RAMP_FRAMES (the integral of u^2 (3 - 2u) is u^3 - u^4 / 2), then stays.
fn lap_phase(t: f64) -> f64 {
    let (r, w) = (
        RAMP_FRAMES as f64,
        std::f64::consts::TAU / LAP_FRAMES as f64,
    );
    if t < r {
        let u = t / r;
        w * r * (u * u * u - u * u * u * u / 2.0)
    } else {
        w * (t - r / 2.0)
    }
}

/// The lap (0, 1, ...) that frame `i` of the "two-laps" path is on.
pub fn lap_of(i: usize) -> usize {
    (lap_phase(i as f64) / std::f64::consts::TAU) as usize
}

/// The "two-laps" pose of frame `i`: the camera walks an ellipse around the table (right
/// first), looking at the table top. The odd laps are not the even ones: by w = (1 - cos
/// (phase / 2)) / 2, which goes 0 -> 1 -> 0 over two laps, the ellipse shrinks by up to 4 %
/// (4-5 cm) and the camera rises by up to 3 cm, smoothly: near enough that the second lap
/// sees what the first saw.
fn two_laps(i: usize) -> DMat4 {
    let t = i as f64;
    let phase = lap_phase(t);
    let w = (1.0 - (phase / 2.0).cos()) / 2.0;
    let shrink = 1.0 - 0.04 * w;
    let pos = DVec3::new(
        LAP_AXES[0] * shrink * phase.sin(),
        -0.03 * w,
        LAP_AXES[1] * (1.0 - shrink * phase.cos()),
    );
    let to = DVec3::from(LAP_TARGET) - pos;
    let yaw = to.x.atan2(to.z);
    // Pitch up is positive: the table is below (y down). The tilt eases in with the walk.
    let u = (t / RAMP_FRAMES as f64).min(1.0);
    let ease = u * u * (3.0 - 2.0 * u);
    let pitch = -(to.y.atan2((to.x * to.x + to.z * to.z).sqrt())) * ease;
    camera(pos, yaw, pitch)
}

impl SyntheticPath {
    /// The ground-truth pose `T_wc` of frame `i` of a run of `n` frames on this path.
    pub fn pose(self, i: usize, n: usize) -> DMat4 {
        match self {
            SyntheticPath::Tour => pose(i, n),
            SyntheticPath::TwoLaps => two_laps(i),
            SyntheticPath::Ceiling => eased(&CEILING_KEYS, i as f64),
        }
    }

    /// The ground-truth pose of every frame of a run of `frames` frames, with its timestamp
    /// (30 Hz from 0).
    pub fn ground_truth(self, frames: usize) -> Vec<(f64, DMat4)> {
        (0..frames)
            .map(|i| (timestamp(i), self.pose(i, frames)))
            .collect()
    }
}

/// The synthetic source: renders each frame on the GPU and reads it back.
pub struct SyntheticSource {
    ctx: Arc<Context>,
    cfg: SyntheticConfig,
    intrinsics: Intrinsics,
    scene: Scene,
    kernel: Kernel,
    boxes: Buffer<SceneBox>,
    box_count: u32,
    depth: Buffer<f32>,
    colour: Buffer<u32>,
    depth_read: Buffer<f32>,
    colour_read: Buffer<u32>,
    next: usize,
}

impl SyntheticSource {
    /// The room at `cfg.width` x `cfg.height`, seen with `intrinsics` or by default the
    /// Kinect v1 intrinsics scaled to that size.
    pub fn new(
        ctx: &Arc<Context>,
        cfg: &SyntheticConfig,
        intrinsics: Option<Intrinsics>,
    ) -> Result<Self> {
        let scene = Scene::for_path(cfg.path);
        let k = cfg.width as f64 / 640.0;
        let intrinsics = intrinsics.unwrap_or(Intrinsics {
            fx: 525.0 * k,
            fy: 525.0 * k,
            cx: cfg.width as f64 / 2.0 - 0.5,
            cy: cfg.height as f64 / 2.0 - 0.5,
        });
        let kernel = Kernel::new(
            ctx,
            "synthetic",
            spirv!("synthetic"),
            &[Binding::Buffer, Binding::Buffer, Binding::Buffer],
            Push::of::<SyntheticPush>(),
            &[],
        )?;
        let host_boxes = scene.gpu_boxes();
        let upload = Buffer::from_slice(ctx, "synthetic.boxes.upload", &host_boxes)?;
        let boxes = Buffer::new(ctx, "synthetic.boxes", host_boxes.len(), Memory::Device)?;
        ctx.submit(None, |rec| {
            rec.copy(&upload, &boxes);
            Ok(())
        })?;
        let n = (cfg.width * cfg.height) as usize;
        Ok(SyntheticSource {
            ctx: ctx.clone(),
            cfg: cfg.clone(),
            intrinsics,
            scene,
            kernel,
            box_count: host_boxes.len() as u32,
            boxes,
            depth: Buffer::new(ctx, "synthetic.depth", n, Memory::Device)?,
            colour: Buffer::new(ctx, "synthetic.colour", n, Memory::Device)?,
            depth_read: Buffer::new(ctx, "synthetic.depth.read", n, Memory::Readback)?,
            colour_read: Buffer::new(ctx, "synthetic.colour.read", n, Memory::Readback)?,
            next: 0,
        })
    }

    /// The room's emitters, distractors and surfaces.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
}

/// The ground-truth pose of every frame of a tour of `frames` frames, with its timestamp
/// (30 Hz from 0).
pub fn ground_truth(frames: usize) -> Vec<(f64, DMat4)> {
    SyntheticPath::Tour.ground_truth(frames)
}

fn timestamp(i: usize) -> f64 {
    i as f64 / 30.0
}

impl FrameSource for SyntheticSource {
    fn describe(&self) -> String {
        "synthetic".into()
    }

    fn size(&self) -> (u32, u32) {
        (self.cfg.width, self.cfg.height)
    }

    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn len(&self) -> Option<usize> {
        Some(self.cfg.frames)
    }

    fn pairing(&self) -> PairingStats {
        let n = self.cfg.frames;
        PairingStats {
            depth: n,
            colour: n,
            paired: n,
            unpaired_depth: 0,
            unpaired_colour: 0,
        }
    }

    fn next_frame(&mut self) -> Result<Option<Capture>> {
        if self.next >= self.cfg.frames {
            return Ok(None);
        }
        let i = self.next;
        self.next += 1;
        let t_wc = self.cfg.path.pose(i, self.cfg.frames);
        let k = self.intrinsics;
        let push = SyntheticPush {
            t_wc: t_wc.as_mat4().to_cols_array(),
            intrinsics: Vec4::new(k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32).to_array(),
            width: self.cfg.width,
            height: self.cfg.height,
            frame: i as u32,
            seed: self.cfg.seed,
            noise: self.cfg.noise as u32,
            box_count: self.box_count,
        };
        let (w, h) = (self.cfg.width, self.cfg.height);
        self.ctx.submit(None, |rec| {
            rec.dispatch(
                &self.kernel,
                &[&self.boxes, &self.depth, &self.colour],
                &push,
                self.kernel.groups_for(w, h),
            );
            rec.copy(&self.depth, &self.depth_read);
            rec.copy(&self.colour, &self.colour_read);
            Ok(())
        })?;
        let depth = self.depth_read.read()?.to_vec();
        let colour = self
            .colour_read
            .read()?
            .iter()
            .flat_map(|c| [*c as u8, (*c >> 8) as u8, (*c >> 16) as u8])
            .collect();
        Ok(Some(Capture {
            index: i,
            timestamp: timestamp(i),
            colour_timestamp: timestamp(i),
            width: w,
            height: h,
            depth,
            colour,
            intrinsics: self.intrinsics,
            colour_distortion: None,
            ground_truth: Some(t_wc),
        }))
    }
}
