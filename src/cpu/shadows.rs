//! Reference of `glsl/shadows.comp` (and of the culling it leaves out, which changes nothing):
//! every pixel's shadow factor in f64, brute force over every light and ray (DESIGN.md, soft
//! shadows; paper §4.1, fig. 6), with the exact sums the kernel forms and the rays whose hit
//! is too close to call between f32 and f64. A light's hits count only if the march along its
//! centre ray to the nearest hit against the accumulated depth finds no real surface between
//! (`real_occluder` in `glsl/common/shadows.glsl`, whose header gives the rule).

use glam::{DMat3, DMat4, DVec3};

use crate::abi::packing::unpack_normal;
use crate::abi::scene::{intersect_object, SceneLight, SceneObject, KIND_SPHERE};
use crate::abi::shadows::{MARCH_MAX, MARCH_STEP};
use crate::camera::Intrinsics;

/// A ray is "grazing" when growing or shrinking every object by this much (m) changes whether
/// it hits: its hit is within rounding of a miss.
pub const GRAZING: f64 = 1e-6;

/// A march's sample is too close to call between f32 and f64 when its projection lies within
/// this many pixels of a pixel boundary (and the pixels on either side decide otherwise) ...
pub const MARCH_PIXEL_MARGIN: f64 = 1e-3;
/// ... or its depth within this many metres of the stored depth plus the bias ...
pub const MARCH_DEPTH_MARGIN: f64 = 1e-4;
/// ... or (a solid sample) within this many metres of the march's end (its f32 rounding).
pub const MARCH_END_MARGIN: f64 = 1e-3;

/// What the reference finds at one pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelShadow {
    /// 1 - (1 - floor) sum w_n o_n / sum w_n over the lights in front, with the lights' own
    /// weights (1 where no ray is blocked, or the depth is missing).
    pub factor: f64,
    /// The kernel's numerator: sum over lights in front of hits_n (R / rays_n) q_n.
    pub num: u64,
    /// The kernel's denominator: sum over lights in front of q_n.
    pub den: u64,
    /// Rays that hit an object.
    pub hits: u32,
    /// Some ray is grazing, or some light lies within [`GRAZING`] of the surface's plane, or
    /// some march is too close to call ([`MARCH_PIXEL_MARGIN`] and the others): the pixel's
    /// sums are left out of an exact comparison.
    pub ambiguous: bool,
    /// Of which: some march is too close to call.
    pub march_ambiguous: bool,
    /// Rays that hit an object but whose light's march found a real surface before the hit.
    pub occluded: u32,
}

/// The inputs of one frame, as the GPU gets them.
pub struct Frame<'a> {
    pub width: u32,
    pub height: u32,
    /// Accumulated depth, metres, 0 = missing.
    pub depth: &'a [f32],
    /// Packed camera-frame normals (`abi::packing`), 0 = none.
    pub normal: &'a [u32],
    /// Camera-to-world pose; used as f32, as the kernel receives it.
    pub t_wc: &'a DMat4,
    /// Intrinsics; used as f32, as the kernel receives them.
    pub k: &'a Intrinsics,
    pub objects: &'a [SceneObject],
    pub lights: &'a [SceneLight],
    /// The lights' weights in fixed point (`abi::shadows::fixed_weights`).
    pub weights: &'a [u32],
    /// R (`abi::shadows::fixed_weights`).
    pub ray_lcm: u32,
    /// `[shadows] floor`.
    pub floor: f64,
}

/// An orthonormal basis (u, v) across the unit vector `d`: twin of `basis` in shadows.glsl
/// (Duff et al., JCGT 2017).
pub fn basis(d: DVec3) -> (DVec3, DVec3) {
    let s = if d.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + d.z);
    let b = d.x * d.y * a;
    (
        DVec3::new(1.0 + s * d.x * d.x * a, s * b, -s * d.x),
        DVec3::new(b, s + d.y * d.y * a, -d.y),
    )
}

/// The targets of light `l`'s 1 + k rays (fig. 6): its position, then k points evenly spaced
/// on the circle of its disc's radius around it, across the ray from `p`.
pub fn ray_targets(p: DVec3, l: &SceneLight) -> Vec<DVec3> {
    let centre = DVec3::new(
        l.position[0] as f64,
        l.position[1] as f64,
        l.position[2] as f64,
    );
    let rho = l.colour[3] as f64;
    let mut out = vec![centre];
    if l.rays > 0 {
        let (u, v) = basis((centre - p).normalize());
        for i in 0..l.rays {
            let a = std::f64::consts::TAU * i as f64 / l.rays as f64;
            out.push(centre + rho * (a.cos() * u + a.sin() * v));
        }
    }
    out
}

/// `object` with its radius (half-size) grown by `by` metres.
fn grown(object: &SceneObject, by: f64) -> SceneObject {
    let mut o = *object;
    o.centre[3] = (object.centre[3] as f64 + by).max(0.0) as f32;
    o
}

/// The depth's camera, as the march sees it: the f32 values the kernel gets, in f64.
pub struct DepthCamera<'a> {
    pub width: u32,
    pub height: u32,
    pub depth: &'a [f32],
    /// fx, fy, cx, cy.
    pub k: [f64; 4],
    /// World to camera directions: the transpose of the pose's rotation (as the kernel).
    pub r_cw: DMat3,
}

/// What the march finds for one sample: solid, and whether too close to call.
fn sample_solid(cam: &DepthCamera, px: (u32, u32), x: DVec3) -> (bool, bool) {
    if x.z <= 0.0 {
        return (false, false);
    }
    let u = x.x / x.z * cam.k[0] + cam.k[2] + 0.5;
    let v = x.y / x.z * cam.k[1] + cam.k[3] + 0.5;
    let solid_at = |qx: f64, qy: f64| -> (bool, bool) {
        if qx < 0.0 || qy < 0.0 || qx >= cam.width as f64 || qy >= cam.height as f64 {
            return (false, false);
        }
        let (qx, qy) = (qx as i64, qy as i64);
        if (qx - px.0 as i64).abs() <= 1 && (qy - px.1 as i64).abs() <= 1 {
            return (false, false);
        }
        let d = cam.depth[(qy * cam.width as i64 + qx) as usize] as f64;
        if d <= 0.0 {
            return (false, false);
        }
        let edge = d + 0.01 + 0.004 * d * d;
        (x.z > edge, (x.z - edge).abs() < MARCH_DEPTH_MARGIN)
    };
    // The pixel the kernel rounds to, and those on the far side of a boundary within the margin.
    let candidates = |t: f64| {
        let r = t.floor();
        let f = t - r;
        let mut c = vec![r];
        if f < MARCH_PIXEL_MARGIN {
            c.push(r - 1.0);
        } else if f > 1.0 - MARCH_PIXEL_MARGIN {
            c.push(r + 1.0);
        }
        c
    };
    let (us, vs) = (candidates(u), candidates(v));
    let (solid, mut ambiguous) = solid_at(us[0], vs[0]);
    for &qu in &us {
        for &qv in &vs {
            let (s, a) = solid_at(qu, qv);
            ambiguous |= a || s != solid;
        }
    }
    (solid, ambiguous)
}

/// Whether a real surface lies between the camera-frame point `pcam` of pixel `px` and a hit
/// `len` metres from it along the unit camera-frame direction `u` (`real_occluder`), and
/// whether that is too close to call.
pub fn real_occluder(
    cam: &DepthCamera,
    pcam: DVec3,
    px: (u32, u32),
    u: DVec3,
    len: f64,
) -> (bool, bool) {
    let mut ambiguous = false;
    for j in 1..MARCH_MAX {
        let s = (j as f32 * MARCH_STEP) as f64;
        let near_end = (s - len).abs() < MARCH_END_MARGIN;
        if s >= len && !near_end {
            break;
        }
        let (solid, a) = sample_solid(cam, px, pcam + s * u);
        if near_end {
            // Taken or not by the kernel: ambiguous if it would decide.
            ambiguous |= solid || a;
            continue;
        }
        if solid && !a {
            return (true, false);
        }
        ambiguous |= a;
    }
    (false, ambiguous)
}

/// Whether the segment from `p` to `q` hits an object (as `object_rays` in shadows.glsl; each
/// object it hits is marked in `hit_objects`), and whether that is within rounding: grown or
/// shrunk by [`GRAZING`], some object answers otherwise.
pub fn segment_hits(
    p: DVec3,
    q: DVec3,
    objects: &[SceneObject],
    hit_objects: &mut [bool],
) -> (bool, bool) {
    let to = q - p;
    let len = to.length();
    let d = to / len;
    let (mut hit, mut grazing) = (false, false);
    for (o, marked) in objects.iter().zip(hit_objects.iter_mut()) {
        let test = |by: f64| intersect_object(&grown(o, by), p, d, 0.0, len).is_some();
        grazing |= test(GRAZING) != test(-GRAZING);
        if test(0.0) {
            hit = true;
            *marked = true;
        }
    }
    (hit, grazing)
}

/// How far along the unit direction `d` from `p` the march goes for an object a light's ray
/// hits (`march_length` in shadows.glsl): to the near side of its own bounding sphere.
pub fn march_length(o: &SceneObject, p: DVec3, d: DVec3) -> f64 {
    let c = DVec3::new(o.centre[0] as f64, o.centre[1] as f64, o.centre[2] as f64);
    let r = o.centre[3] as f64;
    let br = if o.kind == KIND_SPHERE {
        r
    } else {
        3f64.sqrt() * r
    };
    (c - p).dot(d) - br
}

/// Every pixel's shadow (row-major).
pub fn shadows(f: &Frame) -> Vec<PixelShadow> {
    let t_wc = f.t_wc.as_mat4().as_dmat4();
    let rot = DMat3::from_mat4(t_wc);
    let k = Intrinsics {
        fx: f.k.fx as f32 as f64,
        fy: f.k.fy as f32 as f64,
        cx: f.k.cx as f32 as f64,
        cy: f.k.cy as f32 as f64,
    };
    let lights: Vec<(DVec3, &SceneLight)> = f
        .lights
        .iter()
        .map(|l| {
            (
                DVec3::new(
                    l.position[0] as f64,
                    l.position[1] as f64,
                    l.position[2] as f64,
                ),
                l,
            )
        })
        .collect();
    let cam = DepthCamera {
        width: f.width,
        height: f.height,
        depth: f.depth,
        k: [k.fx, k.fy, k.cx, k.cy],
        r_cw: rot.transpose(),
    };
    let mut out = Vec::with_capacity(f.depth.len());
    for y in 0..f.height {
        for x in 0..f.width {
            let i = (y * f.width + x) as usize;
            let z = f.depth[i] as f64;
            if z <= 0.0 || f.objects.is_empty() || f.lights.is_empty() {
                out.push(PixelShadow {
                    factor: 1.0,
                    ..Default::default()
                });
                continue;
            }
            let pc = DVec3::new(
                (x as f64 - k.cx) / k.fx * z,
                (y as f64 - k.cy) / k.fy * z,
                z,
            );
            let p = t_wc.transform_point3(pc);
            let normal = (f.normal[i] != 0).then(|| rot * unpack_normal(f.normal[i]).as_dvec3());
            let mut px = PixelShadow::default();
            let (mut sum_w, mut sum_wo) = (0.0, 0.0);
            for (n, (centre, l)) in lights.iter().enumerate() {
                if let Some(nw) = normal {
                    let to = *centre - p;
                    let d = nw.dot(to);
                    if d.abs() <= GRAZING * to.length() {
                        px.ambiguous = true;
                    }
                    if d <= 0.0 {
                        continue;
                    }
                }
                let targets = ray_targets(p, l);
                let mut hits = 0u32;
                let mut hit_objects = vec![false; f.objects.len()];
                for q in &targets {
                    let (hit, grazing) = segment_hits(p, *q, f.objects, &mut hit_objects);
                    hits += hit as u32;
                    px.ambiguous |= grazing;
                }
                // One march per light, along the ray to its centre, to the nearest object hit.
                let d = (*centre - p).normalize();
                let len = f
                    .objects
                    .iter()
                    .zip(&hit_objects)
                    .filter(|(_, &hit)| hit)
                    .map(|(o, _)| march_length(o, p, d))
                    .fold(f64::INFINITY, f64::min);
                if hits > 0 {
                    let u = cam.r_cw * d;
                    let (solid, march) = real_occluder(&cam, pc, (x, y), u, len);
                    if solid {
                        px.occluded += hits;
                        hits = 0;
                    }
                    px.ambiguous |= march;
                    px.march_ambiguous |= march;
                }
                let rays = targets.len() as u64;
                let w = l.position[3] as f64;
                sum_w += w;
                sum_wo += w * hits as f64 / rays as f64;
                px.hits += hits;
                px.den += f.weights[n] as u64;
                px.num += hits as u64 * (f.ray_lcm as u64 / rays) * f.weights[n] as u64;
            }
            px.factor = if sum_wo > 0.0 {
                1.0 - (1.0 - f.floor) * sum_wo / sum_w
            } else {
                1.0
            };
            out.push(px);
        }
    }
    out
}
