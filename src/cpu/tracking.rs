//! Reference of `glsl/tracking_associate.comp` + `glsl/tracking_reduce.comp`: the same
//! association, residuals and weights, summed in f64 in pixel order. Returns the `TERMS` floats
//! of `stages::tracking::System::from_terms`.

use glam::{Mat3, Mat4, Vec2, Vec3, Vec4Swizzles};

use crate::abi::camera::back_project;
use crate::abi::depth_noise::depth_noise_weight;
use crate::abi::packing::unpack_normal;
use crate::abi::tracking::TERMS;
use crate::camera::Intrinsics;
use crate::config::TrackingConfig;

/// One level's maps as `cpu::maps` makes them (normals packed).
pub struct LevelMaps<'a> {
    pub width: usize,
    pub height: usize,
    pub depth: &'a [f32],
    pub normal: &'a [u32],
    pub intensity: &'a [f32],
}

fn huber(r: f32, k: f32) -> f32 {
    if r.abs() <= k {
        1.0
    } else {
        k / r.abs()
    }
}

fn add_row(acc: &mut [f64; TERMS], j: [f32; 6], r: f32, w: f32) {
    let mut k = 0;
    for a in 0..6 {
        for b in a..6 {
            acc[k] += (w * j[a] * j[b]) as f64;
            k += 1;
        }
    }
    for a in 0..6 {
        acc[21 + a] += (w * j[a] * r) as f64;
    }
}

/// The index of the top-left pixel of the bilinear patch at `uv` (within the image).
fn patch(level: &LevelMaps, uv: Vec2) -> usize {
    let ax = (uv.x.floor() as usize).min(level.width - 2);
    let ay = (uv.y.floor() as usize).min(level.height - 2);
    ay * level.width + ax
}

/// A level's intensity sampled bilinearly at `uv` (within the image), with the bilinear
/// patch's own gradient (per pixel).
fn bilinear_with_gradient(level: &LevelMaps, uv: Vec2) -> (f32, Vec2) {
    let w = level.width;
    let j = patch(level, uv);
    let (ax, ay) = (j % w, j / w);
    let f = uv - Vec2::new(ax as f32, ay as f32);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let (a00, a01) = (level.intensity[j], level.intensity[j + 1]);
    let (a10, a11) = (level.intensity[j + w], level.intensity[j + w + 1]);
    let value = lerp(lerp(a00, a01, f.x), lerp(a10, a11, f.x), f.y);
    let g = Vec2::new(
        lerp(a01 - a00, a11 - a10, f.y),
        lerp(a10 - a00, a11 - a01, f.x),
    );
    (value, g)
}

/// The image gradient `g` (per pixel) of the intensity seen at the point `p` as a gradient in
/// space: d pi/dp^T g for the pinhole pi with intrinsics `k`.
fn projected_gradient(g: Vec2, k: &Intrinsics, p: Vec3) -> Vec3 {
    let iz = 1.0 / p.z;
    let s = Vec2::new(g.x * k.fx as f32 * iz, g.y * k.fy as f32 * iz);
    Vec3::new(s.x, s.y, -(s.x * p.x + s.y * p.y) * iz)
}

/// The photometric residual r = I_m(pi(p)) - I_c of the current pixel `i` (with depth), whose
/// point is `pcur` in the current camera and p = `t_mc` `pcur` in the model's, and its Jacobian
/// [rotation, translation] for the left update of `t_mc`; `None` where p or the colour's point
/// leaves its image. I_c is the frame's intensity at pixel `i`, or with `colour` = (C, s)
/// where C moves `pcur` (then J gains s [q x g_c, g_c]: C follows the update to first order,
/// q -> q - s (w x q + t)). `None` too where one of the model's 4 pixels of the bilinear patch
/// has no depth or one more than `max_distance` from p's (`tracking.max_distance`: the patch
/// would mix two surfaces across an occluding edge).
pub fn photometric(
    frame: &LevelMaps,
    model: &LevelMaps,
    i: usize,
    t_mc: &Mat4,
    colour: Option<(&Mat4, f32)>,
    k: &Intrinsics,
    max_distance: f32,
) -> Option<(f32, [f32; 6])> {
    photometric_row(frame, model, i, t_mc, colour, k, max_distance)
        .map(|r| (r.residual, r.jacobian))
}

/// A photometric row: [`photometric`]'s residual and Jacobian, and the two halves of its
/// cross information (`T_CROSS` in `glsl/common/tracking.glsl`).
pub struct PhotometricRow {
    pub residual: f32,
    pub jacobian: [f32; 6],
    /// The model's part of the Jacobian, [p x g, g].
    pub model: [f32; 6],
    /// The frame's own intensity gradient at the point as a gradient in space, in the model
    /// camera: at pixel `i` by forward differences (zero on the last row or column), or, with
    /// a colour warp, of its bilinear patch at the colour's point, rotated back.
    pub frame_gradient: Vec3,
}

/// [`photometric`] with the halves of the row's cross information.
pub fn photometric_row(
    frame: &LevelMaps,
    model: &LevelMaps,
    i: usize,
    t_mc: &Mat4,
    colour: Option<(&Mat4, f32)>,
    k: &Intrinsics,
    max_distance: f32,
) -> Option<PhotometricRow> {
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    let (w, h) = (model.width as f32, model.height as f32);
    let project = |q: Vec3| Vec2::new(fx * q.x / q.z + cx, fy * q.y / q.z + cy);
    let inside = |uv: Vec2| uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= w - 1.0 && uv.y <= h - 1.0;
    let (x, y) = ((i % frame.width) as f32, (i / frame.width) as f32);
    let pcur = back_project(k, x, y, frame.depth[i]);
    let p = (*t_mc * pcur.extend(1.0)).xyz();
    let uv = project(p);
    if p.z <= 0.0 || !inside(uv) {
        return None;
    }
    let rot = Mat3::from_mat4(*t_mc);
    let (ic, jr_c, jt_c, gf) = match colour {
        Some((c, s)) => {
            let q = c.transform_point3(pcur);
            let m = project(q);
            if q.z <= 0.0 || !inside(m) {
                return None;
            }
            let (ic, g) = bilinear_with_gradient(frame, m);
            let gq = projected_gradient(g, k, q);
            let gc = s * gq;
            let gf = rot * (Mat3::from_mat4(*c).transpose() * gq);
            (ic, q.cross(gc), gc, gf)
        }
        None => {
            let ic = frame.intensity[i];
            let (col, row) = (i % frame.width, i / frame.width);
            let gf = if col + 1 < frame.width && row + 1 < frame.height {
                let g = Vec2::new(
                    frame.intensity[i + 1] - ic,
                    frame.intensity[i + frame.width] - ic,
                );
                rot * projected_gradient(g, k, pcur)
            } else {
                Vec3::ZERO
            };
            (ic, Vec3::ZERO, Vec3::ZERO, gf)
        }
    };
    let j = patch(model, uv);
    let taps = [j, j + 1, j + model.width, j + model.width + 1].map(|t| model.depth[t]);
    if taps
        .iter()
        .any(|&z| z <= 0.0 || (z - p.z).abs() > max_distance)
    {
        return None;
    }
    let (im, g) = bilinear_with_gradient(model, uv);
    let gv = projected_gradient(g, k, p);
    let pg = p.cross(gv);
    let (jr, jt) = (pg + jr_c, gv + jt_c);
    Some(PhotometricRow {
        residual: im - ic,
        jacobian: [jr.x, jr.y, jr.z, jt.x, jt.y, jt.z],
        model: [pg.x, pg.y, pg.z, gv.x, gv.y, gv.z],
        frame_gradient: gf,
    })
}

/// Adds w (a c^T + c a^T) / 2 to the cross information (`T_CROSS`, upper triangle).
fn add_cross(acc: &mut [f64; TERMS], a: [f32; 6], c: [f32; 6], w: f32) {
    let mut k = 36;
    for i in 0..6 {
        for j in i..6 {
            acc[k] += (0.5 * w * (a[i] * c[j] + c[i] * a[j])) as f64;
            k += 1;
        }
    }
}

/// The reduced system of `frame` against `model` at `t_mc` (current -> model camera), with the
/// level's intrinsics `k`. With `colour` = (depth -> colour camera transform, its scale as in
/// `stages::tracking::ColourWarp`), the frame's intensity is sampled where the transform moves
/// each current point (no photometric residual where it leaves the image), and the Jacobian
/// follows the transform.
pub fn system(
    frame: &LevelMaps,
    model: &LevelMaps,
    t_mc: &Mat4,
    colour: Option<(&Mat4, f32)>,
    k: &Intrinsics,
    cfg: &TrackingConfig,
) -> [f64; TERMS] {
    let mut acc = [0.0f64; TERMS];
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    let (w, h) = (model.width as i64, model.height as i64);
    let cos_angle = cfg.max_angle_deg.to_radians().cos();
    let rot = Mat3::from_mat4(*t_mc);
    for i in 0..frame.width * frame.height {
        let zc = frame.depth[i];
        if zc <= 0.0 || zc < cfg.depth_min || zc > cfg.depth_max {
            continue;
        }
        acc[33] += 1.0;
        let nc = frame.normal[i];
        let (x, y) = ((i % frame.width) as f32, (i / frame.width) as f32);
        let pcur = back_project(k, x, y, zc);
        let p = (*t_mc * pcur.extend(1.0)).xyz();
        if nc == 0 || p.z <= 0.0 {
            acc[32] += 1.0;
            continue;
        }
        let uv = Vec2::new(fx * p.x / p.z + cx, fy * p.y / p.z + cy);
        let (qx, qy) = ((uv.x + 0.5).floor() as i64, (uv.y + 0.5).floor() as i64);
        if qx < 0 || qy < 0 || qx >= w || qy >= h {
            acc[32] += 1.0;
            continue;
        }
        let j = (qy * w + qx) as usize;
        let (zm, nm) = (model.depth[j], model.normal[j]);
        if zm <= 0.0 || nm == 0 || zm < cfg.depth_min || zm > cfg.depth_max {
            acc[32] += 1.0;
            continue;
        }
        let d = p - back_project(k, qx as f32, qy as f32, zm);
        if d.dot(d) > cfg.max_distance * cfg.max_distance {
            acc[30] += 1.0;
            continue;
        }
        let nmv = unpack_normal(nm);
        let n = rot * unpack_normal(nc);
        if n.dot(nmv) < cos_angle {
            acc[31] += 1.0;
            continue;
        }
        acc[29] += 1.0;
        acc[34] += p.z as f64;
        let r = nmv.dot(d);
        let wd = huber(r, cfg.huber_k);
        let pn = p.cross(nmv);
        let wn = if cfg.depth_noise {
            wd * depth_noise_weight(p.z)
        } else {
            wd
        };
        let jm = [pn.x, pn.y, pn.z, nmv.x, nmv.y, nmv.z];
        add_row(&mut acc, jm, r, wn);
        let pc = p.cross(n);
        add_cross(&mut acc, jm, [pc.x, pc.y, pc.z, n.x, n.y, n.z], wn);
        acc[27] += (wd * r * r) as f64;
        if cfg.photometric_weight > 0.0 {
            let Some(row) = photometric_row(frame, model, i, t_mc, colour, k, cfg.max_distance)
            else {
                continue;
            };
            let (rp, j) = (row.residual, row.jacobian);
            let wp = cfg.photometric_weight * huber(rp, cfg.photometric_huber);
            // As the point-to-plane row: the two terms keep their ratio at every depth.
            let wpn = if cfg.depth_noise {
                wp * depth_noise_weight(p.z)
            } else {
                wp
            };
            add_row(&mut acc, j, rp, wpn);
            let (gf, pg) = (row.frame_gradient, p.cross(row.frame_gradient));
            add_cross(
                &mut acc,
                row.model,
                [pg.x, pg.y, pg.z, gf.x, gf.y, gf.z],
                wpn,
            );
            acc[28] += (wp * rp * rp) as f64;
            acc[35] += 1.0;
        }
    }
    acc
}
