//! The Rust twin of `glsl/common/camera.glsl`.

use glam::Vec3;

use crate::camera::Intrinsics;

/// The camera-frame point of pixel (`x`, `y`) at depth `z` (metres) with intrinsics `k`.
pub fn back_project(k: &Intrinsics, x: f32, y: f32, z: f32) -> Vec3 {
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    Vec3::new((x - cx) / fx * z, (y - cy) / fy * z, z)
}
