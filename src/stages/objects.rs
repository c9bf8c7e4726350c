//! Stage 8, `objects`: the virtual objects shaded by eq. 3-4 (phong), or from their
//! environment boxes (mirror, glass), ray cast per pixel of the camera.
//!
//! Per frame the host gives each object its own box's lights and L_a ([`Objects::update`]);
//! each [`Objects::record`] (once per view) then runs, per object, `glsl/objects_lights.comp`
//! (V_n and the weights of its lights) and `glsl/objects.comp` over the object's screen bounds,
//! which adds the object's samples to an [`ObjectLayer`]: premultiplied linear colour +
//! coverage, and the nearest object's camera z.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3};

use super::envbox::Envbox;
use super::lights::{Light, ObjectLights};
use crate::abi::objects::{inside_object, ObjectsPush};
use crate::abi::scene::{
    SceneLight, SceneObject, KIND_CUBE, KIND_SPHERE, MATERIAL_GLASS, MATERIAL_MIRROR,
    MATERIAL_PHONG,
};
use crate::camera::Intrinsics;
use crate::config::{Material, ObjectKind, ObjectsConfig, VirtualObject};
use crate::error::{Error, Result};
use crate::gpu::{groups, Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;

crate::push_constants!(ObjectsPush {
    t_wc,
    intrinsics,
    ambient,
    width,
    height,
    origin,
    end,
    object,
    objects,
    light_count,
    pad
});

/// Twin of `LightsPush` in `glsl/objects_lights.comp`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ObjectsLightsPush {
    /// The object whose lights these are.
    pub object: u32,
    /// Its lights.
    pub light_count: u32,
    /// 1 / the sum of their weights w_n.
    pub inv_weight_sum: f32,
    pub pad: u32,
}

crate::push_constants!(ObjectsLightsPush {
    object,
    light_count,
    inv_weight_sum,
    pad
});

/// The GPU record of `object`, whose box is `index`; its colour `default_colour` (`[objects]
/// colour`) when it gives none.
pub fn scene_object(object: &VirtualObject, index: usize, default_colour: [f32; 3]) -> SceneObject {
    let c = object.centre.map(|v| v as f32);
    let colour = object
        .colour
        .map(|c| c.map(|v| v as f32))
        .unwrap_or(default_colour);
    SceneObject {
        centre: [c[0], c[1], c[2], object.radius as f32],
        colour: [
            colour[0],
            colour[1],
            colour[2],
            object.bounding_radius() as f32,
        ],
        kind: match object.kind {
            ObjectKind::Sphere => KIND_SPHERE,
            ObjectKind::Cube => KIND_CUBE,
        },
        material: match object.material {
            Material::Phong => MATERIAL_PHONG,
            Material::Mirror => MATERIAL_MIRROR,
            Material::Glass => MATERIAL_GLASS,
        },
        box_index: index as u32,
        flags: 0,
    }
}

/// The objects' layer of one view, `width` x `height` pixels, row-major.
pub struct ObjectLayer {
    /// Per pixel: rgb premultiplied linear colour, a coverage in 0..1 (a share of 4 samples
    /// on edge pixels).
    pub colour: Buffer<[f32; 4]>,
    /// Per pixel: the camera z of the nearest object sample (m), 0 where none.
    pub depth: Buffer<f32>,
    pub width: u32,
    pub height: u32,
}

impl ObjectLayer {
    /// A layer of `width` x `height` pixels (device buffers named `<name>.colour` and
    /// `<name>.depth`, with their texel views).
    pub fn new(ctx: &Arc<Context>, name: &str, width: u32, height: u32) -> Result<Self> {
        let n = (width as usize) * (height as usize);
        Ok(ObjectLayer {
            colour: Buffer::new(ctx, &format!("{name}.colour"), n, Memory::Device)?
                .with_texels()?,
            depth: Buffer::new(ctx, &format!("{name}.depth"), n, Memory::Device)?.with_texels()?,
            width,
            height,
        })
    }
}

/// Pixel bounds `[x0, y0, x1, y1)` of the screen area where the sphere at `centre` (world)
/// of `radius` can show (or have a sub-sample) in a `width` x `height` view from `t_wc` with
/// intrinsics `k`; None when it is wholly behind the camera or outside the view. Conservative:
/// the projection of the sphere's camera-space bounding box, 1 pixel wider on each side; the
/// whole view when the sphere comes within 1 mm of the camera plane.
pub fn screen_bounds(
    centre: DVec3,
    radius: f64,
    t_wc: &DMat4,
    k: &Intrinsics,
    width: u32,
    height: u32,
) -> Option<[u32; 4]> {
    let c = t_wc.inverse().transform_point3(centre);
    if c.z + radius <= 0.0 {
        return None;
    }
    if c.z - radius <= 1e-3 {
        return Some([0, 0, width, height]);
    }
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for corner in 0..8 {
        let s = |bit: u32| if corner & bit == 0 { -radius } else { radius };
        let p = c + DVec3::new(s(1), s(2), s(4));
        let uv = [k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy];
        for a in 0..2 {
            lo[a] = lo[a].min(uv[a]);
            hi[a] = hi[a].max(uv[a]);
        }
    }
    let clamp = |v: f64, n: u32| v.clamp(0.0, n as f64) as u32;
    let b = [
        clamp((lo[0] - 1.0).floor(), width),
        clamp((lo[1] - 1.0).floor(), height),
        clamp((hi[0] + 2.0).floor(), width),
        clamp((hi[1] + 2.0).floor(), height),
    ];
    (b[0] < b[2] && b[1] < b[3]).then_some(b)
}

/// `e` as the bad input it is when it says that a device allocation failed while making the
/// buffers of `objects` objects (their boxes, from `Envbox::new`, or this stage's): one line
/// naming the object count (exit 2). Other errors pass unchanged.
pub fn out_of_memory(objects: usize, e: Error) -> Error {
    match e {
        Error::Internal(m) if m.starts_with("cannot allocate") => Error::input(format!(
            "{objects} objects: their environment boxes and shading buffers do not fit in the device's memory ({m}); expected fewer objects or a smaller envbox.face_size"
        )),
        e => e,
    }
}

/// The lights one object is shaded with this frame, and its L_a.
struct Shading {
    /// Host-written: its lights (`SceneLight`), grown as needed.
    lights: Buffer<SceneLight>,
    /// Written by objects_lights.comp, read by objects.comp: two texels per light.
    shade: Buffer<[f32; 4]>,
    count: u32,
    inv_weight_sum: f32,
    ambient: [f32; 3],
}

/// The objects stage: its kernels, the objects' records and their per-frame shading.
pub struct Objects {
    ctx: Arc<Context>,
    cfg: ObjectsConfig,
    lights_kernel: Kernel,
    kernel: Kernel,
    /// The objects' records (host copy).
    records: Vec<SceneObject>,
    /// The records, copied to the device once; the kernels read them here.
    scene: Buffer<SceneObject>,
    shading: Vec<Shading>,
    width: u32,
    height: u32,
    /// Per object: whether the camera-inside warning was given.
    warned_inside: Vec<AtomicBool>,
    /// Per object: whether the unobserved-box warning was given.
    warned_unobserved: Vec<bool>,
}

/// Lights a new object's buffers hold before they grow.
const INITIAL_LIGHTS: usize = 64;

impl Objects {
    /// Creates the stage for `objects` (their boxes are the envbox stage's, in the same order)
    /// and views of at most `width` x `height` pixels, with environment boxes of `face_size`
    /// texels per side.
    pub fn new(
        ctx: &Arc<Context>,
        cfg: &ObjectsConfig,
        objects: &[VirtualObject],
        face_size: u32,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        if width > 0xffff || height > 0xffff {
            return Err(Error::input(format!(
                "a view of {width}x{height} pixels: the objects stage takes at most 65535 a side"
            )));
        }
        let spec = [
            (0, face_size),
            (1, cfg.parallax as u32),
            (2, cfg.ks.to_bits()),
            (3, cfg.shininess.to_bits()),
            (4, cfg.ior.to_bits()),
        ];
        let kernel = Kernel::new(
            ctx,
            "objects",
            spirv!("objects"),
            &[
                Binding::Buffer,
                Binding::Texels,
                Binding::Texels,
                Binding::Texels,
                Binding::Texels,
                Binding::Buffer,
                Binding::Buffer,
            ],
            Push::of::<ObjectsPush>(),
            &spec,
        )?;
        let lights_kernel = Kernel::new(
            ctx,
            "objects_lights",
            spirv!("objects_lights"),
            &[
                Binding::Buffer,
                Binding::Buffer,
                Binding::Texels,
                Binding::Texels,
                Binding::Buffer,
            ],
            Push::of::<ObjectsLightsPush>(),
            &[(0, face_size), (1, cfg.visibility_tolerance.to_bits())],
        )?;
        let records: Vec<SceneObject> = objects
            .iter()
            .enumerate()
            .map(|(i, o)| scene_object(o, i, cfg.colour))
            .collect();
        let too_many = |e| out_of_memory(objects.len(), e);
        // Device-local: every ray reads the records.
        let upload = Buffer::from_slice(ctx, "objects.scene.upload", &records).map_err(too_many)?;
        let scene =
            Buffer::new(ctx, "objects.scene", records.len(), Memory::Device).map_err(too_many)?;
        ctx.submit(None, |rec| {
            rec.copy(&upload, &scene);
            Ok(())
        })?;
        let mut shading = Vec::with_capacity(objects.len());
        for (i, o) in objects.iter().enumerate() {
            shading.push(Self::shading(ctx, &o.name(i), INITIAL_LIGHTS).map_err(too_many)?);
        }
        Ok(Objects {
            ctx: ctx.clone(),
            cfg: cfg.clone(),
            lights_kernel,
            kernel,
            warned_inside: objects.iter().map(|_| AtomicBool::new(false)).collect(),
            warned_unobserved: vec![false; objects.len()],
            records,
            scene,
            shading,
            width,
            height,
        })
    }

    fn shading(ctx: &Arc<Context>, name: &str, capacity: usize) -> Result<Shading> {
        Ok(Shading {
            lights: Buffer::new(
                ctx,
                &format!("objects.{name}.lights"),
                capacity,
                Memory::Upload,
            )?,
            shade: Buffer::new(
                ctx,
                &format!("objects.{name}.shade"),
                2 * capacity,
                Memory::Device,
            )?
            .with_texels()?,
            count: 0,
            inv_weight_sum: 0.0,
            ambient: [0.0; 3],
        })
    }

    /// The objects' GPU records, in order.
    pub fn records(&self) -> &[SceneObject] {
        &self.records
    }

    /// The stage's config.
    pub fn config(&self) -> &ObjectsConfig {
        &self.cfg
    }

    /// Sets this frame's shading: per object (in order), the lights of its own box
    /// (`lights[k]`, from `Lights::update` or `Lights::last`) and L_a, its box's mean observed
    /// colour (`ambient[k]`, from `Lights::observed_mean`); a box with no observed texel takes
    /// `frame_mean()`, the frame's mean linear colour (computed only then, once), with a
    /// warning once per object. Host
    /// writes: call it only when no submit that records this stage is in flight.
    pub fn update(
        &mut self,
        lights: &[ObjectLights],
        ambient: &[Option<[f64; 3]>],
        frame_mean: impl Fn() -> [f64; 3],
    ) -> Result<()> {
        let mut mean = None;
        let n = self.records.len();
        if lights.len() != n || ambient.len() != n {
            return Err(Error::Internal(format!(
                "objects.update: {} objects, {} light lists and {} ambient colours given",
                n,
                lights.len(),
                ambient.len()
            )));
        }
        for k in 0..n {
            let list: &[Light] = &lights[k].lights;
            if list.len() > self.shading[k].lights.len() {
                let name = format!("object{k}");
                self.shading[k] = Self::shading(&self.ctx, &name, list.len().next_power_of_two())?;
            }
            let records: Vec<SceneLight> = list
                .iter()
                .map(|l| super::lights::scene_light(l, k, 0.0))
                .collect();
            let sum: f64 = list.iter().map(|l| l.weight).sum();
            let s = &mut self.shading[k];
            s.lights.write(&records)?;
            s.count = list.len() as u32;
            s.inv_weight_sum = if sum > 0.0 { (1.0 / sum) as f32 } else { 0.0 };
            let la = match ambient[k] {
                Some(c) => c,
                None => {
                    if !self.warned_unobserved[k] {
                        self.warned_unobserved[k] = true;
                        log::warn!(
                            "object {k}: its environment box has no observed texel; its ambient light is the frame's mean colour"
                        );
                    }
                    *mean.get_or_insert_with(&frame_mean)
                }
            };
            s.ambient = la.map(|v| v as f32);
        }
        Ok(())
    }

    /// Records the object layer of one view into `out`: the camera `t_wc` with intrinsics `k`,
    /// a `size` (width, height) view, `real_depth` its real depth (camera z, m; 0 = missing;
    /// `size` pixels with a texel view), the boxes of `envbox`. Under the scope `objects`.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        rec: &mut Recorder,
        t_wc: &DMat4,
        k: &Intrinsics,
        size: (u32, u32),
        real_depth: &Buffer<f32>,
        envbox: &Envbox,
        out: &ObjectLayer,
    ) -> Result<()> {
        let (w, h) = size;
        let pixels = (w as usize) * (h as usize);
        if w > self.width
            || h > self.height
            || out.colour.len() < pixels
            || real_depth.len() < pixels
        {
            return Err(Error::Internal(format!(
                "objects.record: a {w}x{h} view, for a stage of at most {}x{}, a layer of {} and a depth of {} pixels",
                self.width,
                self.height,
                out.colour.len(),
                real_depth.len()
            )));
        }
        if envbox.boxes.len() != self.records.len() {
            return Err(Error::Internal(format!(
                "objects.record: {} boxes for {} objects",
                envbox.boxes.len(),
                self.records.len()
            )));
        }
        let camera = t_wc.w_axis.truncate();
        let mut todo = Vec::new();
        for (i, o) in self.records.iter().enumerate() {
            if inside_object(o, camera) {
                if !self.warned_inside[i].swap(true, Ordering::Relaxed) {
                    log::warn!("the camera is inside object {i}: it is not drawn while it is");
                }
                continue;
            }
            let centre = DVec3::new(o.centre[0] as f64, o.centre[1] as f64, o.centre[2] as f64);
            if let Some(b) = screen_bounds(centre, o.colour[3] as f64, t_wc, k, w, h) {
                todo.push((i, b));
            }
        }
        let t = t_wc.as_mat4().to_cols_array();
        rec.scope("objects", |rec| {
            rec.parallel(|rec| {
                rec.fill(&out.colour, 0);
                rec.fill(&out.depth, 0);
            });
            rec.parallel(|rec| {
                for &(i, _) in &todo {
                    let s = &self.shading[i];
                    let b = &envbox.boxes[i];
                    let push = ObjectsLightsPush {
                        object: i as u32,
                        light_count: s.count,
                        inv_weight_sum: s.inv_weight_sum,
                        pad: 0,
                    };
                    rec.dispatch(
                        &self.lights_kernel,
                        &[
                            &self.scene,
                            &s.lights,
                            &b.texels.texels(),
                            &b.counts.texels(),
                            &s.shade,
                        ],
                        &push,
                        [groups(s.count, 64), 1, 1],
                    );
                }
            });
            for &(i, b) in &todo {
                let s = &self.shading[i];
                let bx = &envbox.boxes[i];
                let push = ObjectsPush {
                    t_wc: t,
                    intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
                    ambient: [s.ambient[0], s.ambient[1], s.ambient[2], 0.0],
                    width: w,
                    height: h,
                    origin: b[0] | b[1] << 16,
                    end: b[2] | b[3] << 16,
                    object: i as u32,
                    objects: self.records.len() as u32,
                    light_count: s.count,
                    pad: 0,
                };
                rec.dispatch(
                    &self.kernel,
                    &[
                        &self.scene,
                        &s.shade.texels(),
                        &bx.texels.texels(),
                        &bx.counts.texels(),
                        &real_depth.texels(),
                        &out.colour,
                        &out.depth,
                    ],
                    &push,
                    self.kernel.groups_for(b[2] - b[0], b[3] - b[1]),
                );
            }
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::abi::objects::SUBSAMPLES;

    #[test]
    fn screen_bounds_hold_every_sample_that_sees_the_sphere() {
        let k = Intrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 23.5,
        };
        let (w, h) = (64u32, 48u32);
        let t_wc = DMat4::from_rotation_translation(
            glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.2, -0.3, 0.1),
            DVec3::new(0.1, -0.2, 0.3),
        );
        let o = t_wc.w_axis.truncate();
        let mut checked = 0;
        // Spheres in view, half out of it, near the camera and behind it.
        for (i, cam) in [
            DVec3::new(0.0, 0.0, 2.0),
            DVec3::new(0.9, 0.1, 1.5),
            DVec3::new(-0.3, 0.6, 1.0),
            DVec3::new(0.0, 0.0, 0.25),
            DVec3::new(0.0, 0.0, -1.0),
            DVec3::new(0.2, 0.0, 0.05),
        ]
        .into_iter()
        .enumerate()
        {
            let centre = t_wc.transform_point3(cam);
            let radius = 0.2 + 0.05 * i as f64;
            let bounds = screen_bounds(centre, radius, &t_wc, &k, w, h);
            for y in 0..h {
                for x in 0..w {
                    let mut offsets = vec![[0.0, 0.0]];
                    offsets.extend(SUBSAMPLES);
                    for s in offsets {
                        let (u, v) = (x as f64 + s[0], y as f64 + s[1]);
                        let dc = DVec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0).normalize();
                        let d = t_wc.transform_vector3(dc);
                        let oc = o - centre;
                        let b = oc.dot(d);
                        let disc = b * b - (oc.dot(oc) - radius * radius);
                        if disc < 0.0 || -b + disc.sqrt() <= 0.0 {
                            continue;
                        }
                        checked += 1;
                        let b = bounds.unwrap_or_else(|| panic!("sphere {i}: no bounds"));
                        assert!(
                            x >= b[0] && x < b[2] && y >= b[1] && y < b[3],
                            "sphere {i}: pixel ({x}, {y}) outside {b:?}"
                        );
                    }
                }
            }
        }
        assert!(checked > 1000);
        // Wholly behind the camera: none.
        let behind = t_wc.transform_point3(DVec3::new(0.0, 0.0, -1.0));
        assert_eq!(screen_bounds(behind, 0.3, &t_wc, &k, w, h), None);
    }
}
