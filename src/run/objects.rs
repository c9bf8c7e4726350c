//! The virtual objects of a run: the user's, or the default one.

use glam::{DMat4, DVec3};

use super::Input;
use crate::capture::Capture;
use crate::config::{Material, ObjectKind, VirtualObject};
use crate::error::Result;
use crate::frame::Engine;

/// The default virtual object (DESIGN.md, Interface): the synthetic room's own, on its table;
/// otherwise a phong sphere of radius 0.05 m on the first camera's optical axis, 0.1 m in front
/// of the median depth of the central 21x21 pixels and at most 1.0 m away (1.0 m without depth).
pub fn default_object(input: &Input, frame: &Capture, t_wc: &DMat4) -> VirtualObject {
    if *input == Input::Synthetic {
        let (centre, radius) = crate::io::synthetic::Scene::room().default_object;
        return VirtualObject {
            kind: ObjectKind::Sphere,
            centre,
            radius,
            material: Material::Phong,
            colour: None,
        };
    }
    let (w, h) = (frame.width as i64, frame.height as i64);
    let mut depths: Vec<f32> = Vec::new();
    for y in (h / 2 - 10)..=(h / 2 + 10) {
        for x in (w / 2 - 10)..=(w / 2 + 10) {
            if x >= 0 && y >= 0 && x < w && y < h {
                let d = frame.depth[(y * w + x) as usize];
                if d > 0.0 {
                    depths.push(d);
                }
            }
        }
    }
    let distance = if depths.is_empty() {
        1.0
    } else {
        depths.sort_by(f32::total_cmp);
        (depths[depths.len() / 2] as f64 - 0.1).clamp(0.0, 1.0)
    };
    let centre = t_wc.transform_point3(DVec3::new(0.0, 0.0, distance));
    VirtualObject {
        kind: ObjectKind::Sphere,
        centre: centre.to_array(),
        radius: 0.05,
        material: Material::Phong,
        colour: None,
    }
}

/// Before the first processed frame: places the objects (the default one when none is given).
pub(super) fn place_objects(
    engine: &mut Engine,
    objects: &mut Vec<VirtualObject>,
    input: &Input,
    frame: &Capture,
    t_wc: &DMat4,
) -> Result<()> {
    if engine.envbox().is_some() {
        return Ok(());
    }
    if objects.is_empty() {
        objects.push(default_object(input, frame, t_wc));
    }
    for (i, o) in objects.iter().enumerate() {
        log::info!("{} at {:?}, radius {} m", o.name(i), o.centre, o.radius);
    }
    engine.set_objects(objects)
}
