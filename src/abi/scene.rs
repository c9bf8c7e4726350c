//! The Rust twin of `glsl/common/scene.glsl`: the object and light records the rendering
//! stages read, and their ray-object intersection in f64 for the CPU references.

use bytemuck::{Pod, Zeroable};
use glam::DVec3;

pub const KIND_SPHERE: u32 = 0;
pub const KIND_CUBE: u32 = 1;
pub const MATERIAL_PHONG: u32 = 0;
pub const MATERIAL_MIRROR: u32 = 1;
pub const MATERIAL_GLASS: u32 = 2;
/// `SceneObject::flags`: the camera is inside the object, which is skipped this frame.
pub const FLAG_SKIPPED: u32 = 1;

/// Twin of `SceneObject`: one virtual object.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable, PartialEq)]
pub struct SceneObject {
    /// xyz: world centre (m); w: radius (sphere) or half-size (cube), m.
    pub centre: [f32; 4],
    /// rgb: linear K_d = K_a; w: bounding radius, m.
    pub colour: [f32; 4],
    pub kind: u32,
    pub material: u32,
    /// Index of its environment box.
    pub box_index: u32,
    /// Bit 0 ([`FLAG_SKIPPED`]): skipped this frame.
    pub flags: u32,
}

/// Twin of `SceneLight`: one light.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable, PartialEq)]
pub struct SceneLight {
    /// xyz: world position (m); w: weight w_n.
    pub position: [f32; 4],
    /// rgb: linear colour L_n; w: radius of the light's disc, m.
    pub colour: [f32; 4],
    /// The box it was found in.
    pub box_index: u32,
    /// Extra rays k: 12 for weight > 0.7, 1 for > 0.5, else 0.
    pub rays: u32,
    pub pad: [u32; 2],
}

/// Extra shadow rays of a light of weight `w` (DESIGN.md, Soft shadows).
pub fn extra_rays(weight: f64) -> u32 {
    if weight > 0.7 {
        12
    } else if weight > 0.5 {
        1
    } else {
        0
    }
}

/// A ray-object hit: the distance along the ray and the outward unit normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f64,
    pub normal: DVec3,
}

/// The nearest hit of the ray `o + t d` (`d` unit) with `object` for t in (t_min, t_max), as
/// `intersect_object` in scene.glsl, in f64. A ray starting inside hits the far side.
pub fn intersect_object(
    object: &SceneObject,
    o: DVec3,
    d: DVec3,
    t_min: f64,
    t_max: f64,
) -> Option<Hit> {
    let [cx, cy, cz, r] = object.centre.map(f64::from);
    let oc = o - DVec3::new(cx, cy, cz);
    match object.kind {
        KIND_SPHERE => {
            let b = oc.dot(d);
            let disc = b * b - (oc.dot(oc) - r * r);
            if disc < 0.0 {
                return None;
            }
            let s = disc.sqrt();
            let t = if -b - s > t_min { -b - s } else { -b + s };
            (t > t_min && t < t_max).then(|| Hit {
                t,
                normal: (oc + t * d) / r,
            })
        }
        _ => {
            let inv = DVec3::ONE / d;
            let ta = (DVec3::splat(-r) - oc) * inv;
            let tb = (DVec3::splat(r) - oc) * inv;
            let (tn, tf) = (ta.min(tb), ta.max(tb));
            let t_near = tn.max_element();
            let t_far = tf.min_element();
            if t_near > t_far {
                return None;
            }
            let entering = t_near > t_min;
            let t = if entering { t_near } else { t_far };
            if t <= t_min || t >= t_max {
                return None;
            }
            let bound = if entering { tn } else { tf };
            let p = oc + t * d;
            let normal = if bound.x == t {
                DVec3::new(p.x.signum(), 0.0, 0.0)
            } else if bound.y == t {
                DVec3::new(0.0, p.y.signum(), 0.0)
            } else {
                DVec3::new(0.0, 0.0, p.z.signum())
            };
            Some(Hit { t, normal })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(kind: u32) -> SceneObject {
        SceneObject {
            centre: [0.0, 0.0, 2.0, 0.5],
            kind,
            ..Default::default()
        }
    }

    #[test]
    fn rays_meet_sphere_and_cube_where_geometry_says() {
        let z = DVec3::Z;
        // Head on: the near surface at 2 - 0.5 for both.
        for kind in [KIND_SPHERE, KIND_CUBE] {
            let hit = intersect_object(&object(kind), DVec3::ZERO, z, 0.0, 10.0).unwrap();
            assert!((hit.t - 1.5).abs() < 1e-12, "{kind}: {}", hit.t);
            assert_eq!(hit.normal, -z);
            // From inside: the far side, normal outward.
            let inside = intersect_object(&object(kind), DVec3::new(0.0, 0.0, 2.0), z, 0.0, 10.0);
            let inside = inside.unwrap();
            assert!((inside.t - 0.5).abs() < 1e-12);
            assert_eq!(inside.normal, z);
            // Beyond t_max: none.
            assert!(intersect_object(&object(kind), DVec3::ZERO, z, 0.0, 1.0).is_none());
        }
        // Off axis at x = 0.4: the sphere's surface at z = 2 - sqrt(0.25 - 0.16) = 1.7; the
        // cube's face still at 1.5; at x = 0.6 the sphere is missed and the cube too.
        let o = DVec3::new(0.4, 0.0, 0.0);
        let s = intersect_object(&object(KIND_SPHERE), o, z, 0.0, 10.0).unwrap();
        assert!((s.t - 1.7).abs() < 1e-12, "{}", s.t);
        let c = intersect_object(&object(KIND_CUBE), o, z, 0.0, 10.0).unwrap();
        assert!((c.t - 1.5).abs() < 1e-12);
        let o = DVec3::new(0.6, 0.0, 0.0);
        assert!(intersect_object(&object(KIND_SPHERE), o, z, 0.0, 10.0).is_none());
        assert!(intersect_object(&object(KIND_CUBE), o, z, 0.0, 10.0).is_none());
        // A diagonal ray into the cube's +x face: normal +x.
        let d = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let hit = intersect_object(&object(KIND_CUBE), DVec3::new(2.0, 0.1, 0.0), d, 0.0, 10.0);
        let hit = hit.unwrap();
        assert_eq!(hit.normal, DVec3::X);
        assert!((2.0 + hit.t * d.x - 0.5).abs() < 1e-12);
    }
}
