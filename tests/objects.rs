//! The objects stage: the GPU against the f64 CPU reference on small frames, and the physics
//! of its materials from the geometry alone (never from the code's own output): a mirror shows
//! a light where the law of reflection puts it, the parallax lookup finds a plane's points,
//! glass of ior 1 looks straight through, V_n blocks a light behind a nearer stored distance,
//! and the real depth cuts a sphere sunk in a plane.
//!
//! The boxes are built on the CPU from known geometry ([`build_box`]) and uploaded.

mod common;

use arlight::abi::envbox::face_direction;
use arlight::abi::objects::SUBSAMPLES;
use arlight::camera::Intrinsics;
use arlight::config::{EnvboxConfig, Material, ObjectKind, ObjectsConfig, VirtualObject};
use arlight::cpu::objects as cpu;
use arlight::error::Error;
use arlight::gpu::{Buffer, Context};
use arlight::stages::envbox::Envbox;
use arlight::stages::lights::{scene_light, Light, ObjectLights};
use arlight::stages::objects::{out_of_memory, scene_object, ObjectLayer, Objects};
use glam::{DMat4, DVec3, DVec4};
use std::sync::Arc;

/// One object's box contents.
struct BoxData {
    texels: Vec<[f32; 4]>,
    counts: Vec<u32>,
    /// Mean observed colour (L_a).
    ambient: [f64; 3],
}

/// A box of `n` x `n` faces around `centre`: each texel holds what `world(origin, dir)` (a
/// colour and a hit distance, or None: never observed) gives along its centre's direction.
fn build_box(
    centre: DVec3,
    n: u32,
    world: &dyn Fn(DVec3, DVec3) -> Option<([f64; 3], f64)>,
) -> BoxData {
    let mut texels = Vec::with_capacity(6 * (n * n) as usize);
    let mut counts = Vec::with_capacity(texels.capacity());
    let (mut sum, mut seen) = ([0.0f64; 3], 0usize);
    for face in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let uv = [(i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64];
                let dir = face_direction(face, uv);
                match world(centre, dir) {
                    Some((c, d)) => {
                        texels.push([c[0] as f32, c[1] as f32, c[2] as f32, d as f32]);
                        counts.push(1);
                        for k in 0..3 {
                            sum[k] += c[k] as f32 as f64;
                        }
                        seen += 1;
                    }
                    None => {
                        texels.push([0.0; 4]);
                        counts.push(0);
                    }
                }
            }
        }
    }
    BoxData {
        texels,
        counts,
        ambient: sum.map(|s| s / seen.max(1) as f64),
    }
}

/// Where the ray `o + t d` (from inside) leaves the room `[lo, hi]`: t.
fn room_exit(lo: DVec3, hi: DVec3, o: DVec3, d: DVec3) -> f64 {
    let mut t = f64::MAX;
    for a in 0..3 {
        if d[a] > 0.0 {
            t = t.min((hi[a] - o[a]) / d[a]);
        } else if d[a] < 0.0 {
            t = t.min((lo[a] - o[a]) / d[a]);
        }
    }
    t
}

/// A colour that encodes the world point it is seen at (linear in x, y, z, within 0.1..0.9
/// inside +-4 m): decode with [`decode`].
fn encode(p: DVec3) -> [f64; 3] {
    [0.5 + 0.1 * p.x, 0.5 + 0.1 * p.y, 0.5 + 0.1 * p.z]
}

fn decode(c: [f64; 3]) -> DVec3 {
    DVec3::new((c[0] - 0.5) / 0.1, (c[1] - 0.5) / 0.1, (c[2] - 0.5) / 0.1)
}

fn object(kind: ObjectKind, centre: [f64; 3], radius: f64, material: Material) -> VirtualObject {
    VirtualObject {
        kind,
        centre,
        radius,
        material,
        colour: None,
    }
}

/// A light of box `centre` at `position` (its distance from the centre as the lights stage
/// keeps it).
fn light(centre: DVec3, position: DVec3, colour: [f64; 3], weight: f64) -> Light {
    Light {
        id: 0,
        object: "object".into(),
        position: position.to_array(),
        colour,
        weight,
        face: "+x",
        cell: [0, 0],
        first_seen: 0,
        last_seen: 0,
        distance: (position - centre).length(),
    }
}

/// Everything one render needs.
struct Case {
    cfg: ObjectsConfig,
    objects: Vec<VirtualObject>,
    boxes: Vec<BoxData>,
    lights: Vec<Vec<Light>>,
    face_size: u32,
    t_wc: DMat4,
    k: Intrinsics,
    width: u32,
    height: u32,
    /// Camera z of the real surface per pixel, 0 = missing.
    real: Vec<f32>,
}

fn intrinsics(width: u32, height: u32, f: f64) -> Intrinsics {
    Intrinsics {
        fx: f,
        fy: f,
        cx: (width as f64 - 1.0) / 2.0,
        cy: (height as f64 - 1.0) / 2.0,
    }
}

/// The layer on the GPU: premultiplied colour + coverage, and depth, per pixel.
fn gpu_render(ctx: &Arc<Context>, case: &Case) -> (Vec<[f32; 4]>, Vec<f32>) {
    let (w, h) = (case.width, case.height);
    let envbox = Envbox::new(
        ctx,
        &EnvboxConfig {
            face_size: case.face_size,
            ..Default::default()
        },
        &case.objects,
        (w * h) as usize,
    )
    .unwrap();
    let uploads: Vec<(Buffer<[f32; 4]>, Buffer<u32>)> = case
        .boxes
        .iter()
        .map(|b| {
            (
                Buffer::from_slice(ctx, "test.texels", &b.texels).unwrap(),
                Buffer::from_slice(ctx, "test.counts", &b.counts).unwrap(),
            )
        })
        .collect();
    let real = Buffer::from_slice(ctx, "test.real", &case.real).unwrap();
    let real_dev = Buffer::<f32>::new(
        ctx,
        "test.real.device",
        case.real.len(),
        arlight::gpu::Memory::Device,
    )
    .unwrap()
    .with_texels()
    .unwrap();
    let mut objects = Objects::new(ctx, &case.cfg, &case.objects, case.face_size, w, h).unwrap();
    let lights: Vec<ObjectLights> = case
        .lights
        .iter()
        .map(|l| ObjectLights {
            lights: l.clone(),
            coverage: Default::default(),
        })
        .collect();
    let ambient: Vec<Option<[f64; 3]>> = case.boxes.iter().map(|b| Some(b.ambient)).collect();
    objects.update(&lights, &ambient, || [0.5; 3]).unwrap();
    let layer = ObjectLayer::new(ctx, "test.layer", w, h).unwrap();
    ctx.submit(None, |rec| {
        for (b, (t, c)) in envbox.boxes.iter().zip(&uploads) {
            rec.copy(t, &b.texels);
            rec.copy(c, &b.counts);
        }
        rec.copy(&real, &real_dev);
        objects.record(rec, &case.t_wc, &case.k, (w, h), &real_dev, &envbox, &layer)
    })
    .unwrap();
    let colour = common::read_back(ctx, &layer.colour);
    let depth = common::read_back(ctx, &layer.depth);
    common::assert_no_validation_messages(ctx);
    for (c, d) in colour.iter().zip(&depth) {
        assert!(
            c.iter().all(|v| v.is_finite()) && d.is_finite(),
            "a NaN or infinity in the layer"
        );
    }
    (colour, depth)
}

/// Runs `f` with the CPU reference's scene and view of `case`.
fn with_cpu<R>(case: &Case, f: impl FnOnce(&cpu::Scene, &cpu::View) -> R) -> R {
    let records: Vec<_> = case
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| scene_object(o, i, case.cfg.colour))
        .collect();
    let boxes: Vec<cpu::BoxView> = case
        .boxes
        .iter()
        .zip(&case.objects)
        .map(|(b, o)| cpu::BoxView {
            centre: DVec3::from(o.centre),
            face_size: case.face_size,
            texels: &b.texels,
            counts: &b.counts,
            ambient: DVec3::from(b.ambient.map(|v| v as f32 as f64)),
        })
        .collect();
    let lights = records
        .iter()
        .zip(&case.lights)
        .zip(&boxes)
        .enumerate()
        .map(|(k, ((r, l), b))| {
            let sl: Vec<_> = l.iter().map(|l| scene_light(l, k, 0.0)).collect();
            cpu::shade_lights(r, &sl, b, case.cfg.visibility_tolerance as f64)
        })
        .collect();
    let scene = cpu::Scene {
        objects: &records,
        boxes,
        lights,
        cfg: &case.cfg,
    };
    let view = cpu::View {
        t_wc: case.t_wc,
        k: case.k,
        width: case.width,
        height: case.height,
        real_depth: &case.real,
    };
    f(&scene, &view)
}

const ROOM_LO: DVec3 = DVec3::new(-2.5, -1.8, -1.0);
const ROOM_HI: DVec3 = DVec3::new(2.5, 1.2, 5.0);

/// The test room seen from a box centre: its walls, coordinate-coloured, and never observed
/// where the direction points steeply up (a ceiling cap: L_a there).
fn room(o: DVec3, d: DVec3) -> Option<([f64; 3], f64)> {
    if d.y < -0.8 {
        return None;
    }
    let t = room_exit(ROOM_LO, ROOM_HI, o, d);
    Some((encode(o + t * d), t))
}

/// An 80 x 60 frame of three overlapping objects in the room, 40² faces, 20 lights per box
/// (a quarter of them behind a nearer stored distance), a real floor that cuts two of them
/// and a patch of missing depth.
fn small_case(kinds: [ObjectKind; 3]) -> Case {
    let (w, h) = (80, 60);
    let k = intrinsics(w, h, 70.0);
    let objects = vec![
        object(kinds[0], [-0.35, 0.0, 1.6], 0.3, Material::Phong),
        object(kinds[1], [0.25, 0.05, 1.9], 0.22, Material::Mirror),
        object(kinds[2], [0.1, -0.3, 1.3], 0.15, Material::Glass),
    ];
    let n = 40;
    let boxes: Vec<BoxData> = objects
        .iter()
        .map(|o| build_box(DVec3::from(o.centre), n, &room))
        .collect();
    let mut rng = common::Lcg(7);
    let lights = objects
        .iter()
        .map(|o| {
            let c = DVec3::from(o.centre);
            (0..20)
                .map(|i| {
                    let d = DVec3::new(
                        rng.unit() * 2.0 - 1.0,
                        -rng.unit() * 0.8,
                        rng.unit() * 2.0 - 1.0,
                    )
                    .normalize();
                    let t = room_exit(ROOM_LO, ROOM_HI, c, d);
                    // Every fourth light lies 0.5 m beyond the wall: V_n = 0.
                    let t = if i % 4 == 3 { t + 0.5 } else { t };
                    let colour = [
                        0.5 + 0.5 * rng.unit(),
                        0.5 + 0.5 * rng.unit(),
                        0.5 + 0.5 * rng.unit(),
                    ];
                    light(c, c + t * d, colour, 0.3 + 0.7 * rng.unit())
                })
                .collect()
        })
        .collect();
    // The real surface: a floor at y = 0.2 (camera frame = world), the far wall beyond; a
    // patch of missing depth.
    let mut real = vec![0.0f32; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let d = DVec3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0);
            let mut z = ROOM_HI.z;
            if d.y > 0.0 {
                z = z.min(0.2 / d.y);
            }
            let missing = (30..40).contains(&x) && (40..50).contains(&y);
            real[(y * w + x) as usize] = if missing { 0.0 } else { z as f32 };
        }
    }
    Case {
        cfg: ObjectsConfig::default(),
        objects,
        boxes,
        lights,
        face_size: n,
        t_wc: DMat4::IDENTITY,
        k,
        width: w,
        height: h,
        real,
    }
}

/// Whether the reference's pixel (x, y) is away from every edge: each of its 5 sample
/// positions sees the same object (or none) within 1e-4 px, its hit is not within 1e-5 m of
/// the real surface, and its shading changes by at most 5e-5 within 1e-4 px (no texel seam or
/// face edge under it).
fn away_from_edges(scene: &cpu::Scene, view: &cpu::View, x: u32, y: u32) -> bool {
    let eps = 1e-4;
    let no_depth = vec![0.0f32; view.real_depth.len()];
    let bare = cpu::View {
        t_wc: view.t_wc,
        k: view.k,
        width: view.width,
        height: view.height,
        real_depth: &no_depth,
    };
    let mut positions = vec![[x as f64, y as f64]];
    positions.extend(
        SUBSAMPLES
            .iter()
            .map(|o| [x as f64 + o[0], y as f64 + o[1]]),
    );
    for p in positions {
        let s = cpu::classify(scene, view, p);
        let raw = cpu::classify(scene, &bare, p);
        if raw.id.is_some() {
            let real = cpu::real_depth_at(view, p);
            if real > 0.0 && (raw.z - real).abs() < 1e-5 {
                return false;
            }
        }
        let c = s.id.map(|_| cpu::shade_sample(scene, view, &s));
        for e in [[eps, 0.0], [-eps, 0.0], [0.0, eps], [0.0, -eps]] {
            let s2 = cpu::classify(scene, view, [p[0] + e[0], p[1] + e[1]]);
            if s2.id != s.id {
                return false;
            }
            if let Some(c) = c {
                let c2 = cpu::shade_sample(scene, view, &s2);
                if (c2 - c).abs().max_element() > 5e-5 {
                    return false;
                }
            }
        }
    }
    true
}

fn compare_with_reference(kinds: [ObjectKind; 3]) {
    let ctx = common::context();
    let case = small_case(kinds);
    let (colour, depth) = gpu_render(&ctx, &case);
    let (covered, compared, worst, worst_depth) = with_cpu(&case, |scene, view| {
        let (ref_colour, ref_depth) = cpu::render(scene, view);
        let (mut covered, mut compared, mut worst, mut worst_depth) = (0, 0, 0.0f64, 0.0f64);
        for y in 0..case.height {
            for x in 0..case.width {
                let i = (y * case.width + x) as usize;
                let r: DVec4 = ref_colour[i];
                if r.w > 0.0 || colour[i][3] > 0.0 {
                    covered += 1;
                }
                if !away_from_edges(scene, view, x, y) {
                    continue;
                }
                compared += 1;
                let g = DVec4::from(colour[i].map(f64::from));
                let diff = (g - r).abs().max_element();
                assert!(
                    diff <= 1e-4,
                    "{kinds:?} pixel ({x}, {y}): GPU {g:?}, reference {r:?}"
                );
                worst = worst.max(diff);
                let dd = (depth[i] as f64 - ref_depth[i]).abs();
                assert!(
                    dd <= 1e-4,
                    "pixel ({x}, {y}): depth {} vs {}",
                    depth[i],
                    ref_depth[i]
                );
                worst_depth = worst_depth.max(dd);
            }
        }
        (covered, compared, worst, worst_depth)
    });
    let total = (case.width * case.height) as usize;
    println!(
        "{kinds:?}: {covered} covered pixels, {compared} of {total} compared; worst colour {worst:e}, depth {worst_depth:e} m"
    );
    assert!(
        covered > 600,
        "the objects cover a good part of the frame: {covered}"
    );
    assert!(
        compared as f64 > 0.85 * total as f64,
        "most pixels are away from edges: {compared} of {total}"
    );
}

#[test]
fn gpu_matches_cpu_reference_spheres_phong_glass_cube_mirror() {
    compare_with_reference([ObjectKind::Sphere, ObjectKind::Cube, ObjectKind::Sphere]);
}

#[test]
fn gpu_matches_cpu_reference_cubes_phong_glass_sphere_mirror() {
    compare_with_reference([ObjectKind::Cube, ObjectKind::Sphere, ObjectKind::Cube]);
}

#[test]
fn gpu_matches_cpu_reference_without_parallax() {
    let ctx = common::context();
    let mut case = small_case([ObjectKind::Sphere, ObjectKind::Sphere, ObjectKind::Cube]);
    case.cfg.parallax = false;
    case.cfg.ior = 1.33;
    let (colour, _) = gpu_render(&ctx, &case);
    let compared = with_cpu(&case, |scene, view| {
        let (ref_colour, _) = cpu::render(scene, view);
        let mut compared = 0;
        for y in 0..case.height {
            for x in 0..case.width {
                if !away_from_edges(scene, view, x, y) {
                    continue;
                }
                let i = (y * case.width + x) as usize;
                let g = DVec4::from(colour[i].map(f64::from));
                assert!(
                    (g - ref_colour[i]).abs().max_element() <= 1e-4,
                    "({x}, {y})"
                );
                compared += 1;
            }
        }
        compared
    });
    assert!(compared > 4000);
}

/// The camera ray through pixel position (u, v) of an identity-pose camera.
fn ray(k: &Intrinsics, u: f64, v: f64) -> DVec3 {
    DVec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0).normalize()
}

fn sphere_hit(c: DVec3, r: f64, d: DVec3) -> Option<(DVec3, DVec3)> {
    let b = c.dot(d);
    let disc = b * b - (c.dot(c) - r * r);
    (disc >= 0.0).then(|| {
        let t = b - disc.sqrt();
        let p = t * d;
        (p, (p - c) / r)
    })
}

fn reflect(d: DVec3, n: DVec3) -> DVec3 {
    d - 2.0 * d.dot(n) * n
}

#[test]
fn mirror_shows_a_light_where_the_law_of_reflection_puts_it() {
    let ctx = common::context();
    let (w, h) = (240, 180);
    let k = intrinsics(w, h, 240.0);
    let c = DVec3::new(0.0, 0.0, 2.0);
    let radius = 0.4;
    let lo = DVec3::new(-2.5, -2.0, -1.5);
    let hi = DVec3::new(2.5, 2.0, 6.0);
    // A bright disc on the wall behind the camera, the rest dark.
    let spot = DVec3::new(0.9, -0.7, -1.5);
    let world = move |o: DVec3, d: DVec3| {
        let t = room_exit(lo, hi, o, d);
        let p = o + t * d;
        let c = if (p - spot).length() < 0.25 {
            1.0
        } else {
            0.05
        };
        Some(([c; 3], t))
    };
    let case = Case {
        cfg: ObjectsConfig::default(),
        objects: vec![object(
            ObjectKind::Sphere,
            c.to_array(),
            radius,
            Material::Mirror,
        )],
        boxes: vec![build_box(c, 128, &world)],
        lights: vec![Vec::new()],
        face_size: 128,
        t_wc: DMat4::IDENTITY,
        k,
        width: w,
        height: h,
        real: vec![0.0; (w * h) as usize],
    };
    let (colour, _) = gpu_render(&ctx, &case);
    let (mut sum, mut at) = (0.0, [0.0, 0.0]);
    for y in 0..h {
        for x in 0..w {
            let r = colour[(y * w + x) as usize][0] as f64 - 0.05;
            if r > 0.1 {
                sum += r;
                at[0] += r * x as f64;
                at[1] += r * y as f64;
            }
        }
    }
    assert!(sum > 0.0, "the mirror shows the bright disc");
    let seen = [at[0] / sum, at[1] / sum];
    // The geometry: the image point whose reflected ray passes nearest the disc's centre,
    // searched on a 0.02 px grid.
    let miss = |u: f64, v: f64| {
        let d = ray(&k, u, v);
        sphere_hit(c, radius, d).map_or(f64::MAX, |(p, n)| {
            let r = reflect(d, n);
            let to = (spot - p).normalize();
            r.angle_between(to)
        })
    };
    let mut best = (f64::MAX, [0.0, 0.0]);
    for y in 0..h {
        for x in 0..w {
            let m = miss(x as f64, y as f64);
            if m < best.0 {
                best = (m, [x as f64, y as f64]);
            }
        }
    }
    let coarse = best.1;
    for j in -50..=50 {
        for i in -50..=50 {
            let (u, v) = (coarse[0] + i as f64 * 0.02, coarse[1] + j as f64 * 0.02);
            let m = miss(u, v);
            if m < best.0 {
                best = (m, [u, v]);
            }
        }
    }
    let err = ((seen[0] - best.1[0]).powi(2) + (seen[1] - best.1[1]).powi(2)).sqrt();
    println!(
        "the disc shows at {seen:?}, the law of reflection puts it at {:?}: {err:.3} px",
        best.1
    );
    assert!(
        err <= 1.0,
        "{err} px from where the law of reflection puts it"
    );
}

/// Texels between the directions (from the box centre) of `a` and `b`: the angle over one
/// texel's angle at its face's centre (2 / n rad), a bound of the texel distance.
fn texels_apart(c: DVec3, a: DVec3, b: DVec3, n: u32) -> f64 {
    let (da, db) = ((a - c).normalize(), (b - c).normalize());
    let (fa, ua) = arlight::abi::envbox::cube_face_f64(da);
    let (fb, ub) = arlight::abi::envbox::cube_face_f64(db);
    if fa == fb {
        ((ua[0] - ub[0]).powi(2) + (ua[1] - ub[1]).powi(2)).sqrt() * n as f64
    } else {
        da.angle_between(db) / (2.0 / n as f64)
    }
}

#[test]
fn parallax_finds_the_plane_points_a_mirror_reflects() {
    // A mirror sphere 0.15 m above a plane whose colour encodes the point: with parallax, each
    // pixel shows the point where its reflected ray meets the plane, within one texel; looked
    // up by direction alone (the paper), it is off by more.
    let ctx = common::context();
    let (w, h) = (160, 120);
    let k = intrinsics(w, h, 160.0);
    let c = DVec3::new(0.0, 0.0, 2.0);
    let radius = 0.4;
    let floor = 0.55;
    let n = 64;
    let world = move |o: DVec3, d: DVec3| {
        let mut t = room_exit(ROOM_LO - 1.0, ROOM_HI + 1.0, o, d);
        if d.y > 0.0 {
            t = t.min((floor - o.y) / d.y);
        }
        Some((encode(o + t * d), t))
    };
    let mut case = Case {
        cfg: ObjectsConfig::default(),
        objects: vec![object(
            ObjectKind::Sphere,
            c.to_array(),
            radius,
            Material::Mirror,
        )],
        boxes: vec![build_box(c, n, &world)],
        lights: vec![Vec::new()],
        face_size: n,
        t_wc: DMat4::IDENTITY,
        k,
        width: w,
        height: h,
        real: vec![0.0; (w * h) as usize],
    };
    let mut errors = Vec::new();
    for parallax in [true, false] {
        case.cfg.parallax = parallax;
        let (colour, _) = gpu_render(&ctx, &case);
        let mut errs = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let px = colour[(y * w + x) as usize];
                if px[3] < 1.0 {
                    continue;
                }
                let d = ray(&k, x as f64, y as f64);
                let Some((p, nrm)) = sphere_hit(c, radius, d) else {
                    continue;
                };
                let r = reflect(d, nrm);
                // Only rays that meet the plane within 45 degrees of its normal, within 2 m.
                if r.y < 0.7 {
                    continue;
                }
                let x_true = p + (floor - p.y) / r.y * r;
                if (x_true - c).length() > 2.0 {
                    continue;
                }
                let seen = decode([px[0] as f64, px[1] as f64, px[2] as f64]);
                errs.push(texels_apart(c, seen, x_true, n));
            }
        }
        assert!(
            errs.len() > 200,
            "enough pixels see the plane: {}",
            errs.len()
        );
        let worst = errs.iter().cloned().fold(0.0, f64::max);
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        println!(
            "parallax {parallax}: {} pixels, mean {mean:.3}, worst {worst:.3} texels",
            errs.len()
        );
        errors.push((mean, worst));
    }
    assert!(
        errors[0].1 <= 1.0,
        "with parallax within one texel: {:?}",
        errors[0]
    );
    assert!(
        errors[1].0 > 2.0,
        "by direction alone the plane's points are off by more: {:?}",
        errors[1]
    );
}

#[test]
fn glass_of_ior_1_looks_straight_through() {
    // F = 0 and no bending: every pixel of the sphere shows the room point on its camera ray,
    // within one texel, rim included.
    let ctx = common::context();
    let (w, h) = (120, 90);
    let k = intrinsics(w, h, 120.0);
    let c = DVec3::new(0.1, -0.05, 1.8);
    let n = 64;
    let world = |o: DVec3, d: DVec3| {
        let t = room_exit(ROOM_LO, ROOM_HI, o, d);
        Some((encode(o + t * d), t))
    };
    let cfg = ObjectsConfig {
        ior: 1.0,
        ..Default::default()
    };
    let case = Case {
        cfg,
        objects: vec![object(
            ObjectKind::Sphere,
            c.to_array(),
            0.35,
            Material::Glass,
        )],
        boxes: vec![build_box(c, n, &world)],
        lights: vec![Vec::new()],
        face_size: n,
        t_wc: DMat4::IDENTITY,
        k,
        width: w,
        height: h,
        real: vec![0.0; (w * h) as usize],
    };
    let (colour, _) = gpu_render(&ctx, &case);
    let (mut count, mut worst) = (0, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            let px = colour[(y * w + x) as usize];
            if px[3] < 1.0 {
                continue;
            }
            let d = ray(&k, x as f64, y as f64);
            let x_true = room_exit(ROOM_LO, ROOM_HI, DVec3::ZERO, d) * d;
            let seen = decode([px[0] as f64, px[1] as f64, px[2] as f64]);
            worst = worst.max(texels_apart(c, seen, x_true, n));
            count += 1;
        }
    }
    println!("{count} pixels, worst {worst:.3} texels from the straight-through point");
    assert!(count > 1000);
    assert!(worst <= 1.0, "{worst} texels");
}

/// A phong sphere lit by one light at `light_at` (from the box centre, 2 m): its box stores
/// `stored` m in the light's direction (3 m elsewhere). Returns the layer and the case.
fn one_light(stored: f64) -> (Vec<[f32; 4]>, Case) {
    let ctx = common::context();
    let (w, h) = (80, 60);
    let k = intrinsics(w, h, 80.0);
    let c = DVec3::new(0.0, 0.0, 2.0);
    let to_light = DVec3::new(-0.5, -0.6, -1.0).normalize();
    let light_at = c + 2.0 * to_light;
    let world = move |_: DVec3, d: DVec3| {
        let dist = if d.angle_between(to_light) < 0.2 {
            stored
        } else {
            3.0
        };
        Some(([0.2, 0.3, 0.4], dist))
    };
    let case = Case {
        cfg: ObjectsConfig::default(),
        objects: vec![object(
            ObjectKind::Sphere,
            c.to_array(),
            0.3,
            Material::Phong,
        )],
        boxes: vec![build_box(c, 40, &world)],
        lights: vec![vec![light(c, light_at, [1.0, 0.9, 0.8], 0.8)]],
        face_size: 40,
        t_wc: DMat4::IDENTITY,
        k,
        width: w,
        height: h,
        real: vec![0.0; (w * h) as usize],
    };
    (gpu_render(&ctx, &case).0, case)
}

#[test]
fn a_light_behind_a_nearer_stored_distance_is_not_visible() {
    let kd = 0.8;
    let ambient = [0.2, 0.3, 0.4];
    // Blocked: the box stores 1 m where the light is 2 m away; every pixel is K_a L_a.
    let (blocked, case) = one_light(1.0);
    let mut covered = 0;
    for px in blocked.iter().filter(|p| p[3] == 1.0) {
        covered += 1;
        for i in 0..3 {
            assert!((px[i] as f64 - kd * ambient[i]).abs() < 1e-5, "{px:?}");
        }
    }
    assert!(covered > 300);
    // Visible: stored 2.05 m (within 0.1 m). At the pixel whose normal faces the light, eq.
    // 3-4 from the geometry: K_a L_a + K_d L (n.l) + K_s L (r.v)^32.
    let (lit, _) = one_light(2.05);
    let c = DVec3::new(0.0, 0.0, 2.0);
    let light_at = c + 2.0 * DVec3::new(-0.5, -0.6, -1.0).normalize();
    // The pixel nearest the image of the point whose normal faces the light.
    let q = c + 0.3 * (light_at - c).normalize();
    let k = &case.k;
    let x = (k.fx * q.x / q.z + k.cx).round() as u32;
    let y = (k.fy * q.y / q.z + k.cy).round() as u32;
    let d = ray(k, x as f64, y as f64);
    let (p, n) = sphere_hit(c, 0.3, d).unwrap();
    let l = (light_at - p).normalize();
    let r = 2.0 * n.dot(l) * n - l;
    let spec = r.dot(-d).max(0.0).powf(32.0);
    let px = lit[(y * case.width + x) as usize];
    assert_eq!(px[3], 1.0);
    for (i, lc) in [1.0, 0.9, 0.8].iter().enumerate() {
        let want = kd * ambient[i] + kd * lc * n.dot(l).max(0.0) + 0.5 * lc * spec;
        assert!(
            (px[i] as f64 - want).abs() < 1e-4,
            "channel {i}: {} vs eq. 3-4 {want}",
            px[i]
        );
    }
}

#[test]
fn a_sphere_half_sunk_in_a_plane_is_cut_along_it() {
    // The real surface is a tilted plane through the sphere's centre: the part behind it is
    // hidden. Column by column, the coverage crosses 0.5 where the sphere's surface meets the
    // plane (by bisection on the geometry), within 1 px; the edge pixels there average 0.5.
    let ctx = common::context();
    let (w, h) = (160, 120);
    let k = intrinsics(w, h, 160.0);
    let c = DVec3::new(0.05, 0.1, 2.0);
    let radius = 0.4;
    let normal = DVec3::new(0.1, -1.0, -0.6).normalize();
    let plane_z = |d: DVec3| {
        let t = normal.dot(c) / normal.dot(d);
        if t > 0.0 {
            (t * d.z) as f32
        } else {
            0.0
        }
    };
    let mut real = vec![0.0f32; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            real[(y * w + x) as usize] = plane_z(ray(&k, x as f64, y as f64));
        }
    }
    let case = Case {
        cfg: ObjectsConfig::default(),
        objects: vec![object(
            ObjectKind::Sphere,
            c.to_array(),
            radius,
            Material::Phong,
        )],
        boxes: vec![build_box(c, 40, &|o, d| room(o, d))],
        lights: vec![Vec::new()],
        face_size: 40,
        t_wc: DMat4::IDENTITY,
        k,
        width: w,
        height: h,
        real,
    };
    let (colour, _) = gpu_render(&ctx, &case);
    // In front of the plane: the sphere's near surface closer than the plane along the ray.
    let visible = |u: f64, v: f64| {
        let d = ray(&k, u, v);
        sphere_hit(c, radius, d).map(|(p, _)| p.z < plane_z(d) as f64)
    };
    let (mut columns, mut worst) = (0, 0.0f64);
    let mut edge = Vec::new();
    let centre_px = [k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy];
    for x in 0..w {
        let u = x as f64;
        // Only columns well inside the silhouette.
        if (u - centre_px[0]).abs() > 0.6 * radius / c.z * k.fx {
            continue;
        }
        // The cut: bisection in v between a visible point above and a hidden one below.
        let (mut a, mut b) = (
            centre_px[1] - 0.9 * radius / c.z * k.fy,
            centre_px[1] + 0.9 * radius / c.z * k.fy,
        );
        if visible(u, a) != Some(true) || visible(u, b) != Some(false) {
            continue;
        }
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            if visible(u, m) == Some(true) {
                a = m;
            } else {
                b = m;
            }
        }
        let cut = 0.5 * (a + b);
        // Where the coverage of the column crosses 0.5, interpolated between rows.
        let cov = |y: u32| colour[(y * w + x) as usize][3] as f64;
        let mut crossing = None;
        for y in (cut as u32).saturating_sub(4)..((cut as u32) + 4).min(h - 1) {
            if cov(y) >= 0.5 && cov(y + 1) < 0.5 {
                crossing = Some(y as f64 + (cov(y) - 0.5) / (cov(y) - cov(y + 1)));
            }
            if cov(y) > 0.0 && cov(y) < 1.0 {
                edge.push(cov(y));
            }
        }
        let crossing =
            crossing.unwrap_or_else(|| panic!("column {x}: no coverage crossing near {cut}"));
        worst = worst.max((crossing - cut).abs());
        columns += 1;
    }
    let mean = edge.iter().sum::<f64>() / edge.len().max(1) as f64;
    println!("{columns} columns: worst {worst:.3} px from the cut; {} edge pixels, mean coverage {mean:.3}", edge.len());
    assert!(columns > 25);
    assert!(worst <= 1.0, "{worst} px");
    assert!(edge.len() > columns / 2, "the cut is anti-aliased");
    assert!((mean - 0.5).abs() <= 0.15, "mean edge coverage {mean}");
}

#[test]
fn a_camera_inside_an_object_skips_it_and_others_still_draw() {
    let ctx = common::context();
    let (w, h) = (80, 60);
    let k = intrinsics(w, h, 70.0);
    let objects = vec![
        object(ObjectKind::Sphere, [0.0, 0.0, 0.0], 0.3, Material::Phong),
        object(ObjectKind::Cube, [0.0, 0.0, 2.0], 0.2, Material::Mirror),
    ];
    let boxes = objects
        .iter()
        .map(|o| build_box(DVec3::from(o.centre), 16, &room))
        .collect();
    let case = Case {
        cfg: ObjectsConfig::default(),
        objects,
        boxes,
        lights: vec![Vec::new(), Vec::new()],
        face_size: 16,
        t_wc: DMat4::IDENTITY,
        k,
        width: w,
        height: h,
        real: vec![0.0; (w * h) as usize],
    };
    let (colour, depth) = gpu_render(&ctx, &case);
    // The cube alone: its near face at z = 1.8 covers the pixels within 0.2 / 1.8 * 70 px.
    let covered = colour.iter().filter(|p| p[3] > 0.0).count();
    let side = 2.0 * 0.2 / 1.8 * 70.0;
    assert!(
        (covered as f64 - side * side).abs() < 4.0 * side,
        "{covered} pixels"
    );
    let centre = (30 * w + 40) as usize;
    assert!((depth[centre] - 1.8).abs() < 1e-5, "{}", depth[centre]);
}

#[test]
fn running_out_of_device_memory_is_bad_input() {
    let e = out_of_memory(
        40,
        Error::Internal(
            "cannot allocate 39321600 bytes for envbox.sphere29.texels: OutOfMemory".into(),
        ),
    );
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("40 objects"), "{e}");
    // Other errors keep their kind.
    assert_eq!(
        out_of_memory(40, Error::Internal("x".into())).exit_code(),
        1
    );
}

#[test]
fn light_cells_sum_the_observed_colour() {
    // L_a from the cells, after the envbox and lights stages saw a few synthetic frames, is
    // the mean of the observed texels' colours.
    use arlight::config::{LightsConfig, SyntheticConfig};
    use arlight::stages::lights::Lights;
    let ctx = common::context();
    let (w, h) = (96, 72);
    let syn = SyntheticConfig {
        frames: 3,
        width: w,
        height: h,
        ..Default::default()
    };
    let (centre, radius) = arlight::io::synthetic::Scene::room().default_object;
    let objects = vec![object(ObjectKind::Sphere, centre, radius, Material::Phong)];
    let cfg = EnvboxConfig {
        face_size: 40,
        ..Default::default()
    };
    let envbox = Envbox::new(&ctx, &cfg, &objects, (w * h) as usize).unwrap();
    let lights = Lights::new(&ctx, &LightsConfig::default(), &envbox).unwrap();
    common::observe_room(&ctx, &syn, &envbox, &lights, |_, _| {});
    let got = envbox.read(0).unwrap();
    let (mut sum, mut n) = ([0.0f64; 3], 0);
    for (t, c) in got.texels.iter().zip(&got.counts) {
        if *c > 0 {
            n += 1;
            for k in 0..3 {
                sum[k] += t[k] as f64;
            }
        }
    }
    assert!(n > 200, "{n} texels observed");
    let mean = lights.observed_mean(0).unwrap().unwrap();
    for k in 0..3 {
        assert!((mean[k] - sum[k] / n as f64).abs() < 1e-5, "{mean:?}");
    }
    // And the CPU reference of the cells sums the same, bit for bit.
    let cells = arlight::cpu::lights::cells(&got.texels, &got.counts, 40, &LightsConfig::default());
    let gpu_cells = lights.cells(0).unwrap();
    for (g, c) in gpu_cells.iter().zip(&cells) {
        assert_eq!(g.observed_colour, c.observed_colour);
    }
    common::assert_no_validation_messages(&ctx);
}
