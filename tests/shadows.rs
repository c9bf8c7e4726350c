//! The shadows stage: the GPU against the f64 reference (`cpu::shadows`), the shadow of a
//! sphere on a plane against the geometry (a point light's conic, a disc light's penumbra),
//! and culling, which must change no bit.

mod common;

use std::sync::Arc;

use arlight::abi::packing::pack_normal;
use arlight::abi::scene::{extra_rays, SceneLight, SceneObject, KIND_CUBE, KIND_SPHERE};
use arlight::abi::shadows::fixed_weights;
use arlight::camera::Intrinsics;
use arlight::config::{MapsConfig, ShadowsConfig};
use arlight::cpu;
use arlight::gpu::{Buffer, Context, Memory};
use arlight::stages::maps::{MapSet, Maps};
use arlight::stages::shadows::Shadows;
use common::scene::{pose, Scene};
use common::{read_back, upload};
use glam::{DMat3, DMat4, DVec3};

/// A frame's inputs: depth (m, 0 = missing) and packed camera-frame normals (0 = none).
struct Frame {
    w: u32,
    h: u32,
    k: Intrinsics,
    t_wc: DMat4,
    depth: Vec<f32>,
    normal: Vec<u32>,
}

fn intrinsics(w: u32, h: u32) -> Intrinsics {
    let f = 525.0 * w as f64 / 640.0;
    Intrinsics {
        fx: f,
        fy: f,
        cx: w as f64 / 2.0 - 0.5,
        cy: h as f64 / 2.0 - 0.5,
    }
}

/// The camera ray of pixel (x, y) in world axes (unit camera z) and the camera's position.
fn ray(f: &Frame, x: f64, y: f64) -> (DVec3, DVec3) {
    let dc = DVec3::new((x - f.k.cx) / f.k.fx, (y - f.k.cy) / f.k.fy, 1.0);
    (f.t_wc.w_axis.truncate(), DMat3::from_mat4(f.t_wc) * dc)
}

/// Planes `n . X = d` (world, n unit) rendered as depth, with the exact normals, packed as the
/// maps stage packs them (camera frame, towards the camera). Pixels in `holes` (x0, y0, x1, y1)
/// have no depth.
fn planes(w: u32, h: u32, t_wc: DMat4, planes: &[(DVec3, f64)], holes: &[[u32; 4]]) -> Frame {
    let mut f = Frame {
        w,
        h,
        k: intrinsics(w, h),
        t_wc,
        depth: vec![0.0; (w * h) as usize],
        normal: vec![0; (w * h) as usize],
    };
    let r = DMat3::from_mat4(t_wc);
    for y in 0..h {
        for x in 0..w {
            if holes
                .iter()
                .any(|b| x >= b[0] && x < b[2] && y >= b[1] && y < b[3])
            {
                continue;
            }
            let (o, d) = ray(&f, x as f64, y as f64);
            let mut best: Option<(f64, DVec3)> = None;
            for &(n, off) in planes {
                let t = (off - n.dot(o)) / n.dot(d);
                if t > 0.0 && best.is_none_or(|b| t < b.0) {
                    best = Some((t, n));
                }
            }
            if let Some((t, n)) = best {
                let i = (y * w + x) as usize;
                f.depth[i] = t as f32;
                let mut nc = r.transpose() * n;
                if nc.dot(d) > 0.0 {
                    nc = -nc;
                }
                f.normal[i] = pack_normal(nc.as_vec3());
            }
        }
    }
    f
}

/// The same depth with the maps stage's normals (GPU, one level), as the frame gets them.
fn with_maps_normals(ctx: &Arc<Context>, mut f: Frame) -> Frame {
    let cfg = MapsConfig::default();
    let maps = Maps::new(ctx, &cfg).unwrap();
    let set = MapSet::new(ctx, "test", f.w, f.h, 1).unwrap();
    let du = Buffer::from_slice(ctx, "depth.upload", &f.depth).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&du, &set.levels[0].depth);
        maps.record(rec, &set, &f.k);
        Ok(())
    })
    .unwrap();
    f.normal = read_back(ctx, &set.levels[0].normal);
    f
}

fn sphere(c: [f64; 3], r: f64) -> SceneObject {
    SceneObject {
        centre: [c[0] as f32, c[1] as f32, c[2] as f32, r as f32],
        colour: [0.8, 0.8, 0.8, r as f32],
        kind: KIND_SPHERE,
        ..Default::default()
    }
}

fn cube(c: [f64; 3], half: f64) -> SceneObject {
    SceneObject {
        centre: [c[0] as f32, c[1] as f32, c[2] as f32, half as f32],
        colour: [0.8, 0.8, 0.8, (half * 3f64.sqrt()) as f32],
        kind: KIND_CUBE,
        ..Default::default()
    }
}

fn light(p: [f64; 3], weight: f64, disc: f64) -> SceneLight {
    SceneLight {
        position: [p[0] as f32, p[1] as f32, p[2] as f32, weight as f32],
        colour: [1.0, 1.0, 1.0, disc as f32],
        box_index: 0,
        rays: extra_rays(weight),
        pad: [0; 2],
    }
}

/// A deterministic generator (LCG) of numbers in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// `n` lights over the scene, y (down) from -1.6 to -0.4, weights from 0.46 to 1 (0, 1 and 12
/// extra rays), discs of the lights stage's 1/32 rad at about 2 m.
fn lights(n: usize, seed: u64) -> Vec<SceneLight> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| {
            let p = [
                rng.range(-1.5, 1.5),
                rng.range(-1.6, -0.4),
                rng.range(0.3, 3.0),
            ];
            let d = DVec3::from(p).length();
            light(p, rng.range(0.46, 1.0), d / 32.0)
        })
        .collect()
}

/// The factor and (num, den) of every pixel, from the GPU.
fn gpu(
    ctx: &Arc<Context>,
    cull: bool,
    f: &Frame,
    objects: &[SceneObject],
    lights: &[SceneLight],
) -> (Vec<f32>, Vec<[u32; 2]>) {
    let cfg = ShadowsConfig {
        cull,
        ..Default::default()
    };
    let mut s = Shadows::new(ctx, &cfg, objects, f.w, f.h).unwrap();
    s.set_scene_lights(lights).unwrap();
    s.write_sums(true).unwrap();
    assert_eq!(s.lights_used(), lights.len());
    let (du, dd) = upload(ctx, &f.depth);
    let (nu, nd) = upload(ctx, &f.normal);
    let factor = Buffer::<f32>::new(ctx, "factor", f.depth.len(), Memory::Device).unwrap();
    ctx.submit(None, |rec| {
        rec.copy(&du, &dd);
        rec.copy(&nu, &nd);
        s.record(rec, &dd, &nd, &f.t_wc, &f.k, &factor);
        Ok(())
    })
    .unwrap();
    (read_back(ctx, &factor), read_back(ctx, s.sums()))
}

fn reference(
    f: &Frame,
    objects: &[SceneObject],
    lights: &[SceneLight],
) -> Vec<cpu::shadows::PixelShadow> {
    let fixed = fixed_weights(lights).unwrap();
    cpu::shadows::shadows(&cpu::shadows::Frame {
        width: f.w,
        height: f.h,
        depth: &f.depth,
        normal: &f.normal,
        t_wc: &f.t_wc,
        k: &f.k,
        objects,
        lights,
        weights: &fixed.weights,
        ray_lcm: fixed.ray_lcm,
        floor: ShadowsConfig::default().floor as f64,
    })
}

/// The room corner of the GPU-reference test: a floor (y = 0.8, y down) and a back wall
/// (z = 3), seen from above, pitched down; two holes in the depth.
fn corner(w: u32, h: u32) -> Frame {
    let t_wc = pose([-28.0, 6.0, 2.0], [0.05, -0.1, 0.0]);
    planes(
        w,
        h,
        t_wc,
        &[(DVec3::new(0.0, -1.0, 0.0), -0.8), (DVec3::Z, 3.0)],
        &[[10, 40, 22, 48], [50, 5, 58, 9]],
    )
}

fn corner_objects() -> Vec<SceneObject> {
    vec![
        sphere([-0.25, 0.55, 1.7], 0.12),
        cube([0.3, 0.62, 2.0], 0.1),
    ]
}

/// The plate scene: a wall (z = 2) seen from the front, a plate 4 cm thick (a real slab in
/// the depth, [`PLATE_LO`] to [`PLATE_HI`]) in front of it, a sphere ([`PLATE_SPHERE`]) between
/// the plate and the light ([`PLATE_LIGHT`], to the right of the camera): the sphere's shadow
/// falls on the wall left of the plate, and the rays of its right half cross the plate.
fn plate(w: u32, h: u32) -> Frame {
    let mut f = planes(w, h, pose([0.0; 3], [0.0; 3]), &[(DVec3::Z, 2.0)], &[]);
    let (lo, hi) = (DVec3::from(PLATE_LO), DVec3::from(PLATE_HI));
    for y in 0..h {
        for x in 0..w {
            let (o, d) = ray(&f, x as f64, y as f64);
            if let Some(t) = box_entry(o, d, lo, hi, f64::INFINITY) {
                let i = (y * w + x) as usize;
                if (t as f32) < f.depth[i] || f.depth[i] == 0.0 {
                    // The camera sees only the plate's front face (normal -z).
                    f.depth[i] = t as f32;
                    f.normal[i] = pack_normal(glam::Vec3::NEG_Z);
                }
            }
        }
    }
    f
}

const PLATE_LO: [f64; 3] = [-0.08, -0.4, 1.66];
const PLATE_HI: [f64; 3] = [0.3, 0.4, 1.70];
const PLATE_SPHERE: ([f64; 3], f64) = ([0.3, 0.0, 1.3], 0.1);
const PLATE_LIGHT: [f64; 3] = [1.0, 0.0, 0.6];

/// Where the ray o + t d (t < t_max) enters the box [lo, hi] (slabs), if it does and leaves it
/// more than 1 mm from o (a ray from a point on its face, outwards, does not).
fn box_entry(o: DVec3, d: DVec3, lo: DVec3, hi: DVec3, t_max: f64) -> Option<f64> {
    let inv = DVec3::ONE / d;
    let (ta, tb) = ((lo - o) * inv, (hi - o) * inv);
    let (t0, t1) = (ta.min(tb).max_element(), ta.max(tb).min_element());
    (t0 <= t1 && t1 > 1e-3 && t0 < t_max).then_some(t0.max(0.0))
}

#[test]
fn gpu_matches_cpu_reference() {
    let ctx = common::context();
    // 1. The room corner (floor and back wall, two holes): real occluders are rare.
    // 2. The plate scene with lights to its right: many rays that hit the sphere cross the
    //    plate first (the march against the depth decides them).
    let mut corner_lights = lights(18, 7);
    // One light behind the back wall and one under the floor: behind the surfaces they light.
    corner_lights.push(light([0.2, -0.5, 3.6], 0.9, 0.06));
    corner_lights.push(light([-0.4, 1.1, 1.5], 0.8, 0.06));
    let mut rng = Rng(13);
    let plate_lights: Vec<SceneLight> = (0..20)
        .map(|_| {
            let p = [
                rng.range(0.6, 1.4),
                rng.range(-0.4, 0.4),
                rng.range(0.3, 1.0),
            ];
            light(p, rng.range(0.46, 1.0), DVec3::from(p).length() / 32.0)
        })
        .collect();
    let scenes = [
        (
            "corner",
            with_maps_normals(&ctx, corner(80, 60)),
            corner_objects(),
            corner_lights,
        ),
        (
            "plate",
            with_maps_normals(&ctx, plate(80, 60)),
            vec![
                sphere(PLATE_SPHERE.0, PLATE_SPHERE.1),
                cube([0.15, -0.25, 1.45], 0.05),
            ],
            plate_lights,
        ),
    ];
    for (name, f, objects, ls) in &scenes {
        let cpu = reference(f, objects, ls);
        for cull in [true, false] {
            let (factor, sums) = gpu(&ctx, cull, f, objects, ls);
            let (mut compared, mut shadowed, mut partial, mut worst) = (0, 0, 0, 0.0f64);
            let (mut march_left_out, mut occluded) = (0, 0);
            for (i, c) in cpu.iter().enumerate() {
                march_left_out += c.march_ambiguous as usize;
                if c.ambiguous {
                    continue;
                }
                compared += 1;
                occluded += c.occluded as usize;
                // Equal hit counts: the exact numerators agree (each light's hits times its
                // weight), and so do the denominators where the factor uses one (the kernel
                // forms it only where some ray is blocked).
                let got = [sums[i][0] as u64, sums[i][1] as u64];
                let want = [c.num, if c.num > 0 { c.den } else { got[1] }];
                assert_eq!(
                    got,
                    want,
                    "{name}, cull {cull}: pixel {i} ({}, {}): (num, den) GPU vs CPU",
                    i % 80,
                    i / 80
                );
                // The factor, within the weights' fixed point (1/65536) and f32.
                let e = (factor[i] as f64 - c.factor).abs();
                worst = worst.max(e);
                assert!(
                    e < 1e-4,
                    "{name}, cull {cull}: pixel {i}: {} vs {}",
                    factor[i],
                    c.factor
                );
                shadowed += (c.num > 0) as usize;
                partial += (c.factor > 0.36 && c.factor < 0.99) as usize;
            }
            println!(
                "{name}, cull {cull}: {compared} of {} pixels compared ({march_left_out} left out for a march too close to call), {shadowed} shadowed, {partial} partly, {occluded} rays that hit an object left out for a real surface before it; max |factor - cpu| {worst:e}",
                cpu.len()
            );
            // Grazing rays and marches too close to call are rare: nearly every pixel is
            // compared, and the test sees shadows.
            assert!(compared * 100 >= cpu.len() * 95, "{compared} compared");
            assert!(
                march_left_out * 100 <= cpu.len(),
                "{march_left_out} marches"
            );
            assert!(
                shadowed > 100 && partial > 20,
                "{shadowed} shadowed, {partial} partly"
            );
            if *name == "plate" {
                assert!(occluded > 500, "{occluded} rays occluded by the plate");
            }
        }
        // Missing depth: factor 1 (the holes).
        let (factor, _) = gpu(&ctx, true, f, objects, ls);
        for (i, d) in f.depth.iter().enumerate() {
            if *d == 0.0 {
                assert_eq!(factor[i], 1.0);
            }
        }
    }
    common::assert_no_validation_messages(&ctx);
}

/// A real slab between a surface and the sphere takes the sphere's shadow off the surface
/// behind it: on the plate scene's wall (plate 4 cm thick, 38 cm wide), the pixels whose ray to
/// the point light crosses the plate (4 cm inside its edges) are not shadowed; where the ray
/// passes 2 cm clear of it, the shadow is the analytic conic (+-1 px), on the wall and on the
/// plate's face alike.
#[test]
fn a_real_slab_between_takes_the_shadow_off() {
    let ctx = common::context();
    // The exact normals (the maps' are off next to the plate's edges, where a light then
    // counts as behind the surface).
    let f = plate(160, 120);
    let (c, r) = (DVec3::from(PLATE_SPHERE.0), PLATE_SPHERE.1);
    let l = DVec3::from(PLATE_LIGHT);
    let (lo, hi) = (DVec3::from(PLATE_LO), DVec3::from(PLATE_HI));
    // Through the plate: 4 cm inside its edges, where the part of the ray more than the march's
    // bias (2.1 cm at 1.66 m) behind the plate's face is longer than its 1 cm step (a ray
    // that clips a corner of the plate may find no sample over the bias behind it). Clear of
    // it: 2 cm outside.
    let (inner, outer) = (DVec3::new(0.04, 0.04, 0.0), DVec3::new(0.02, 0.02, 0.0));
    for cull in [true, false] {
        // Weight 0.5: one ray per pixel, to the light's centre.
        let ls = [light(l.to_array(), 0.5, 0.0)];
        let (factor, _) = gpu(&ctx, cull, &f, &[sphere(PLATE_SPHERE.0, r)], &ls);
        let (mut conic, mut under, mut lit_under, mut clear) = (0, 0, 0, vec![false; factor.len()]);
        let mut want = vec![false; factor.len()];
        for y in 0..f.h {
            for x in 0..f.w {
                let i = (y * f.w + x) as usize;
                let p = point(&f, x, y).unwrap();
                let in_conic = min_over_segment(p, l, c, 0.0, 1.0) < r;
                let (d, len) = ((l - p).normalize(), (l - p).length());
                let crosses = box_entry(p, d, lo + inner, hi - inner, len).is_some();
                let misses = box_entry(p, d, lo - outer, hi + outer, len).is_none();
                conic += in_conic as usize;
                if in_conic && crosses {
                    under += 1;
                    lit_under += (factor[i] == 1.0) as usize;
                }
                clear[i] = misses;
                want[i] = in_conic && !crosses;
            }
        }
        // Where the ray passes clear of the plate: the analytic conic, +-1 px at its edge.
        let got: Vec<bool> = factor.iter().map(|&v| v < 1.0).collect();
        let (mut close, mut far, mut kept) = (0, 0, 0);
        for i in 0..got.len() {
            if !clear[i] {
                continue;
            }
            kept += want[i] as usize;
            if got[i] != want[i] {
                let other: Vec<bool>;
                let mask = if want[i] {
                    other = want.iter().map(|b| !b).collect();
                    &other
                } else {
                    &want
                };
                if near(&f, mask, i) {
                    close += 1;
                } else {
                    far += 1;
                }
            }
        }
        println!(
            "cull {cull}: {conic} px in the analytic conic, {under} of them with the ray through the plate ({lit_under} unshadowed); {kept} with the ray clear of it, {close} differ on the conic's edge, {far} off it"
        );
        assert!(under > 100 && kept > 100, "{under} under, {kept} clear");
        assert_eq!(lit_under, under, "shadowed through the plate");
        assert_eq!(far, 0, "pixels clear of the plate off the analytic conic");
    }
    common::assert_no_validation_messages(&ctx);
}

/// The plane of the physics tests: a table top (y = 0.8, y down) seen from 0.8 m above,
/// pitched 40 degrees down.
fn table(w: u32, h: u32) -> Frame {
    let t_wc = pose([-40.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
    planes(w, h, t_wc, &[(DVec3::new(0.0, -1.0, 0.0), -0.8)], &[])
}

const C: [f64; 3] = [0.05, 0.62, 1.05];
const R: f64 = 0.08;

/// The world point of pixel (x, y) of `f` (exact).
fn point(f: &Frame, x: u32, y: u32) -> Option<DVec3> {
    let z = f.depth[(y * f.w + x) as usize] as f64;
    (z > 0.0).then(|| {
        let (o, d) = ray(f, x as f64, y as f64);
        o + d * z
    })
}

/// min over s in [0, 1] of |c - (p + s (l - p))| + sign s rho: convex in s (golden section).
fn min_over_segment(p: DVec3, l: DVec3, c: DVec3, rho: f64, sign: f64) -> f64 {
    let g = |s: f64| (c - (p + s * (l - p))).length() + sign * s * rho;
    let (mut a, mut b) = (0.0f64, 1.0f64);
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..100 {
        let (x1, x2) = (b - phi * (b - a), a + phi * (b - a));
        if g(x1) < g(x2) {
            b = x2;
        } else {
            a = x1;
        }
    }
    g(0.5 * (a + b)).min(g(0.0)).min(g(1.0))
}

/// Whether some pixel within 1 px of pixel `i` (its 3x3 neighbourhood) is set in `mask`.
fn near(f: &Frame, mask: &[bool], i: usize) -> bool {
    let (w, h) = (f.w as i64, f.h as i64);
    let (x, y) = (i as i64 % w, i as i64 / w);
    (-1..=1).any(|dy| {
        (-1..=1).any(|dx| {
            let (xx, yy) = (x + dx, y + dy);
            xx >= 0 && yy >= 0 && xx < w && yy < h && mask[(yy * w + xx) as usize]
        })
    })
}

/// The pixels where `got` differs from `want`: (within 1 px of where `want` changes, farther).
fn within_one_px(f: &Frame, got: &[bool], want: &[bool]) -> (usize, usize) {
    let not: Vec<bool> = want.iter().map(|b| !b).collect();
    let (mut close, mut far) = (0, 0);
    for i in 0..got.len() {
        if got[i] != want[i] {
            if near(f, if want[i] { &not } else { want }, i) {
                close += 1;
            } else {
                far += 1;
            }
        }
    }
    (close, far)
}

/// The pixel where the world point `x` is seen.
fn project(f: &Frame, x: DVec3) -> (i64, i64) {
    let pc = f.t_wc.inverse().transform_point3(x);
    (
        (f.k.fx * pc.x / pc.z + f.k.cx).round() as i64,
        (f.k.fy * pc.y / pc.z + f.k.cy).round() as i64,
    )
}

#[test]
fn point_light_shadow_is_the_analytic_conic() {
    let ctx = common::context();
    let f = table(160, 120);
    let floor = ShadowsConfig::default().floor;
    let (c, l) = (DVec3::from(C), DVec3::new(-0.3, -0.6, 1.6));
    // Weight 0.5: no extra rays, a point light (its disc only widens the culling).
    for (cull, disc) in [(true, 0.0), (true, 0.06), (false, 0.06)] {
        let ls = [light(l.to_array(), 0.5, disc)];
        let (factor, _) = gpu(&ctx, cull, &f, &[sphere(C, R)], &ls);
        // In the shadow: the segment to the light passes within R of the centre (the cone
        // from the light tangent to the sphere, cut by the plane: a conic).
        let want: Vec<bool> = (0..f.h)
            .flat_map(|y| (0..f.w).map(move |x| (x, y)))
            .map(|(x, y)| {
                let p = point(&f, x, y).unwrap();
                min_over_segment(p, l, c, 0.0, 1.0) < R
            })
            .collect();
        let got: Vec<bool> = factor.iter().map(|&v| v < 1.0).collect();
        let (near, far) = within_one_px(&f, &got, &want);
        let inside = want.iter().filter(|&&b| b).count();
        println!("cull {cull}, disc {disc}: {inside} px in the analytic shadow, {near} differ on its edge, {far} off it");
        assert!(inside > 150, "{inside}");
        assert_eq!(far, 0, "pixels off the analytic conic by more than 1 px");
        // One light fully blocked: exactly the floor; elsewhere exactly 1.
        for &v in &factor {
            assert!(v == 1.0 || (v - floor).abs() < 1e-6, "{v}");
        }
        // Darkest on the line from the light through the centre, where it meets the plane.
        let t = (0.8 - l.y) / (c.y - l.y);
        let (u, v) = project(&f, l + t * (c - l));
        let min = factor.iter().cloned().fold(1.0f32, f32::min);
        assert!((min - floor).abs() < 1e-6);
        assert_eq!(factor[(v * f.w as i64 + u) as usize], min, "at ({u}, {v})");
    }
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn penumbra_only_with_extra_rays_and_inside_the_analytic_one() {
    let ctx = common::context();
    let f = table(160, 120);
    let floor = ShadowsConfig::default().floor;
    let (c, l) = (DVec3::from(C), DVec3::new(-0.3, -0.6, 1.6));
    let rho = 0.15;
    let objects = [sphere(C, R)];
    // A point light (weight 0.5, no extra rays) with the same disc: no value between.
    let (factor, _) = gpu(&ctx, true, &f, &objects, &[light(l.to_array(), 0.5, rho)]);
    assert!(factor.iter().all(|&v| v == 1.0 || (v - floor).abs() < 1e-6));
    // Weight 0.8: 12 extra rays on the disc's circle.
    let (factor, _) = gpu(&ctx, true, &f, &objects, &[light(l.to_array(), 0.8, rho)]);
    let (brute, _) = gpu(&ctx, false, &f, &objects, &[light(l.to_array(), 0.8, rho)]);
    assert_eq!(
        factor.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        brute.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    let pts: Vec<DVec3> = (0..f.h)
        .flat_map(|y| (0..f.w).map(move |x| (x, y)))
        .map(|(x, y)| point(&f, x, y).unwrap())
        .collect();
    // The penumbra of a ball light of radius rho holds the disc's: some ray from p to the ball
    // passes within R of the centre only if the sphere comes within s rho of the segment to the
    // light's centre at some s; every ray is blocked (umbra) if it comes within R - s rho.
    let outer: Vec<bool> = pts
        .iter()
        .map(|&p| min_over_segment(p, l, c, rho, -1.0) < R)
        .collect();
    let umbra: Vec<bool> = pts
        .iter()
        .map(|&p| min_over_segment(p, l, c, rho, 1.0) < R)
        .collect();
    let dark: Vec<bool> = factor.iter().map(|&v| v < 1.0).collect();
    let full: Vec<bool> = factor.iter().map(|&v| (v - floor).abs() < 1e-6).collect();
    let between = factor
        .iter()
        .filter(|&&v| v < 1.0 && (v - floor).abs() >= 1e-6)
        .count();
    // Darkened only inside the outer bound, and fully dark wherever the umbra bound says so,
    // +-1 px.
    let lit: Vec<bool> = umbra.iter().map(|u| !u).collect();
    let strays = (0..dark.len())
        .filter(|&i| dark[i] && !outer[i] && !near(&f, &outer, i))
        .count();
    let lit_in_umbra = (0..dark.len())
        .filter(|&i| umbra[i] && !full[i] && !near(&f, &lit, i))
        .count();
    let (n_outer, n_umbra) = (
        outer.iter().filter(|&&b| b).count(),
        umbra.iter().filter(|&&b| b).count(),
    );
    println!(
        "{n_outer} px in the outer bound, {n_umbra} in the umbra bound; {} darkened, {between} between floor and 1; {strays} darkened more than 1 px outside, {lit_in_umbra} not fully dark more than 1 px inside the umbra",
        dark.iter().filter(|&&b| b).count()
    );
    assert!(n_umbra > 50 && n_outer > n_umbra + 200);
    assert!(between > 100, "a penumbra: {between}");
    assert_eq!(strays, 0);
    assert_eq!(lit_in_umbra, 0);
    // Darkest on the line from the light through the centre.
    let t = (0.8 - l.y) / (c.y - l.y);
    let (u, v) = project(&f, l + t * (c - l));
    assert!(full[(v * f.w as i64 + u) as usize]);
    common::assert_no_validation_messages(&ctx);
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn culling_changes_no_bit() {
    let ctx = common::context();
    // 1. The reference test's corner, 20 lights, a sphere and a cube.
    // 2. 300 lights, four objects (two of them touching the floor), 160 x 120 with holes.
    // 3. 100 x 75: workgroups and tiles that overhang the image (invocations outside it).
    // 4. The ray-cast corner of the other kernel tests (a sphere and a box in the depth:
    //    steps, so tiles of large radius), with the maps stage's normals, 250 lights.
    let many_objects = vec![
        sphere([-0.25, 0.55, 1.7], 0.12),
        cube([0.3, 0.62, 2.0], 0.1),
        sphere([0.6, 0.75, 2.4], 0.08),
        cube([-0.7, 0.7, 2.6], 0.12),
    ];
    let rc = common::scene::render(
        Scene::Corner,
        &pose([-10.0, 5.0, 0.0], [0.1, -0.2, 0.0]),
        120,
        90,
        &intrinsics(120, 90),
        0,
    );
    let ray_cast = Frame {
        w: 120,
        h: 90,
        k: rc.intrinsics,
        t_wc: rc.ground_truth.unwrap(),
        depth: rc.depth,
        normal: Vec::new(),
    };
    let scenes = [
        (
            with_maps_normals(&ctx, corner(80, 60)),
            corner_objects(),
            lights(20, 7),
        ),
        (
            with_maps_normals(&ctx, {
                let mut f = corner(160, 120);
                f.depth[5000..5400].fill(0.0);
                f
            }),
            many_objects,
            lights(300, 11),
        ),
        (
            with_maps_normals(&ctx, corner(100, 75)),
            corner_objects(),
            lights(40, 3),
        ),
        (
            with_maps_normals(&ctx, ray_cast),
            vec![sphere([0.0, 0.6, 1.6], 0.1), cube([-0.5, 0.2, 2.0], 0.08)],
            lights(250, 5),
        ),
    ];
    for (s, (f, objects, ls)) in scenes.iter().enumerate() {
        let (culled, culled_sums) = gpu(&ctx, true, f, objects, ls);
        let (brute, brute_sums) = gpu(&ctx, false, f, objects, ls);
        let (again, again_sums) = gpu(&ctx, true, f, objects, ls);
        let shadowed = culled.iter().filter(|&&v| v < 1.0).count();
        println!("scene {s}: {shadowed} of {} pixels shadowed", culled.len());
        assert!(shadowed > 50, "scene {s}: {shadowed}");
        assert_eq!(
            bits(&culled),
            bits(&brute),
            "scene {s}: culled vs brute force"
        );
        let num = |v: &[[u32; 2]]| v.iter().map(|s| s[0]).collect::<Vec<_>>();
        assert!(
            num(&culled_sums) == num(&brute_sums),
            "scene {s}: numerators"
        );
        assert_eq!(bits(&culled), bits(&again), "scene {s}: two runs");
        assert!(culled_sums == again_sums, "scene {s}: two runs' sums");
    }
    common::assert_no_validation_messages(&ctx);
}

#[test]
fn nothing_to_shadow_leaves_factor_one() {
    let ctx = common::context();
    let f = with_maps_normals(&ctx, corner(80, 60));
    let objects = corner_objects();
    // No lights; no objects; only lights behind every surface (under the floor and behind the
    // back wall); every depth missing.
    let behind = [
        light([0.0, 1.5, 3.5], 0.9, 0.06),
        light([0.3, 1.2, 3.4], 0.6, 0.06),
    ];
    let mut empty = corner(80, 60);
    empty.depth.fill(0.0);
    let cases: [(&Frame, &[SceneObject], &[SceneLight]); 4] = [
        (&f, &objects, &[]),
        (&f, &[], &behind),
        (&f, &objects, &behind),
        (&empty, &objects, &lights(20, 7)),
    ];
    for (n, (frame, objects, ls)) in cases.into_iter().enumerate() {
        for cull in [true, false] {
            let (factor, _) = gpu(&ctx, cull, frame, objects, ls);
            assert!(factor.iter().all(|&v| v == 1.0), "case {n}, cull {cull}");
        }
    }
    common::assert_no_validation_messages(&ctx);
}
