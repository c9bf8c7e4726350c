//! Reference of `glsl/objects_lights.comp` + `glsl/objects.comp` in f64: the objects' layer
//! (premultiplied linear colour, coverage and camera z) by the same algorithm: per pixel the
//! centre ray and 4 rotated-grid sub-samples against every object, the real depth in front
//! hiding a hit; Phong by eq. 3-4, mirror and glass from the box with the parallax correction.

use crate::abi::envbox::cube_face_f64;
use glam::{DMat4, DVec3, DVec4};

use crate::abi::objects::{inside_object, SUBSAMPLES};
use crate::abi::scene::{
    intersect_object, SceneLight, SceneObject, FLAG_SKIPPED, MATERIAL_GLASS, MATERIAL_MIRROR,
};
use crate::camera::Intrinsics;
use crate::config::ObjectsConfig;

const FAR: f64 = 1e30;

/// One object's environment box as the shading reads it.
#[derive(Clone, Copy)]
pub struct BoxView<'a> {
    /// Box centre, world frame, metres.
    pub centre: DVec3,
    /// Texels per face side.
    pub face_size: u32,
    /// rgb linear colour, a distance from the centre (m); face-major, row, column.
    pub texels: &'a [[f32; 4]],
    /// Observation counts (0: never observed).
    pub counts: &'a [u32],
    /// L_a: the box's mean observed colour (or the fallback), linear.
    pub ambient: DVec3,
}

/// A shading light of one object (what `objects_lights.comp` writes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadeLight {
    /// World position, metres.
    pub position: DVec3,
    /// w_n / sum w times V_n (0: skipped).
    pub factor: f64,
    /// L_n times `factor`.
    pub colour: DVec3,
}

/// V_n and the factor of each of an object's lights (`objects_lights.comp`): V_n = 0 where the
/// box's observed texel in the light's direction holds a distance more than `tolerance` from
/// the light's; 1 otherwise (unobserved: nothing known to block it).
pub fn shade_lights(
    object: &SceneObject,
    lights: &[SceneLight],
    bx: &BoxView,
    tolerance: f64,
) -> Vec<ShadeLight> {
    let [cx, cy, cz, _] = object.centre.map(f64::from);
    let centre = DVec3::new(cx, cy, cz);
    let sum: f64 = lights.iter().map(|l| l.position[3] as f64).sum();
    let inv = if sum > 0.0 {
        (1.0 / sum) as f32 as f64
    } else {
        0.0
    };
    let n = bx.face_size;
    lights
        .iter()
        .map(|l| {
            let p = DVec3::new(
                l.position[0] as f64,
                l.position[1] as f64,
                l.position[2] as f64,
            );
            let to = p - centre;
            let distance = to.length();
            let mut visible = 1.0;
            if distance > 0.0 {
                let (face, uv) = cube_face_f64(to);
                let t = |x: f64| ((x * n as f64).floor().max(0.0) as u32).min(n - 1);
                let (i, j) = (t(uv[0]), t(uv[1]));
                let idx = ((face as u32 * n + j) * n + i) as usize;
                if bx.counts[idx] > 0 && (bx.texels[idx][3] as f64 - distance).abs() > tolerance {
                    visible = 0.0;
                }
            }
            let factor = l.position[3] as f64 * inv * visible;
            ShadeLight {
                position: p,
                factor,
                colour: DVec3::new(l.colour[0] as f64, l.colour[1] as f64, l.colour[2] as f64)
                    * factor,
            }
        })
        .collect()
}

/// What the objects are shaded with: the records, each object's box and its shading lights.
pub struct Scene<'a> {
    pub objects: &'a [SceneObject],
    /// Per object, its box.
    pub boxes: Vec<BoxView<'a>>,
    /// Per object, its lights ([`shade_lights`]).
    pub lights: Vec<Vec<ShadeLight>>,
    pub cfg: &'a ObjectsConfig,
}

/// The view the layer is rendered for.
pub struct View<'a> {
    /// Camera-to-world pose.
    pub t_wc: DMat4,
    pub k: Intrinsics,
    pub width: u32,
    pub height: u32,
    /// The real depth (camera z, m; 0 = missing), `width` x `height`.
    pub real_depth: &'a [f32],
}

/// What the camera ray through a pixel position sees.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// The nearest object; None: none, or the real surface in front of it.
    pub id: Option<usize>,
    /// Distance along the ray, metres.
    pub t: f64,
    /// Outward unit normal at the hit.
    pub n: DVec3,
    /// Camera z of the hit, metres.
    pub z: f64,
    /// The ray's unit direction (world).
    pub d: DVec3,
}

/// The real depth at pixel position `xy`, as `real_depth_at` in objects.comp.
pub fn real_depth_at(view: &View, xy: [f64; 2]) -> f64 {
    let (w, h) = (view.width as i64, view.height as i64);
    let at = |x: i64, y: i64| view.real_depth[(y * w + x) as usize] as f64;
    let (fx0, fy0) = (xy[0].floor(), xy[1].floor());
    let (fx, fy) = (xy[0] - fx0, xy[1] - fy0);
    let (px, py) = (fx0 as i64, fy0 as i64);
    let (x1, y1) = ((px + 1).clamp(0, w - 1), (py + 1).clamp(0, h - 1));
    let (x0, y0) = (px.clamp(0, w - 1), py.clamp(0, h - 1));
    let (d00, d10, d01, d11) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
    let lo = d00.min(d10).min(d01.min(d11));
    let hi = d00.max(d10).max(d01.max(d11));
    if lo > 0.0 && hi <= 1.05 * lo {
        let a = d00 + (d10 - d00) * fx;
        let b = d01 + (d11 - d01) * fx;
        return a + (b - a) * fy;
    }
    let nx = ((xy[0] + 0.5).floor() as i64).clamp(0, w - 1);
    let ny = ((xy[1] + 0.5).floor() as i64).clamp(0, h - 1);
    at(nx, ny)
}

/// The camera ray through pixel position `xy` (pixel centres at integers) against every
/// object not skipped, and the real-depth test.
pub fn classify(scene: &Scene, view: &View, xy: [f64; 2]) -> Sample {
    let k = &view.k;
    let dc = DVec3::new((xy[0] - k.cx) / k.fx, (xy[1] - k.cy) / k.fy, 1.0).normalize();
    let o = view.t_wc.w_axis.truncate();
    let d = view.t_wc.transform_vector3(dc);
    let mut s = Sample {
        id: None,
        t: FAR,
        n: DVec3::ZERO,
        z: 0.0,
        d,
    };
    for (i, obj) in scene.objects.iter().enumerate() {
        if obj.flags & FLAG_SKIPPED != 0 || inside_object(obj, o) {
            continue;
        }
        if let Some(hit) = intersect_object(obj, o, d, 0.0, s.t) {
            s.id = Some(i);
            s.t = hit.t;
            s.n = hit.normal;
        }
    }
    if s.id.is_some() {
        s.z = s.t * dc.z;
        let real = real_depth_at(view, xy);
        if real > 0.0 && s.z > real {
            s.id = None;
        }
    }
    s
}

/// Bilinear lookup of `bx` in direction `r` within its face (edges clamped): the colour (an
/// unobserved texel counts as L_a) and the distance over the observed texels (None: none).
pub fn box_lookup(bx: &BoxView, r: DVec3) -> (DVec3, Option<f64>) {
    let n = bx.face_size as i64;
    let (face, uv) = cube_face_f64(r);
    let st = [uv[0] * n as f64 - 0.5, uv[1] * n as f64 - 0.5];
    let s0 = [st[0].floor(), st[1].floor()];
    let f = [st[0] - s0[0], st[1] - s0[1]];
    let c = |v: i64| v.clamp(0, n - 1);
    let (i0, j0) = (c(s0[0] as i64), c(s0[1] as i64));
    let (i1, j1) = (c(s0[0] as i64 + 1), c(s0[1] as i64 + 1));
    let base = face as i64 * n * n;
    let w = [
        (1.0 - f[0]) * (1.0 - f[1]),
        f[0] * (1.0 - f[1]),
        (1.0 - f[0]) * f[1],
        f[0] * f[1],
    ];
    let idx = [
        base + j0 * n + i0,
        base + j0 * n + i1,
        base + j1 * n + i0,
        base + j1 * n + i1,
    ];
    let mut colour = DVec3::ZERO;
    let (mut wsum, mut dsum) = (0.0, 0.0);
    for (wk, &t) in w.iter().zip(&idx) {
        let texel = bx.texels[t as usize];
        if bx.counts[t as usize] > 0 {
            colour += *wk * DVec3::new(texel[0] as f64, texel[1] as f64, texel[2] as f64);
            wsum += wk;
            dsum += wk * texel[3] as f64;
        } else {
            colour += *wk * bx.ambient;
        }
    }
    (colour, (wsum > 0.0).then(|| dsum / wsum))
}

/// The box seen from `p` (world) along unit `r`: with `parallax`, where the ray meets the
/// stored distances (distance impostors, Szirmay-Kalos et al. 2005): from the ray point that
/// the distance stored along `r` gives, 3 fixed-point steps t += D(x/|x|) - |x|.
pub fn environment(bx: &BoxView, parallax: bool, p: DVec3, r: DVec3) -> DVec3 {
    let o = p - bx.centre;
    let mut dir = r;
    let first = box_lookup(bx, r).1.filter(|&d| d > 0.0);
    if let (true, Some(dist)) = (parallax, first) {
        let mut t = (dist - o.dot(r)).max(0.0);
        for _ in 0..3 {
            let x = o + t * r;
            let len = x.length();
            if len == 0.0 {
                break;
            }
            let Some(dist) = box_lookup(bx, x / len).1.filter(|&d| d > 0.0) else {
                break;
            };
            t = (t + dist - len).max(0.0);
        }
        let x = o + t * r;
        let len = x.length();
        if len > 0.0 {
            dir = x / len;
        }
    }
    box_lookup(bx, dir).0
}

/// Refraction of unit `d` at unit normal `n` facing it, eta = n1 / n2; None on total internal
/// reflection.
pub fn refract(d: DVec3, n: DVec3, eta: f64) -> Option<DVec3> {
    let c = -n.dot(d);
    let k = 1.0 - eta * eta * (1.0 - c * c);
    (k >= 0.0).then(|| (eta * d + (eta * c - k.sqrt()) * n).normalize())
}

fn reflect(d: DVec3, n: DVec3) -> DVec3 {
    d - 2.0 * n.dot(d) * n
}

/// The linear colour of a sample that hit object `s.id` (as `shade_sample` in objects.comp).
pub fn shade_sample(scene: &Scene, view: &View, s: &Sample) -> DVec3 {
    let id = s.id.expect("a hit");
    let obj = &scene.objects[id];
    let bx = &scene.boxes[id];
    let cfg = scene.cfg;
    let parallax = cfg.parallax;
    let o = view.t_wc.w_axis.truncate();
    let p = o + s.t * s.d;
    let n = s.n;
    match obj.material {
        MATERIAL_MIRROR => environment(bx, parallax, p, reflect(s.d, n)),
        MATERIAL_GLASS => {
            let ior = cfg.ior as f64;
            let refl = environment(bx, parallax, p, reflect(s.d, n));
            let cos_i = (-s.d.dot(n)).clamp(0.0, 1.0);
            // Schlick 1994; with ior 1 there is no interface: nothing is reflected.
            let r0 = ((1.0 - ior) / (1.0 + ior)).powi(2);
            let fresnel = if cfg.ior == 1.0 {
                0.0
            } else {
                r0 + (1.0 - r0) * (1.0 - cos_i).powi(5)
            };
            let Some(t1) = refract(s.d, n, 1.0 / ior) else {
                return refl;
            };
            let eps = 1e-4 * obj.centre[3] as f64;
            let (mut q, mut dir) = (p, t1);
            if let Some(h) = intersect_object(obj, q, dir, eps, FAR) {
                q += h.t * dir;
                match refract(dir, -h.normal, ior) {
                    Some(out) => dir = out,
                    None => {
                        dir = reflect(dir, h.normal);
                        if let Some(h) = intersect_object(obj, q, dir, eps, FAR) {
                            q += h.t * dir;
                            if let Some(out) = refract(dir, -h.normal, ior) {
                                dir = out;
                            }
                        }
                    }
                }
            }
            let through = environment(bx, parallax, q, dir);
            through + (refl - through) * fresnel
        }
        _ => {
            let kd = DVec3::new(
                obj.colour[0] as f64,
                obj.colour[1] as f64,
                obj.colour[2] as f64,
            );
            let v = -s.d;
            let (mut diffuse, mut specular) = (DVec3::ZERO, DVec3::ZERO);
            for l in &scene.lights[id] {
                if l.factor == 0.0 {
                    continue;
                }
                let to = l.position - p;
                let len = to.length();
                if len == 0.0 {
                    continue;
                }
                let l_dir = to / len;
                let nl = n.dot(l_dir);
                if nl <= 0.0 {
                    continue;
                }
                let r = 2.0 * nl * n - l_dir;
                diffuse += l.colour * nl;
                specular += l.colour * r.dot(v).max(0.0).powf(cfg.shininess as f64);
            }
            kd * bx.ambient + kd * diffuse + cfg.ks as f64 * specular
        }
    }
}

/// One pixel's share from object `object` alone (one dispatch of objects.comp): premultiplied
/// colour + coverage, and its nearest camera z (None: no sample of it).
pub fn pixel_share(
    scene: &Scene,
    view: &View,
    x: u32,
    y: u32,
    object: usize,
) -> Option<(DVec4, f64)> {
    let xy = [x as f64, y as f64];
    let centre = classify(scene, view, xy);
    let subs = SUBSAMPLES.map(|o| classify(scene, view, [xy[0] + o[0], xy[1] + o[1]]));
    let edge = subs.iter().any(|s| s.id != centre.id);
    let mine = centre.id == Some(object) || subs.iter().any(|s| s.id == Some(object));
    if !mine {
        return None;
    }
    if !edge {
        return Some((shade_sample(scene, view, &centre).extend(1.0), centre.z));
    }
    let mut sum = DVec4::ZERO;
    let mut z = FAR;
    for s in subs.iter().filter(|s| s.id == Some(object)) {
        sum += 0.25 * shade_sample(scene, view, s).extend(1.0);
        z = z.min(s.z);
    }
    (sum.w > 0.0).then_some((sum, z))
}

/// The whole layer: per pixel the premultiplied colour + coverage summed over the objects in
/// order, and the nearest camera z (0: none).
pub fn render(scene: &Scene, view: &View) -> (Vec<DVec4>, Vec<f64>) {
    let n = (view.width * view.height) as usize;
    let mut colour = vec![DVec4::ZERO; n];
    let mut depth = vec![0.0; n];
    for y in 0..view.height {
        for x in 0..view.width {
            let i = (y * view.width + x) as usize;
            for k in 0..scene.objects.len() {
                if let Some((c, z)) = pixel_share(scene, view, x, y, k) {
                    colour[i] += c;
                    depth[i] = if depth[i] > 0.0 {
                        f64::min(depth[i], z)
                    } else {
                        z
                    };
                }
            }
        }
    }
    (colour, depth)
}
