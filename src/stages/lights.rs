//! Stage 7, `lights` (paper §3.3): light cells on each environment box. `glsl/lights.comp`
//! sums each 10x10-texel cell; the host turns the cells whose ratio of candidates to observed
//! texels exceeds phi into lights, merges them, keeps them across frames, and drops those whose
//! cell stops passing. It also measures the coverage and where to look next.

use crate::abi::scene::{extra_rays, SceneLight};
use std::sync::Arc;

use glam::DVec3;
use serde::Serialize;

use super::envbox::Envbox;
use crate::abi::colour::srgb_to_linear;
use crate::abi::envbox::{face_direction, FACES};
use crate::abi::lights::{CellSums, LightsPush};
use crate::config::LightsConfig;
use crate::error::Result;
use crate::gpu::{Binding, Buffer, Context, Kernel, Memory, Push, Recorder};
use crate::spirv;

crate::push_constants!(LightsPush {
    face_size,
    cell,
    min_value,
    max_saturation,
    min_distance,
    reject_linear
});

/// A detected light (world frame), as `lights.json` lists it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Light {
    pub id: u32,
    pub object: String,
    /// Position in the world frame, metres.
    pub position: [f64; 3],
    /// Mean linear colour of its candidates.
    pub colour: [f64; 3],
    /// Its cell's ratio of candidates to observed texels.
    pub weight: f64,
    pub face: &'static str,
    /// `[cu, cv]`: the cell's column and row on its face.
    pub cell: [u32; 2],
    pub first_seen: usize,
    pub last_seen: usize,
    /// Distance from the box centre, metres (not in lights.json).
    #[serde(skip)]
    pub distance: f64,
}

/// Coverage of one box: the share of texels observed at least once.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Coverage {
    pub overall: f64,
    /// Per face, in `FACES` order.
    pub faces: std::collections::BTreeMap<&'static str, f64>,
    /// Unit direction (world) to the centre of the largest unobserved region, when any.
    pub look_here_next: Option<[f64; 3]>,
}

/// The per-object results of the light pass of one frame.
#[derive(Clone, Debug, Default)]
pub struct ObjectLights {
    pub lights: Vec<Light>,
    pub coverage: Coverage,
}

/// The lights stage: its kernel, each object's cell sums, and the lights kept across frames.
pub struct Lights {
    cfg: LightsConfig,
    mark: Kernel,
    kernel: Kernel,
    /// Per object: the cell sums, their readback, and the cells marked dirty this frame.
    cells: Vec<(Buffer<CellSums>, Buffer<CellSums>, Buffer<u32>)>,
    points: usize,
    face_size: u32,
    kept: Vec<Vec<Light>>,
    next_id: u32,
    last: Vec<ObjectLights>,
}

impl Lights {
    /// Creates the stage for the boxes of `envbox`.
    pub fn new(ctx: &Arc<Context>, cfg: &LightsConfig, envbox: &Envbox) -> Result<Self> {
        let mark = Kernel::new(
            ctx,
            "lights_mark",
            spirv!("lights_mark"),
            &[Binding::Buffer; 2],
            Push::of::<LightsPush>(),
            &[],
        )?;
        let kernel = Kernel::new(
            ctx,
            "lights_cells",
            spirv!("lights_cells"),
            &[
                Binding::Texels,
                Binding::Texels,
                Binding::Buffer,
                Binding::Buffer,
            ],
            Push::of::<LightsPush>(),
            &[],
        )?;
        let face_size = envbox.config().face_size;
        let n = 6 * (face_size / cfg.cell).pow(2) as usize;
        let mut cells = Vec::new();
        for b in &envbox.boxes {
            cells.push((
                Buffer::new(ctx, &format!("lights.{}.cells", b.name), n, Memory::Device)?,
                Buffer::new(
                    ctx,
                    &format!("lights.{}.cells.read", b.name),
                    n,
                    Memory::Readback,
                )?,
                Buffer::new(ctx, &format!("lights.{}.dirty", b.name), n, Memory::Device)?,
            ));
        }
        ctx.submit(None, |rec| {
            for (sums, _, dirty) in &cells {
                rec.fill(sums, 0);
                rec.fill(dirty, 0);
            }
            Ok(())
        })?;
        Ok(Lights {
            cfg: cfg.clone(),
            mark,
            kernel,
            cells,
            points: envbox.points(),
            face_size,
            kept: vec![Vec::new(); envbox.boxes.len()],
            next_id: 0,
            last: Vec::new(),
        })
    }

    /// Records the cell sums of every box and their copy to the host.
    pub fn record(&self, rec: &mut Recorder, envbox: &Envbox) {
        let push = LightsPush {
            face_size: self.face_size,
            cell: self.cfg.cell,
            min_value: self.cfg.min_value,
            max_saturation: self.cfg.max_saturation,
            min_distance: self.cfg.min_distance,
            // sRGB -> linear of min_value (IEC 61966-2-1), less a margin that keeps the early
            // rejection exact: a texel this dark is darker than min_value whatever the rounding.
            reject_linear: srgb_to_linear(self.cfg.min_value) * (1.0 - 1e-4),
        };
        rec.scope("lights", |rec| {
            for (b, (cells, read, dirty)) in envbox.boxes.iter().zip(&self.cells) {
                rec.dispatch(
                    &self.mark,
                    &[&b.touched, dirty],
                    &push,
                    self.mark.groups_for(self.points as u32, 1),
                );
                rec.dispatch(
                    &self.kernel,
                    &[&b.texels.texels(), &b.counts.texels(), cells, dirty],
                    &push,
                    self.kernel.groups_for(cells.len() as u32, 1),
                );
                rec.copy(cells, read);
            }
        });
    }

    /// The cell sums of object `index` from the last submit that recorded this stage.
    pub fn cells(&self, index: usize) -> Result<&[CellSums]> {
        self.cells[index].1.read()
    }

    /// L_a of object `index` (stage 8): its box's mean observed linear colour from the last
    /// submit that recorded this stage; None while no texel is observed.
    pub fn observed_mean(&self, index: usize) -> Result<Option<[f64; 3]>> {
        Ok(observed_mean(self.cells(index)?))
    }

    /// After the frame's submit: turns the cell sums into lights and coverage, per object.
    pub fn update(&mut self, frame: usize, envbox: &Envbox) -> Result<Vec<ObjectLights>> {
        let mut out = Vec::new();
        for (k, b) in envbox.boxes.iter().enumerate() {
            let cells = self.cells[k].1.read()?;
            let found = detect(cells, self.face_size, &self.cfg, &b.name, b.centre);
            let lights = persist(
                found,
                &self.kept[k],
                frame,
                &mut self.next_id,
                self.face_size,
                self.cfg.cell,
            );
            self.kept[k] = lights.clone();
            out.push(ObjectLights {
                lights,
                coverage: coverage(cells, self.face_size, self.cfg.cell),
            });
        }
        self.last = out.clone();
        Ok(out)
    }

    /// The result of the last `update` (for a frame that does not update the boxes).
    pub fn last(&self) -> &[ObjectLights] {
        &self.last
    }
}

/// The mean linear colour of the observed texels of a box's `cells`; None when none is.
pub fn observed_mean(cells: &[CellSums]) -> Option<[f64; 3]> {
    let mut sum = [0.0f64; 3];
    let mut n = 0u64;
    for c in cells {
        n += c.observed as u64;
        for (s, v) in sum.iter_mut().zip(&c.observed_colour) {
            *s += *v as f64;
        }
    }
    (n > 0).then(|| sum.map(|s| s / n as f64))
}

/// The angle a cell subtends at the centre of a face, radians: its nominal angular size.
pub fn cell_angle(face_size: u32, cell: u32) -> f64 {
    2.0 * cell as f64 / face_size as f64
}

/// The GPU record of `light`, found in box `box_index`: its disc's radius is the cell's
/// nominal angle (`cell_angle`) times its distance from the box centre (DESIGN.md, soft
/// shadows, ours).
pub fn scene_light(light: &Light, box_index: usize, cell_angle: f64) -> SceneLight {
    let [x, y, z] = light.position.map(|v| v as f32);
    let [r, g, b] = light.colour.map(|v| v as f32);
    SceneLight {
        position: [x, y, z, light.weight as f32],
        colour: [r, g, b, (cell_angle * light.distance) as f32],
        box_index: box_index as u32,
        rays: extra_rays(light.weight),
        pad: [0; 2],
    }
}

/// The lights of one frame's cells (DESIGN.md, light cells): a cell with at least
/// `min_observed` observed texels and a ratio of candidates to observed texels above phi. In
/// face, then cell order; lights within one cell's footprint of an earlier one merge into it;
/// the heaviest `max_lights` are kept.
pub fn detect(
    cells: &[CellSums],
    face_size: u32,
    cfg: &LightsConfig,
    object: &str,
    centre: DVec3,
) -> Vec<Light> {
    let per_side = face_size / cfg.cell;
    let angle = cell_angle(face_size, cfg.cell);
    let mut lights: Vec<Light> = Vec::new();
    for (id, c) in cells.iter().enumerate() {
        if c.observed < cfg.min_observed || c.candidates == 0 {
            continue;
        }
        let ratio = c.candidates as f64 / c.observed as f64;
        if ratio <= cfg.phi as f64 {
            continue;
        }
        let dir = DVec3::new(
            c.direction[0] as f64,
            c.direction[1] as f64,
            c.direction[2] as f64,
        )
        .normalize_or_zero();
        if dir == DVec3::ZERO {
            continue;
        }
        let n = c.candidates as f64;
        let distance = c.distance as f64 / n;
        let position = centre + dir * distance;
        let colour = [
            c.colour[0] as f64 / n,
            c.colour[1] as f64 / n,
            c.colour[2] as f64 / n,
        ];
        let face = id / (per_side * per_side) as usize;
        let cell = [
            (id % per_side as usize) as u32,
            ((id / per_side as usize) % per_side as usize) as u32,
        ];
        let light = Light {
            id: 0,
            object: object.to_string(),
            position: position.to_array(),
            colour,
            weight: ratio,
            face: FACES[face],
            cell,
            first_seen: 0,
            last_seen: 0,
            distance,
        };
        let footprint = angle * distance;
        match lights
            .iter_mut()
            .find(|l| DVec3::from(l.position).distance(position) < footprint)
        {
            // Merge: the mean of the two, weighted by their ratios; the heavier one's weight.
            Some(l) => {
                let (wa, wb) = (l.weight, ratio);
                let mix = |a: f64, b: f64| (a * wa + b * wb) / (wa + wb);
                for i in 0..3 {
                    l.position[i] = mix(l.position[i], light.position[i]);
                    l.colour[i] = mix(l.colour[i], light.colour[i]);
                }
                l.distance = mix(l.distance, distance);
                l.weight = wa.max(wb);
            }
            None => lights.push(light),
        }
    }
    // The heaviest first; the sort is stable, so ties keep face, then cell order.
    let mut order: Vec<usize> = (0..lights.len()).collect();
    order.sort_by(|&a, &b| lights[b].weight.total_cmp(&lights[a].weight));
    order.truncate(cfg.max_lights);
    order.sort_unstable();
    order.into_iter().map(|i| lights[i].clone()).collect()
}

/// Carries identities across frames: a light within one cell's footprint of a light kept from
/// the last frame takes its id and first_seen; others get a new id. Lights of the last frame
/// that no cell supports any more are dropped.
pub fn persist(
    found: Vec<Light>,
    kept: &[Light],
    frame: usize,
    next_id: &mut u32,
    face_size: u32,
    cell: u32,
) -> Vec<Light> {
    let angle = cell_angle(face_size, cell);
    let mut taken = vec![false; kept.len()];
    found
        .into_iter()
        .map(|mut l| {
            let p = DVec3::from(l.position);
            let best = kept
                .iter()
                .enumerate()
                .filter(|(i, k)| {
                    !taken[*i]
                        && DVec3::from(k.position).distance(p) < angle * k.distance.max(l.distance)
                })
                .min_by(|a, b| {
                    DVec3::from(a.1.position)
                        .distance(p)
                        .total_cmp(&DVec3::from(b.1.position).distance(p))
                });
            match best {
                Some((i, k)) => {
                    taken[i] = true;
                    l.id = k.id;
                    l.first_seen = k.first_seen;
                }
                None => {
                    l.id = *next_id;
                    *next_id += 1;
                    l.first_seen = frame;
                }
            }
            l.last_seen = frame;
            l
        })
        .collect()
}

/// Coverage per face and overall from the cells' observed counts, and the direction to the
/// centre of the largest 4-connected region of never-observed cells.
pub fn coverage(cells: &[CellSums], face_size: u32, cell: u32) -> Coverage {
    let per_side = (face_size / cell) as usize;
    let per_face = per_side * per_side;
    let texels_per_face = (face_size as f64).powi(2);
    let mut cov = Coverage::default();
    let mut total = 0u64;
    for (f, name) in FACES.iter().enumerate() {
        let observed: u64 = cells[f * per_face..(f + 1) * per_face]
            .iter()
            .map(|c| c.observed as u64)
            .sum();
        total += observed;
        cov.faces.insert(name, observed as f64 / texels_per_face);
    }
    cov.overall = total as f64 / (6.0 * texels_per_face);
    // Largest unobserved region, face by face (a region does not cross faces).
    let mut seen = vec![false; cells.len()];
    let mut best: Option<(usize, usize, f64, f64)> = None; // (size, face, mean cu, mean cv)
    for start in 0..cells.len() {
        if seen[start] || cells[start].observed > 0 {
            continue;
        }
        let face = start / per_face;
        let (mut size, mut su, mut sv) = (0usize, 0.0, 0.0);
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(i) = stack.pop() {
            let local = i - face * per_face;
            let (u, v) = (local % per_side, local / per_side);
            size += 1;
            su += u as f64;
            sv += v as f64;
            let mut push = |uu: usize, vv: usize| {
                let j = face * per_face + vv * per_side + uu;
                if !seen[j] && cells[j].observed == 0 {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if u > 0 {
                push(u - 1, v);
            }
            if u + 1 < per_side {
                push(u + 1, v);
            }
            if v > 0 {
                push(u, v - 1);
            }
            if v + 1 < per_side {
                push(u, v + 1);
            }
        }
        if best.is_none_or(|b| size > b.0) {
            best = Some((size, face, su / size as f64, sv / size as f64));
        }
    }
    cov.look_here_next = best.map(|(_, face, u, v)| {
        let uv = [(u + 0.5) / per_side as f64, (v + 0.5) / per_side as f64];
        face_direction(face, uv).to_array()
    });
    cov
}
