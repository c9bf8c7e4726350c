//! A ray-cast test scene: a room corner (floor, back wall, left wall), a sphere and a box, with
//! a texture that is a function of the world point (so the photometric term has gradients);
//! the camera and pose helpers, and the CPU maps the kernel tests compare against.

use arlight::camera::{level_intrinsics, Intrinsics};
use arlight::capture::Capture;
use arlight::config::MapsConfig;
use arlight::cpu;
use glam::{DMat3, DMat4, DVec3};

#[derive(Clone, Copy)]
pub enum Scene {
    /// The textured corner with a sphere and a box.
    Corner,
    /// One untextured fronto-parallel plane at z = 2 m (world).
    Plane,
    /// Nothing within range: every depth missing.
    Empty,
}

fn texture(p: DVec3) -> [u8; 3] {
    let s = (p.x * 9.0).sin() * (p.y * 7.0).sin() + 0.5 * (p.z * 11.0 + p.x * 5.0).sin();
    let v = (128.0 + 90.0 * s.clamp(-1.4, 1.4) / 1.4) as u8;
    [v, (v as f32 * 0.8) as u8, 255 - v]
}

fn intersect(scene: Scene, o: DVec3, d: DVec3) -> Option<(f64, DVec3)> {
    let mut best: Option<(f64, DVec3)> = None;
    let mut take = |t: f64| {
        if t > 1e-6 && best.is_none_or(|b| t < b.0) {
            best = Some((t, o + d * t));
        }
    };
    match scene {
        Scene::Empty => {}
        Scene::Plane => take((2.0 - o.z) / d.z),
        Scene::Corner => {
            take((1.0 - o.y) / d.y); // floor, y down
            take((3.5 - o.z) / d.z); // back wall
            take((-1.6 - o.x) / d.x); // left wall
            take((2.0 - o.x) / d.x); // right wall
                                     // A sphere of radius 0.35 at (0.4, 0.3, 2.2).
            let c = DVec3::new(0.4, 0.3, 2.2);
            let oc = o - c;
            let b = oc.dot(d);
            let disc = b * b - (oc.dot(oc) - 0.35 * 0.35) * d.dot(d);
            if disc > 0.0 {
                take((-b - disc.sqrt()) / d.dot(d));
            }
            // An axis-aligned box [-0.9, -0.3] x [0.4, 1.0] x [1.8, 2.5] (slab test).
            let (lo, hi) = (DVec3::new(-0.9, 0.4, 1.8), DVec3::new(-0.3, 1.0, 2.5));
            let inv = d.recip();
            let (t1, t2) = ((lo - o) * inv, (hi - o) * inv);
            let (tn, tf) = (t1.min(t2).max_element(), t1.max(t2).min_element());
            if tn <= tf && tn > 0.0 {
                take(tn);
            }
        }
    }
    best
}

/// Renders `scene` at camera pose `t_wc` (exact depth, no noise).
pub fn render(scene: Scene, t_wc: &DMat4, w: u32, h: u32, k: &Intrinsics, index: usize) -> Capture {
    render_rays(scene, t_wc, w, h, k, index, |x, y| {
        DVec3::new((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0)
    })
}

/// The scene seen along `ray(x, y)` (camera coordinates, unit z) at each pixel.
pub fn render_rays(
    scene: Scene,
    t_wc: &DMat4,
    w: u32,
    h: u32,
    k: &Intrinsics,
    index: usize,
    ray: impl Fn(f64, f64) -> DVec3,
) -> Capture {
    let r = DMat3::from_mat4(*t_wc);
    let o = t_wc.w_axis.truncate();
    let mut depth = vec![0.0f32; (w * h) as usize];
    let mut colour = vec![0u8; 3 * (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let dc = ray(x as f64, y as f64);
            let i = (y * w + x) as usize;
            let c = match intersect(scene, o, r * dc) {
                Some((t, p)) => {
                    depth[i] = t as f32; // the ray has unit z in the camera: t is the depth
                    if matches!(scene, Scene::Plane) {
                        [128, 128, 128]
                    } else {
                        texture(p)
                    }
                }
                None => [40, 40, 40],
            };
            colour[3 * i..3 * i + 3].copy_from_slice(&c);
        }
    }
    Capture {
        index,
        timestamp: index as f64 / 30.0,
        colour_timestamp: index as f64 / 30.0,
        width: w,
        height: h,
        depth,
        colour,
        intrinsics: *k,
        colour_distortion: None,
        ground_truth: Some(*t_wc),
    }
}

pub fn intrinsics(w: u32) -> Intrinsics {
    let s = w as f64 / 640.0;
    Intrinsics {
        fx: 525.0 * s,
        fy: 525.0 * s,
        cx: w as f64 / 2.0 - 0.5,
        cy: (w as f64 * 0.75) / 2.0 - 0.5,
    }
}

pub fn pose(angles_deg: [f64; 3], t: [f64; 3]) -> DMat4 {
    let [a, b, c] = angles_deg.map(f64::to_radians);
    let r = DMat3::from_rotation_x(a) * DMat3::from_rotation_y(b) * DMat3::from_rotation_z(c);
    DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        DVec3::from(t).extend(1.0),
    )
}

/// One level of CPU maps: depth, intensity, packed normals, width, height.
pub type CpuLevel = (Vec<f32>, Vec<f32>, Vec<u32>, usize, usize);

pub fn cpu_maps(
    depth: &[f32],
    intensity: &[f32],
    w: usize,
    h: usize,
    k: &Intrinsics,
    cfg: &MapsConfig,
) -> Vec<CpuLevel> {
    let mut out = Vec::new();
    let (mut d, mut c, mut lw, mut lh) = (depth.to_vec(), intensity.to_vec(), w, h);
    for l in 0..cfg.levels {
        if l > 0 {
            (d, c, lw, lh) = cpu::maps::pyramid_down(&d, &c, lw, lh, 3.0 * cfg.sigma_range);
        }
        let n = cpu::maps::normals(
            &d,
            lw,
            lh,
            &level_intrinsics(k, l),
            cfg.normal_step as usize,
        );
        out.push((d.clone(), c.clone(), n, lw, lh));
    }
    out
}

/// Depth with holes, noise and steps, for the kernel tests.
pub fn rough_frame(w: u32, h: u32, t_wc: &DMat4) -> Capture {
    let mut f = render(Scene::Corner, t_wc, w, h, &intrinsics(w), 0);
    let mut s = 99u32;
    for d in f.depth.iter_mut() {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        if s % 17 == 0 {
            *d = 0.0;
        } else if *d > 0.0 {
            *d += 0.002 * ((s >> 8) as f32 / (1 << 24) as f32 - 0.5);
        }
    }
    f
}

/// The colour-warp tests' scene: the depth image at pose `a`, the colour image taken at a
/// moved pose b, and the true depth -> colour camera transform.
pub struct ColourMoved {
    pub k: Intrinsics,
    pub a: DMat4,
    /// Rendered at `a` (its depth is the frame's; its colour the truth at the depth's time).
    pub fa: Capture,
    /// Rendered at b (its colour is the frame's).
    pub fb: Capture,
    pub colour_from_depth: DMat4,
}

pub fn colour_moved() -> ColourMoved {
    let (w, h) = (320u32, 240u32);
    let k = intrinsics(w);
    let a = pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
    let b = a * pose([0.3, -0.4, 0.1], [0.006, -0.003, 0.004]);
    ColourMoved {
        k,
        a,
        fa: render(Scene::Corner, &a, w, h, &k, 0),
        fb: render(Scene::Corner, &b, w, h, &k, 1),
        colour_from_depth: b.inverse() * a,
    }
}
