//! What a run writes besides the reports (report.rs): the synthetic room's ground truth, the
//! per-frame depth PNGs, the last frame's lights.json and environment boxes, and the coverage
//! lines printed for a live sensor.

use std::path::Path;

use glam::DVec3;

use crate::capture::Capture;
use crate::config::{Config, Layout, VirtualObject};
use crate::error::{Error, Result};
use crate::frame::{Engine, Readback};
use crate::report::write_json;
use crate::stages::keyframes::KeyframeStats;
use crate::stages::lights::{Light, ObjectLights};

/// Writes the synthetic room's ground truth (TUM) and `scene.json` into `out`.
pub(super) fn write_synthetic_truth(config: &Config, out: &Path) -> Result<()> {
    let text: String = config
        .synthetic
        .path
        .ground_truth(config.synthetic.frames)
        .iter()
        .map(|(t, pose)| crate::io::trajectory::format_line(*t, pose) + "\n")
        .collect();
    let path = out.join("groundtruth.txt");
    std::fs::write(
        &path,
        format!("# ground truth of the synthetic room: timestamp tx ty tz qx qy qz qw\n{text}"),
    )
    .map_err(|e| Error::file(&path, format!("cannot write: {e}")))?;
    write_json(
        &out.join("scene.json"),
        &crate::io::synthetic::Scene::room(),
    )
}

/// Writes `depth/<index>.png`: the frame's depth beside the filtered depth, in false colour.
pub(super) fn write_depth_png(
    depth_dir: &Path,
    frame: &Capture,
    filtered: &[f32],
    config: &Config,
) -> Result<()> {
    let path = depth_dir.join(format!("{:06}.png", frame.index));
    crate::io::png::write_depth_side_by_side(
        &path,
        &[&frame.depth, filtered],
        frame.width,
        frame.height,
        config.output.depth_png_max,
    )
}

/// Writes `composite/<index>.png`: the augmented camera image.
pub(super) fn write_composite_png(dir: &Path, frame: &Capture, composite: &[u32]) -> Result<()> {
    let path = dir.join(format!("{:06}.png", frame.index));
    crate::io::png::write_packed_rgb(&path, composite, frame.width, frame.height)
}

/// Writes the frame's views: `stereo/<index>.png` (the layout), or `views/<index>_<i>.png`
/// per view for `per-view`; with one view, the composite is the stereo image.
pub(super) fn write_views(
    dir: &Path,
    engine: &Engine,
    frame: &Capture,
    readback: &Readback,
) -> Result<()> {
    let views = engine.views();
    let name = |suffix: String| dir.join(format!("{:06}{suffix}.png", frame.index));
    let (w, h) = (frame.width, frame.height);
    if !views.active() {
        // The engine reads the composite back for it (`Engine::process`).
        let c = readback.composite.as_deref().unwrap_or_default();
        return crate::io::png::write_packed_rgb(&name(String::new()), c, w, h);
    }
    if views.config().layout == Layout::PerView {
        for (i, img) in views.read_views()?.iter().enumerate() {
            crate::io::png::write_packed_rgb(&name(format!("_{i}")), img, w, h)?;
        }
        return Ok(());
    }
    let (lw, lh) = views.layout_size();
    crate::io::png::write_packed_rgb(&name(String::new()), views.read_layout()?, lw, lh)
}

/// Writes `keyframes.txt` (TUM: each keyframe's final pose, at its frame's timestamp, in id
/// order) when keyframes are on, and returns their figures for report.json.
pub(super) fn write_keyframes(out: &Path, engine: &Engine) -> Result<Option<KeyframeStats>> {
    let keyframes = engine.keyframes();
    if !keyframes.enabled() {
        return Ok(None);
    }
    let text: String = keyframes
        .poses()
        .iter()
        .map(|(_, t, pose)| crate::io::trajectory::format_line(*t, pose) + "\n")
        .collect();
    let path = out.join("keyframes.txt");
    std::fs::write(
        &path,
        format!("# keyframes' final poses: timestamp tx ty tz qx qy qz qw\n{text}"),
    )
    .map_err(|e| Error::file(&path, format!("cannot write: {e}")))?;
    Ok(Some(keyframes.stats()))
}

/// For a live sensor: each object's coverage and where to look next, on stderr.
pub(super) fn print_coverage(objects: &[VirtualObject], lights: &[ObjectLights]) {
    for (i, l) in lights.iter().enumerate() {
        if let Some(d) = l.coverage.look_here_next {
            eprintln!(
                "{}: coverage {:.0} %, look here next: direction ({:.2}, {:.2}, {:.2})",
                objects[i].name(i),
                100.0 * l.coverage.overall,
                d[0],
                d[1],
                d[2]
            );
        }
    }
}

/// Writes the last processed frame's `lights.json` and each object's `envbox/<name>/`.
pub(super) fn write_lights_and_boxes(
    out: &Path,
    engine: &Engine,
    frame: usize,
    lights: &[&Light],
) -> Result<()> {
    write_json(
        &out.join("lights.json"),
        &serde_json::json!({"frame": frame, "frame_of_reference": "world", "lights": lights}),
    )?;
    if let Some(envbox) = engine.envbox() {
        for (i, b) in envbox.boxes.iter().enumerate() {
            let contents = envbox.read(i)?;
            let directions: Vec<glam::Vec3> = lights
                .iter()
                .filter(|l| l.object == b.name)
                .map(|l| (DVec3::from(l.position) - b.centre).normalize().as_vec3())
                .collect();
            crate::io::png::write_envbox(
                &out.join("envbox").join(&b.name),
                &contents.texels,
                &contents.counts,
                envbox.config().face_size,
                &directions,
            )?;
        }
    }
    Ok(())
}
