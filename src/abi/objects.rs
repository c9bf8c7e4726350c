//! The Rust twin of `glsl/common/objects.glsl`: the push constants of `glsl/objects.comp`, the
//! edge pixels' sub-samples and the camera-inside test.

use bytemuck::{Pod, Zeroable};
use glam::DVec3;

use super::scene::{SceneObject, KIND_SPHERE};

/// Twin of `ObjectsPush` in `glsl/common/objects.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ObjectsPush {
    /// Camera-to-world pose of the view (column-major).
    pub t_wc: [f32; 16],
    /// fx, fy, cx, cy in pixels.
    pub intrinsics: [f32; 4],
    /// rgb: L_a of the object's box (linear); w: 0.
    pub ambient: [f32; 4],
    /// View width, pixels.
    pub width: u32,
    /// View height, pixels.
    pub height: u32,
    /// First pixel of the object's screen bounds: x | y << 16.
    pub origin: u32,
    /// One past its last pixel: x | y << 16.
    pub end: u32,
    /// The object this dispatch shades.
    pub object: u32,
    /// Objects in the scene buffer.
    pub objects: u32,
    /// Lights of the object.
    pub light_count: u32,
    pub pad: u32,
}

/// Rotated-grid sub-samples of an edge pixel, pixel units from its centre (RGSS).
pub const SUBSAMPLES: [[f64; 2]; 4] = [
    [0.125, 0.375],
    [0.375, -0.125],
    [-0.125, -0.375],
    [-0.375, 0.125],
];

/// Whether the world point `o` lies strictly inside `object` (a camera there skips it).
pub fn inside_object(object: &SceneObject, o: DVec3) -> bool {
    let [cx, cy, cz, r] = object.centre.map(f64::from);
    let oc = (o - DVec3::new(cx, cy, cz)).abs();
    if object.kind == KIND_SPHERE {
        oc.length_squared() < r * r
    } else {
        oc.max_element() < r
    }
}
