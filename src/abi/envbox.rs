//! The Rust twin of `glsl/common/envbox.glsl`: cube-map addressing of the environment box (DESIGN.md, Environment box addressing).

use glam::{DVec3, Vec3};

/// Face names in Vulkan's cube-map order.
pub const FACES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// One body for [`cube_face`] (f32, the kernels' precision) and [`cube_face_f64`] (the f64
/// references).
macro_rules! cube_face_in {
    ($(#[$doc:meta])* $name:ident, $v:ty, $s:ty) => {
        $(#[$doc])*
        pub fn $name(r: $v) -> (usize, [$s; 2]) {
            let a = r.abs();
            let (face, ma, sc, tc) = if a.x >= a.y && a.x >= a.z {
                if r.x >= 0.0 {
                    (0, a.x, -r.z, -r.y)
                } else {
                    (1, a.x, r.z, -r.y)
                }
            } else if a.y >= a.z {
                if r.y >= 0.0 {
                    (2, a.y, r.x, r.z)
                } else {
                    (3, a.y, r.x, -r.z)
                }
            } else if r.z >= 0.0 {
                (4, a.z, r.x, -r.y)
            } else {
                (5, a.z, -r.x, -r.y)
            };
            (face, [(sc / ma + 1.0) * 0.5, (tc / ma + 1.0) * 0.5])
        }
    };
}

cube_face_in!(
    /// The face of direction `r` (world axes) and its (u, v) in [0, 1] (DESIGN.md, environment
    /// box addressing: the Vulkan cube-map table; on a tie x wins over y, and y over z).
    cube_face,
    Vec3,
    f32
);
cube_face_in!(
    /// [`cube_face`] in f64, for the references that work in f64.
    cube_face_f64,
    DVec3,
    f64
);

/// Texel (i, j) of (u, v) on an `n` x `n` face.
pub fn cube_texel(uv: [f32; 2], n: u32) -> (u32, u32) {
    let t = |x: f32| ((x * n as f32).floor().max(0.0) as u32).min(n - 1);
    (t(uv[0]), t(uv[1]))
}

/// The unit direction (world axes) through the point (u, v) in [0, 1] of `face`.
pub fn face_direction(face: usize, uv: [f64; 2]) -> DVec3 {
    let (s, t) = (uv[0] * 2.0 - 1.0, uv[1] * 2.0 - 1.0);
    let r = match face {
        0 => DVec3::new(1.0, -t, -s),
        1 => DVec3::new(-1.0, -t, s),
        2 => DVec3::new(s, 1.0, t),
        3 => DVec3::new(s, -1.0, -t),
        4 => DVec3::new(s, -t, 1.0),
        _ => DVec3::new(-s, -t, -1.0),
    };
    r.normalize()
}
