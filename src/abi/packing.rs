//! The Rust twin of `glsl/common/packing.glsl`: octahedral unit normals in one word.

use glam::Vec3;

/// GLSL's `packSnorm2x16`: each of `v` clamped to [-1, 1], times 32767, rounded; x in the low
/// half.
pub fn pack_snorm2x16(v: [f32; 2]) -> u32 {
    let q = |c: f32| ((c.clamp(-1.0, 1.0) * 32767.0).round() as i16) as u16 as u32;
    q(v[0]) | q(v[1]) << 16
}

/// GLSL's `unpackSnorm2x16`.
pub fn unpack_snorm2x16(bits: u32) -> [f32; 2] {
    let u = |h: u32| ((h as u16 as i16) as f32 / 32767.0).clamp(-1.0, 1.0);
    [u(bits & 0xffff), u(bits >> 16)]
}

fn sign_not_zero(v: f32) -> f32 {
    if v >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Twin of `pack_normal` in `glsl/common/packing.glsl`: a unit normal, octahedral, in two
/// snorm16; 0 = no normal.
pub fn pack_normal(n: Vec3) -> u32 {
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    let (mut px, mut py) = (n.x / l1, n.y / l1);
    if n.z < 0.0 {
        (px, py) = (
            (1.0 - py.abs()) * sign_not_zero(px),
            (1.0 - px.abs()) * sign_not_zero(py),
        );
    }
    pack_snorm2x16([px, py])
}

/// Twin of `unpack_normal` in `glsl/common/packing.glsl`.
pub fn unpack_normal(bits: u32) -> Vec3 {
    let [px, py] = unpack_snorm2x16(bits);
    let mut n = Vec3::new(px, py, 1.0 - px.abs() - py.abs());
    if n.z < 0.0 {
        (n.x, n.y) = (
            (1.0 - py.abs()) * sign_not_zero(px),
            (1.0 - px.abs()) * sign_not_zero(py),
        );
    }
    n.normalize()
}
