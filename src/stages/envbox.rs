//! Stage 6, `envbox` (paper §3.2, eq. 2): an environment box around each virtual object, six
//! square faces of texels holding a linear colour, a distance from the centre and an
//! observation count. `glsl/envbox_scatter.comp` casts every world point onto the texel its
//! segment to the centre crosses (the nearest point per texel wins); `glsl/envbox_update.comp`
//! applies eq. 2.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3};

use crate::abi::envbox_params::EnvboxPush;
use crate::abi::tracking::ColourPush;
use crate::camera::Intrinsics;
use crate::config::{EnvboxConfig, VirtualObject};
use crate::error::{Error, Result};
use crate::gpu::{groups, Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;

crate::push_constants!(EnvboxPush {
    t_wc,
    intrinsics,
    centre,
    width,
    height,
    face_size,
    alpha,
    beta
});

/// Twin of `UpdatePush` in `glsl/envbox_update.comp`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct UpdatePush {
    pub intrinsics: [f32; 4],
    /// Where each winning point's colour is sampled.
    pub colour: ColourPush,
    pub width: u32,
    pub height: u32,
    pub alpha: f32,
    pub beta: f32,
}

crate::push_constants!(UpdatePush {
    intrinsics,
    colour,
    width,
    height,
    alpha,
    beta
});

/// The persistent box of one object: per texel, colour + distance, observation count, and this
/// frame's nearest-point key.
pub struct ObjectBox {
    /// The object's name (`sphere0`).
    pub name: String,
    /// Box centre in the world frame, metres.
    pub centre: DVec3,
    /// Half-extent of the box (the object's bounding radius), metres.
    pub half: f64,
    keys: Buffer<u64>,
    /// Element 0: texels touched this frame; then their indices.
    pub touched: Buffer<u32>,
    /// rgb: linear colour; a: distance from the centre (m). Face-major, then row, then column.
    pub texels: Buffer<[f32; 4]>,
    /// How often each texel was observed.
    pub counts: Buffer<u32>,
}

/// What the host reads back of a box for its outputs.
pub struct BoxContents {
    pub texels: Vec<[f32; 4]>,
    pub counts: Vec<u32>,
}

/// The envbox stage: its kernels and every object's box.
pub struct Envbox {
    ctx: Arc<Context>,
    cfg: EnvboxConfig,
    scatter: Kernel,
    update: Kernel,
    /// One box per object, in the objects' order.
    pub boxes: Vec<ObjectBox>,
    points: usize,
}

impl Envbox {
    /// Creates a box per object, cleared (never observed), for frames of `points` pixels.
    pub fn new(
        ctx: &Arc<Context>,
        cfg: &EnvboxConfig,
        objects: &[VirtualObject],
        points: usize,
    ) -> Result<Self> {
        if !ctx.info.shader_int64_atomics {
            return Err(Error::NoDevice(format!(
                "{}: the environment box needs 64-bit buffer atomics (shaderBufferInt64Atomics)",
                ctx.info.name
            )));
        }
        let texels = 6 * (cfg.face_size as usize).pow(2);
        let largest = (texels * 16) as u64;
        if largest > ctx.info.max_storage_buffer_range {
            return Err(Error::input(format!(
                "envbox.face_size = {}: a box's colour binding would be {largest} bytes, over the device's maxStorageBufferRange of {}",
                cfg.face_size, ctx.info.max_storage_buffer_range
            )));
        }
        let scatter = Kernel::new(
            ctx,
            "envbox_scatter",
            spirv!("envbox_scatter"),
            &[Binding::Texels, Binding::Buffer, Binding::Buffer],
            Push::of::<EnvboxPush>(),
            &[],
        )?;
        let update = Kernel::new(
            ctx,
            "envbox_update",
            spirv!("envbox_update"),
            &[
                Binding::Texels,
                Binding::Buffer,
                Binding::Buffer,
                Binding::Buffer,
                Binding::Buffer,
                Binding::Texels,
            ],
            Push::of::<UpdatePush>(),
            &[],
        )?;
        let mut boxes = Vec::new();
        for (i, o) in objects.iter().enumerate() {
            let name = o.name(i);
            boxes.push(ObjectBox {
                centre: DVec3::from(o.centre),
                half: o.bounding_radius(),
                keys: Buffer::new(ctx, &format!("envbox.{name}.keys"), texels, Memory::Device)?,
                touched: Buffer::new(
                    ctx,
                    &format!("envbox.{name}.touched"),
                    1 + points.min(texels),
                    Memory::Device,
                )?,
                texels: Buffer::new(
                    ctx,
                    &format!("envbox.{name}.texels"),
                    texels,
                    Memory::Device,
                )?
                .with_texels()?,
                counts: Buffer::new(
                    ctx,
                    &format!("envbox.{name}.counts"),
                    texels,
                    Memory::Device,
                )?
                .with_texels()?,
                name,
            });
        }
        let envbox = Envbox {
            ctx: ctx.clone(),
            cfg: cfg.clone(),
            scatter,
            update,
            boxes,
            points,
        };
        ctx.submit(None, |rec| {
            for b in &envbox.boxes {
                rec.fill(&b.keys, u32::MAX);
                rec.fill(&b.texels, 0);
                rec.fill(&b.counts, 0);
            }
            Ok(())
        })?;
        Ok(envbox)
    }

    /// Pixels per frame (the most texels a frame can touch).
    pub fn points(&self) -> usize {
        self.points
    }

    /// The stage's config.
    pub fn config(&self) -> &EnvboxConfig {
        &self.cfg
    }

    /// Records the update of every box by a frame: `depth` (m) and `colour` (RGBA8 sRGB) seen
    /// from `t_wc` with intrinsics `k`. With `colour_from_depth` (the colour was taken at
    /// another time than the depth), each winning point's colour is sampled where that depth
    /// camera -> colour camera transform moves it.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        rec: &mut Recorder,
        depth: &Buffer<f32>,
        colour: &Buffer<u32>,
        colour_from_depth: Option<&DMat4>,
        t_wc: &DMat4,
        k: &Intrinsics,
        size: (u32, u32),
    ) {
        debug_assert!((size.0 * size.1) as usize <= self.points);
        let touched = groups(
            (self.boxes.first().map_or(1, |b| b.touched.len()) - 1) as u32,
            64,
        );
        let update = UpdatePush {
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            colour: ColourPush::new(colour_from_depth),
            width: size.0,
            height: size.1,
            alpha: self.cfg.alpha,
            beta: self.cfg.beta,
        };
        // Stage by stage over the boxes, each stage one parallel group: the boxes' commands
        // (independent: each its own buffers) share one barrier.
        rec.scope("envbox", |rec| {
            rec.parallel(|rec| {
                for b in &self.boxes {
                    rec.fill_range(&b.touched, 0..1, 0);
                }
            });
            rec.parallel(|rec| {
                for b in &self.boxes {
                    let push = EnvboxPush::new(&self.cfg, t_wc, k, b.centre, b.half, size);
                    rec.dispatch(
                        &self.scatter,
                        &[&depth.texels(), &b.keys, &b.touched],
                        &push,
                        self.scatter.groups_for(size.0, size.1),
                    );
                }
            });
            rec.parallel(|rec| {
                for b in &self.boxes {
                    rec.dispatch(
                        &self.update,
                        &[
                            &colour.texels(),
                            &b.keys,
                            &b.touched,
                            &b.texels,
                            &b.counts,
                            &depth.texels(),
                        ],
                        &update,
                        [touched, 1, 1],
                    );
                }
            });
        });
    }

    /// Reads back box `index` (for its PNGs; a whole-box readback, not for every frame).
    pub fn read(&self, index: usize) -> Result<BoxContents> {
        let b = &self.boxes[index];
        let n = b.texels.len();
        let texels = Buffer::<[f32; 4]>::new(&self.ctx, "envbox.read.texels", n, Memory::Readback)?;
        let counts = Buffer::<u32>::new(&self.ctx, "envbox.read.counts", n, Memory::Readback)?;
        self.ctx.submit(None, |rec| {
            rec.copy(&b.texels, &texels);
            rec.copy(&b.counts, &counts);
            Ok(())
        })?;
        Ok(BoxContents {
            texels: texels.read()?.to_vec(),
            counts: counts.read()?.to_vec(),
        })
    }
}

impl EnvboxPush {
    /// The push constants of a frame seen from `t_wc` for the box at `centre` (half `half`).
    pub fn new(
        cfg: &EnvboxConfig,
        t_wc: &DMat4,
        k: &Intrinsics,
        centre: DVec3,
        half: f64,
        size: (u32, u32),
    ) -> Self {
        EnvboxPush {
            t_wc: t_wc.as_mat4().to_cols_array(),
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            centre: [
                centre.x as f32,
                centre.y as f32,
                centre.z as f32,
                half as f32,
            ],
            width: size.0,
            height: size.1,
            face_size: cfg.face_size,
            alpha: cfg.alpha,
            beta: cfg.beta,
        }
    }
}
