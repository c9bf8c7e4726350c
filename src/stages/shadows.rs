//! Stage 9, `shadows` (paper §4.1, fig. 6; DESIGN.md, soft shadows): the factor by which each
//! camera pixel is darkened by the virtual objects' shadows, ray cast from the world point of
//! the accumulated depth to every light and its disc. `glsl/shadows_tiles.comp` culls the
//! lights per 16x16 tile by the objects' bounding spheres; `glsl/shadows.comp` casts the rays.
//! Culling is exact: `[shadows] cull = false` (brute force) gives the same bytes.
//!
//! Per frame, after the host's light update: [`Shadows::set_lights`] with every box's lights
//! (their union is uploaded; it returns the count for frames.csv `lights`), then, in the next
//! submit, [`Shadows::record`] with the accumulated depth and its normal map.
//!
//! - Missing depth: factor 1. Missing normal (next to missing depth, the 2-pixel border of the
//!   maps' normals): every light counts as in front (the paper's rule; it has no n.l test).
//! - No lights, or no objects: factor 1 everywhere.
//! - An object's `FLAG_SKIPPED` (the camera inside it) is ignored here: it still casts its
//!   shadows (DESIGN.md: an object out of view still casts them too).
//! - The factor is exactly 1 wherever no ray is blocked, so composite can copy those bytes.
//! - Real occluders (ours): a ray that hits an object is blocked only if no real surface lies
//!   between the pixel's point and the hit: its segment is marched against the accumulated
//!   depth as a height field (2 cm steps; solid more than 1 cm + 0.004 d^2 behind the stored
//!   depth d; the rule and its bounds in `glsl/common/shadows.glsl`). The floor under a table
//!   is not darkened by a sphere on it.

use std::sync::Arc;

use glam::{DMat4, DVec3};

use crate::abi::scene::{SceneLight, SceneObject};
use crate::abi::shadows::{
    fixed_weights, light_texels, object_texels, sorted_objects, ShadowsPush, FLAG_CULL, FLAG_SUMS,
    MAX_EXTRA_RAYS, TEXELS_PER_LIGHT, TILE,
};
use crate::camera::Intrinsics;
use crate::config::ShadowsConfig;
use crate::error::{Error, Result};
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;
use crate::stages::lights::{scene_light, ObjectLights};

crate::push_constants!(ShadowsPush {
    t_wc,
    intrinsics,
    width,
    height,
    lights,
    objects,
    spheres,
    words,
    tiles_x,
    ray_lcm,
    flags,
    floor_factor
});

/// The union of every box's lights, as the shadows use them (DESIGN.md, eq. 3-4, ours: "lights
/// of different boxes within one cell's footprint counted once"). Boxes in order, each box's
/// lights in its order: a light is left out when a light already taken from another box lies
/// within one cell's footprint of it, `cell_angle` times the larger of the two lights' distances
/// from their box centres (the rule by which `stages::lights` carries a light across frames).
/// The light taken first stays, with its own weight and disc. Lights of one box are never merged
/// here: the lights stage already merged them.
pub fn union_lights(per_box: &[ObjectLights], cell_angle: f64) -> Vec<SceneLight> {
    let mut taken: Vec<(usize, DVec3, f64)> = Vec::new();
    let mut out = Vec::new();
    for (b, lights) in per_box.iter().enumerate() {
        for l in &lights.lights {
            let p = DVec3::from(l.position);
            let near = taken
                .iter()
                .any(|&(tb, tp, td)| tb != b && tp.distance(p) < cell_angle * td.max(l.distance));
            if near {
                continue;
            }
            taken.push((b, p, l.distance));
            out.push(scene_light(l, b, cell_angle));
        }
    }
    out
}

/// The shadows stage: its two kernels, the objects, this frame's lights and the tiles' masks.
pub struct Shadows {
    ctx: Arc<Context>,
    cfg: ShadowsConfig,
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
    tiles: Kernel,
    kernel: Kernel,
    /// The objects as texels (`abi::shadows::object_texels`).
    objects: Buffer<[f32; 4]>,
    object_count: u32,
    spheres: u32,
    /// Staging of the lights as texels (with their fixed-point weights), written by
    /// `set_lights`.
    lights_upload: Buffer<[f32; 4]>,
    lights: Buffer<[f32; 4]>,
    /// Per tile, `words` words of one bit per light.
    masks: Buffer<u32>,
    /// (num, den) per pixel, when `write_sums`.
    sums: Buffer<[u32; 2]>,
    capacity: usize,
    count: u32,
    ray_lcm: u32,
    write_sums: bool,
}

impl Shadows {
    /// Creates the stage for `width` x `height` frames and `objects` (world frame; their
    /// records as `stages::objects::scene_object` makes them, which the stage keeps for the run).
    pub fn new(
        ctx: &Arc<Context>,
        cfg: &ShadowsConfig,
        objects: &[SceneObject],
        width: u32,
        height: u32,
    ) -> Result<Self> {
        if !(0.0..=1.0).contains(&cfg.floor) {
            return Err(Error::input(format!(
                "shadows.floor = {}: expected a factor in 0..1",
                cfg.floor
            )));
        }
        let (b, t) = (Binding::Buffer, Binding::Texels);
        let tiles = Kernel::new(
            ctx,
            "shadows_tiles",
            spirv!("shadows_tiles"),
            &[t, t, t, b],
            Push::of::<ShadowsPush>(),
            &[],
        )?;
        let kernel = Kernel::new(
            ctx,
            "shadows",
            spirv!("shadows"),
            &[t, t, t, t, t, b, b],
            Push::of::<ShadowsPush>(),
            &[],
        )?;
        let (sorted, spheres) = sorted_objects(objects);
        let texels = object_texels(&sorted);
        let upload = Buffer::from_slice(ctx, "shadows.objects.upload", &texels)?;
        let device =
            Buffer::new(ctx, "shadows.objects", texels.len(), Memory::Device)?.with_texels()?;
        if !objects.is_empty() {
            ctx.submit(None, |rec| {
                rec.copy(&upload, &device);
                Ok(())
            })?;
        }
        let (tiles_x, tiles_y) = (width.div_ceil(TILE), height.div_ceil(TILE));
        let capacity = 32;
        let (lights_upload, lights, masks) = Self::light_buffers(ctx, capacity, tiles_x * tiles_y)?;
        Ok(Shadows {
            ctx: ctx.clone(),
            cfg: cfg.clone(),
            width,
            height,
            tiles_x,
            tiles_y,
            tiles,
            kernel,
            objects: device,
            object_count: objects.len() as u32,
            spheres,
            lights_upload,
            lights,
            masks,
            sums: Buffer::new(ctx, "shadows.sums", 1, Memory::Device)?,
            capacity,
            count: 0,
            ray_lcm: 1,
            write_sums: false,
        })
    }

    /// The lights' staging and device texels and the tiles' masks, for `capacity` lights.
    #[allow(clippy::type_complexity)]
    fn light_buffers(
        ctx: &Arc<Context>,
        capacity: usize,
        tiles: u32,
    ) -> Result<(Buffer<[f32; 4]>, Buffer<[f32; 4]>, Buffer<u32>)> {
        let texels = TEXELS_PER_LIGHT * capacity;
        Ok((
            Buffer::new(ctx, "shadows.lights.upload", texels, Memory::Upload)?,
            Buffer::new(ctx, "shadows.lights", texels, Memory::Device)?.with_texels()?,
            Buffer::new(
                ctx,
                "shadows.masks",
                tiles as usize * capacity.div_ceil(32),
                Memory::Device,
            )?
            .with_texels()?,
        ))
    }

    /// Takes this frame's lights of every box (`stages::lights::Lights::update`'s result, in
    /// the objects' order), forms their union ([`union_lights`]; `cell_angle` is
    /// `stages::lights::cell_angle` of the `[envbox]` face size and `[lights]` cell) and writes
    /// it for the next [`Shadows::record`]. Call it between submits. Returns the number of
    /// lights used (frames.csv `lights`).
    pub fn set_lights(&mut self, per_box: &[ObjectLights], cell_angle: f64) -> Result<usize> {
        let lights = union_lights(per_box, cell_angle);
        self.set_scene_lights(&lights)?;
        Ok(lights.len())
    }

    /// Writes `lights` (world frame) as this frame's lights, as they are: the GPU records of
    /// [`Shadows::set_lights`]'s union. Call it between submits.
    pub fn set_scene_lights(&mut self, lights: &[SceneLight]) -> Result<()> {
        let fixed = fixed_weights(lights).ok_or_else(|| {
            Error::input(format!(
                "{} lights: their weights' fixed-point sums would overflow 32 bits",
                lights.len()
            ))
        })?;
        if let Some(l) = lights.iter().find(|l| l.rays > MAX_EXTRA_RAYS) {
            return Err(Error::input(format!(
                "a light with {} extra rays: expected at most {MAX_EXTRA_RAYS}",
                l.rays
            )));
        }
        if lights.len() > self.capacity {
            let capacity = lights.len().next_power_of_two();
            (self.lights_upload, self.lights, self.masks) =
                Self::light_buffers(&self.ctx, capacity, self.tiles_x * self.tiles_y)?;
            self.capacity = capacity;
        }
        self.lights_upload
            .write(&light_texels(lights, &fixed.weights))?;
        self.count = lights.len() as u32;
        self.ray_lcm = fixed.ray_lcm;
        Ok(())
    }

    /// The number of lights of the last `set_lights` (frames.csv `lights`).
    pub fn lights_used(&self) -> usize {
        self.count as usize
    }

    /// Also writes every pixel's exact sums (num, den) into [`Shadows::sums`] (for the tests'
    /// comparison with `cpu::shadows`).
    pub fn write_sums(&mut self, on: bool) -> Result<()> {
        let n = if on {
            (self.width * self.height) as usize
        } else {
            1
        };
        if self.sums.len() != n {
            self.sums = Buffer::new(&self.ctx, "shadows.sums", n, Memory::Device)?;
        }
        self.write_sums = on;
        Ok(())
    }

    /// The (num, den) of every pixel of the last record with [`Shadows::write_sums`] on.
    pub fn sums(&self) -> &Buffer<[u32; 2]> {
        &self.sums
    }

    /// Records the shadow factor of every pixel into `factor` (`width` x `height`, row-major,
    /// 1 = unshadowed, down to `[shadows] floor`) under the `shadows` scope. `depth` is the
    /// accumulated depth in the current camera (metres, 0 = missing) and `normal` its normal
    /// map as the maps stage packs it (`MapSet` level 0 `normal`, camera frame, 0 = none), both
    /// with their texel views; `t_wc` the camera's pose and `k` its intrinsics.
    pub fn record(
        &self,
        rec: &mut Recorder,
        depth: &Buffer<f32>,
        normal: &Buffer<u32>,
        t_wc: &DMat4,
        k: &Intrinsics,
        factor: &Buffer<f32>,
    ) {
        let mut flags = if self.cfg.cull { FLAG_CULL } else { 0 };
        if self.write_sums {
            flags |= FLAG_SUMS;
        }
        let push = ShadowsPush {
            t_wc: t_wc.as_mat4().to_cols_array(),
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            width: self.width,
            height: self.height,
            lights: self.count,
            objects: self.object_count,
            spheres: self.spheres,
            words: self.count.div_ceil(32).max(1),
            tiles_x: self.tiles_x,
            ray_lcm: self.ray_lcm,
            flags,
            floor_factor: self.cfg.floor,
        };
        rec.scope("shadows", |rec| {
            rec.copy(&self.lights_upload, &self.lights);
            if self.cfg.cull {
                rec.dispatch(
                    &self.tiles,
                    &[
                        &depth.texels(),
                        &self.objects.texels(),
                        &self.lights.texels(),
                        &self.masks,
                    ],
                    &push,
                    self.tiles.groups_for(self.tiles_x * self.tiles_y, 1),
                );
            }
            rec.dispatch(
                &self.kernel,
                &[
                    &depth.texels(),
                    &normal.texels(),
                    &self.objects.texels(),
                    &self.lights.texels(),
                    &self.masks.texels(),
                    factor,
                    &self.sums,
                ],
                &push,
                self.kernel.groups_for(self.width, self.height),
            );
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stages::lights::Light;

    fn light(p: [f64; 3], distance: f64, weight: f64) -> Light {
        Light {
            id: 0,
            object: String::new(),
            position: p,
            colour: [1.0; 3],
            weight,
            face: "+x",
            cell: [0, 0],
            first_seen: 0,
            last_seen: 0,
            distance,
        }
    }

    #[test]
    fn lights_of_different_boxes_within_a_footprint_count_once() {
        let angle = 0.03125; // 2 x 10 / 640
                             // Box 0: two lights 5 cm apart at 2 m (a footprint of 6.25 cm): both stay (one box).
        let a = ObjectLights {
            lights: vec![
                light([0.0, -1.0, 2.0], 2.0, 0.9),
                light([0.05, -1.0, 2.0], 2.0, 0.6),
            ],
            ..Default::default()
        };
        // Box 1: the same window light seen from elsewhere, 4 cm off (counted once), and one
        // 30 cm away (kept).
        let b = ObjectLights {
            lights: vec![
                light([0.0, -1.04, 2.0], 1.5, 0.8),
                light([0.3, -1.0, 2.0], 1.5, 0.8),
            ],
            ..Default::default()
        };
        let u = union_lights(&[a.clone(), b], angle);
        assert_eq!(u.len(), 3);
        assert_eq!(u[0].position[..3], [0.0, -1.0, 2.0]);
        assert_eq!(u[1].position[..3], [0.05, -1.0, 2.0]);
        assert_eq!(u[2].position[..3], [0.3, -1.0, 2.0]);
        assert_eq!(u[2].box_index, 1);
        // The disc of a kept light: its cell's angle times its distance.
        assert!((u[0].colour[3] as f64 - angle * 2.0).abs() < 1e-7);
        // One box alone: everything.
        assert_eq!(union_lights(&[a], angle).len(), 2);
    }
}
