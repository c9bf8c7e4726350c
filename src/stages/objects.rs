//! Stage 8, `objects`: the virtual objects shaded by eq. 3-4 (phong), or from their
//! environment boxes (mirror, glass), ray cast per pixel of the camera.

use crate::abi::scene::{
    SceneObject, KIND_CUBE, KIND_SPHERE, MATERIAL_GLASS, MATERIAL_MIRROR, MATERIAL_PHONG,
};
use crate::config::{Material, ObjectKind, VirtualObject};

/// The GPU record of `object`, whose box is `index`; its colour `default_colour` (`[objects]
/// colour`) when it gives none.
pub fn scene_object(object: &VirtualObject, index: usize, default_colour: [f32; 3]) -> SceneObject {
    let c = object.centre.map(|v| v as f32);
    let colour = object
        .colour
        .map(|c| c.map(|v| v as f32))
        .unwrap_or(default_colour);
    SceneObject {
        centre: [c[0], c[1], c[2], object.radius as f32],
        colour: [
            colour[0],
            colour[1],
            colour[2],
            object.bounding_radius() as f32,
        ],
        kind: match object.kind {
            ObjectKind::Sphere => KIND_SPHERE,
            ObjectKind::Cube => KIND_CUBE,
        },
        material: match object.material {
            Material::Phong => MATERIAL_PHONG,
            Material::Mirror => MATERIAL_MIRROR,
            Material::Glass => MATERIAL_GLASS,
        },
        box_index: index as u32,
        flags: 0,
    }
}
