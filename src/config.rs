//! The whole configuration: one struct per stage, read from TOML, with defaults in code.
//! Every field's comment gives its unit. `--set section.key=value` overrides one value.

use serde::{Deserialize, Serialize};

use crate::camera::Distortion;
use crate::error::{Error, Result};

/// Frame source settings (stage 1, `source`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SourceConfig {
    /// TUM depth PNG units per metre.
    pub depth_scale: f64,
    /// Largest |dt| between a paired depth and colour frame, in seconds (TUM associate.py).
    pub max_pair_dt: f64,
    /// The colour camera's lens distortion `[k1, k2, p1, p2, k3]` (OpenCV's order, unitless;
    /// all zero: none). Empty: the TUM preset's (freiburg1 and 2), else none.
    pub colour_distortion: Vec<f64>,
}

impl SourceConfig {
    /// The colour lens distortion of a run whose source has `own`, and where it comes from:
    /// the config's five coefficients when it gives them (zeros: a pinhole), else `own`.
    pub fn colour_lens(&self, own: Option<Distortion>) -> (Option<Distortion>, &'static str) {
        match self.colour_distortion[..] {
            [k1, k2, p1, p2, k3] => (
                Distortion::from_coefficients([k1, k2, p1, p2, k3]),
                "source.colour_distortion",
            ),
            _ => (own, "the source"),
        }
    }
}

impl Default for SourceConfig {
    fn default() -> Self {
        SourceConfig {
            depth_scale: 5000.0,
            max_pair_dt: 0.02,
            colour_distortion: Vec::new(),
        }
    }
}

/// The built-in synthetic room.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SyntheticConfig {
    /// Frames in the camera path (at 30 Hz).
    pub frames: usize,
    /// Image width, in pixels.
    pub width: u32,
    /// Image height, in pixels.
    pub height: u32,
    /// Kinect-like depth noise and missing pixels (false: exact depth).
    pub noise: bool,
    /// Seed of the noise.
    pub seed: u32,
    /// The camera path (`io::synthetic`): "tour" (the table, the ceiling panels, the window,
    /// the red box and back, spread over `frames`), "two-laps" (two laps around the table at
    /// walking pace, 30 Hz: 655 frames; more frames go on lapping, fewer end early) or
    /// "ceiling" (the table, 40 frames of the ceiling alone, the table again: 200 frames).
    pub path: SyntheticPath,
}

/// The synthetic room's camera paths (`synthetic.path`).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum SyntheticPath {
    Tour,
    TwoLaps,
    Ceiling,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            frames: 120,
            width: 640,
            height: 480,
            noise: true,
            seed: 1,
            path: SyntheticPath::Tour,
        }
    }
}

/// Stage 2, `bilateral`: the missing-aware depth filter.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BilateralConfig {
    /// Radius of the disc of taps, in pixels (3: the 29 taps of OpenCV's d = 7).
    pub radius: u32,
    /// Spatial sigma, in pixels.
    pub sigma_space: f32,
    /// Range sigma, in metres; neighbours more than 3 sigma away get no weight.
    pub sigma_range: f32,
}

impl Default for BilateralConfig {
    fn default() -> Self {
        BilateralConfig {
            radius: 3,
            sigma_space: 4.5,
            sigma_range: 0.03,
        }
    }
}

/// Stage 6, `envbox`: the environment box of each virtual object (eq. 2).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EnvboxConfig {
    /// Texels per face side (N); each box holds 6 N^2 texels of 28 bytes.
    pub face_size: u32,
    /// Eq. 2 lower bound alpha, in metres: closer inputs are averaged in.
    pub alpha: f32,
    /// Eq. 2 upper bound beta, in metres: inputs between alpha and beta are ignored.
    pub beta: f32,
}

impl Default for EnvboxConfig {
    fn default() -> Self {
        EnvboxConfig {
            face_size: 640,
            alpha: 0.01,
            beta: 0.05,
        }
    }
}

/// Stage 7, `lights`: light cells on the environment box (§3.3).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LightsConfig {
    /// HSV value (of the sRGB colour, 0..1) at or above which a texel is over-exposed.
    pub min_value: f32,
    /// HSV saturation (0..1) at or below which an over-exposed texel is a candidate.
    pub max_saturation: f32,
    /// Distance from the box centre at or beyond which a texel can be a light, in metres.
    pub min_distance: f32,
    /// Cell side, in texels (must divide envbox.face_size).
    pub cell: u32,
    /// Candidates per observed texel above which a cell is a light (phi).
    pub phi: f32,
    /// Observed texels a cell needs before it can be a light.
    pub min_observed: u32,
    /// Most lights kept per object (the heaviest).
    pub max_lights: usize,
}

impl Default for LightsConfig {
    fn default() -> Self {
        LightsConfig {
            min_value: 0.95,
            max_saturation: 0.25,
            min_distance: 1.5,
            cell: 10,
            phi: 0.45,
            min_observed: 20,
            max_lights: 1024,
        }
    }
}

/// `--poses FILE` settings.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PosesConfig {
    /// Skip (and count) frames the pose file does not cover, instead of stopping with an error.
    pub skip_uncovered: bool,
}

/// The shape of a virtual object.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ObjectKind {
    Sphere,
    Cube,
}

/// The material of a virtual object.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Material {
    #[default]
    Phong,
    Mirror,
    Glass,
}

/// A virtual object (`--object KIND@X,Y,Z[:RADIUS][:MATERIAL]` or an `[[object]]` table).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VirtualObject {
    pub kind: ObjectKind,
    /// Centre in the world frame, in metres.
    pub centre: [f64; 3],
    /// Radius (sphere) or half-size (cube), in metres.
    #[serde(default = "default_radius")]
    pub radius: f64,
    #[serde(default)]
    pub material: Material,
    /// Linear RGB colour (K_d = K_a); none: `[objects] colour`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub colour: Option<[f64; 3]>,
}

fn default_radius() -> f64 {
    0.05
}

/// The largest object coordinate and radius accepted, in metres: the bound trajectories have
/// (`io::trajectory::MAX_POSITION`), well inside f32, which the GPU uses.
pub const MAX_OBJECT_EXTENT: f64 = 1e9;

/// Whether `x` is a coordinate an object may have (finite, within [`MAX_OBJECT_EXTENT`]).
fn object_coordinate(x: f64) -> bool {
    x.is_finite() && x.abs() <= MAX_OBJECT_EXTENT
}

/// Whether `r` is a radius an object may have (positive, within [`MAX_OBJECT_EXTENT`]).
fn object_radius(r: f64) -> bool {
    r.is_finite() && r > 0.0 && r <= MAX_OBJECT_EXTENT
}

impl VirtualObject {
    /// Parses `KIND@X,Y,Z[:RADIUS][:MATERIAL]`.
    pub fn parse(text: &str) -> std::result::Result<VirtualObject, String> {
        let expected = "expected KIND@X,Y,Z[:RADIUS][:MATERIAL] with KIND sphere or cube, MATERIAL phong, mirror or glass";
        let (kind, rest) = text
            .split_once('@')
            .ok_or(format!("'{text}': {expected}"))?;
        let kind = match kind {
            "sphere" => ObjectKind::Sphere,
            "cube" => ObjectKind::Cube,
            k => return Err(format!("'{text}': unknown kind '{k}', {expected}")),
        };
        let mut parts = rest.split(':');
        let xyz: Vec<f64> = parts
            .next()
            .unwrap_or("")
            .split(',')
            .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<_>>()
            .ok_or(format!("'{text}': {expected}"))?;
        if xyz.len() != 3 {
            return Err(format!("'{text}': {expected}"));
        }
        if !xyz.iter().all(|&x| object_coordinate(x)) {
            return Err(format!(
                "'{text}': a coordinate is beyond {MAX_OBJECT_EXTENT:e} m; expected world metres within it"
            ));
        }
        let mut object = VirtualObject {
            kind,
            centre: [xyz[0], xyz[1], xyz[2]],
            radius: default_radius(),
            material: Material::Phong,
            colour: None,
        };
        let (mut radius_given, mut material_given) = (false, false);
        for part in parts {
            let material = match part {
                "phong" => Some(Material::Phong),
                "mirror" => Some(Material::Mirror),
                "glass" => Some(Material::Glass),
                _ => None,
            };
            if let Some(material) = material {
                if std::mem::replace(&mut material_given, true) {
                    return Err(format!("'{text}': two materials; {expected}"));
                }
                object.material = material;
                continue;
            }
            if std::mem::replace(&mut radius_given, true) {
                return Err(format!(
                    "'{text}': '{part}' is a second radius or an unknown material; {expected}"
                ));
            }
            object.radius = part
                .parse::<f64>()
                .ok()
                .filter(|r| object_radius(*r))
                .ok_or(format!(
                    "'{text}': '{part}' is neither a positive radius of at most {MAX_OBJECT_EXTENT:e} m nor a material; {expected}"
                ))?;
        }
        Ok(object)
    }

    /// The bounding radius (the environment box's half-extent, and for culling): a sphere's
    /// radius, sqrt(3) times a cube's half-size.
    pub fn bounding_radius(&self) -> f64 {
        match self.kind {
            ObjectKind::Sphere => self.radius,
            ObjectKind::Cube => self.radius * 3f64.sqrt(),
        }
    }

    /// The object's name in outputs: its kind and its index among all objects (`sphere0`).
    pub fn name(&self, index: usize) -> String {
        let kind = match self.kind {
            ObjectKind::Sphere => "sphere",
            ObjectKind::Cube => "cube",
        };
        format!("{kind}{index}")
    }
}

/// Stage 3, `maps`: depth, normal and intensity maps and their pyramid.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MapsConfig {
    /// Pyramid levels (1 = full resolution only); each level halves the size.
    pub levels: u32,
    /// Range sigma of the pyramid's 2x2 mean, in metres: depths more than 3 sigma from the
    /// block's top-left depth are left out.
    pub sigma_range: f32,
    /// Half-span of the normals' central differences, in pixels of each level.
    pub normal_step: u32,
    /// Sample the colour where each point was at the colour image's own timestamp (the
    /// camera's motion over the depth-colour interval: tracking's estimate at each
    /// iteration, the tracked motion for the model), so that the intensity is the depth's;
    /// false takes the colour pixel for pixel.
    pub colour_time_warp: bool,
}

impl Default for MapsConfig {
    fn default() -> Self {
        MapsConfig {
            levels: 3,
            sigma_range: 0.03,
            normal_step: 2,
            colour_time_warp: true,
        }
    }
}

/// Stage 4, `tracking`: projective point-to-plane ICP plus a photometric term, against the model.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingConfig {
    /// Gauss-Newton iterations per pyramid level, finest (full resolution) first.
    pub iterations: Vec<u32>,
    /// Pairs further apart than this are rejected, in metres.
    pub max_distance: f32,
    /// Pairs whose normals differ by more than this are rejected, in degrees.
    pub max_angle_deg: f32,
    /// Huber threshold of the point-to-plane residual, in metres.
    pub huber_k: f32,
    /// Weight each point-to-plane residual by the inverse variance of the Kinect's axial depth
    /// noise at its depth, sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m (Nguyen et al. 2012),
    /// relative to 1 m; false weighs every depth alike.
    pub depth_noise: bool,
    /// Weight of the photometric residual (intensity 0..1, squared) against the point-to-plane
    /// residual (metres, squared); with `depth_noise` both rows take the depth-noise factor of
    /// their point, so the ratio holds at every depth. 0 = depth-only ICP.
    pub photometric_weight: f32,
    /// Huber threshold of the photometric residual, in intensity units (0..1).
    pub photometric_huber: f32,
    /// Nearest depth used, in metres.
    pub depth_min: f32,
    /// Farthest depth used, in metres.
    pub depth_max: f32,
    /// Stop a level's iterations when the update's norm (radians and metres) is below this.
    pub min_update: f64,
    /// Anderson acceleration of each level's Gauss-Newton iterations (depth 1, safeguarded;
    /// `stages::tracking::Anderson`); false gives the plain iterations.
    pub anderson: bool,
    /// A frame is lost when the share of usable current pixels that found a pair is below this.
    pub min_inlier_share: f64,
    /// A frame is lost when the condition number of the 6x6 system (translation scaled by the
    /// mean depth) is above this.
    pub max_condition: f64,
    /// A frame is lost when its signal condition is above this: the largest eigenvalue of the
    /// 6x6 system over the smallest of its cross information (the structure that the frame and
    /// the model both see; `stages::tracking::System::signal_condition`), rotation in metres
    /// at the mean depth. A plane alone constrains only 3 of the 6 directions; the noise of the
    /// normals makes the system itself look constrained in the other 3, but adds to the cross
    /// information only a fluctuation about zero, of relative size sigma_m sigma_c / sqrt(N)
    /// against the largest eigenvalue (~ the inliers' summed weight), for model and frame
    /// normal noise sigma_m, sigma_c (radians) and N inliers. With the Kinect noise on the
    /// synthetic room's plain ceiling at 1.4 m, 320x240 (sigma_c ~0.035 from the normals' RMS
    /// disagreement of 0.05, sigma_m ~0.01 from the system's weak eigenvalues, N ~7e4) that
    /// is 1.3e-6: 1e5 asks the weakest direction for 1e-5 of the strongest, 7.6 of those
    /// fluctuations (15 at 640x480). Measured: on the plain ceiling the cross information's
    /// smallest eigenvalue is <= 0 or the signal condition >= 3.2e5; on views with structure
    /// (synthetic room and the TUM recordings) it is at most 2.4e3.
    pub max_signal_condition: f64,
    /// The signal condition is computed (its cross information summed at full size, which
    /// costs a quarter of `maps` + `tracking`: measured on tum_fr3_teddy_48, lavapipe) only
    /// when the half-size system's condition is above this, or no coarser level ran; a frame
    /// it is not computed for is not lost by it. Measured at full size: the TUM recordings'
    /// frames have conditions of at most 306 (tum_fr3_teddy_48; 153 on tum_fr1_xyz_37, 148 on
    /// tum_fr1_xyz_every3), a noisy plain plane 2.2e3 and more (1.2e4 on the synthetic
    /// ceiling). That the half-size condition of a plain plane is above it too is shown by the
    /// tests that need the signal condition to call such frames lost (tests/tracking.rs' noisy
    /// plane, tests/keyframes.rs' ceiling), which pass with it.
    pub check_signal_above: f64,
    /// Re-initialise the model after this many lost frames in a row.
    pub reinit_after: u32,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        TrackingConfig {
            iterations: vec![10, 5, 4],
            max_distance: 0.10,
            max_angle_deg: 20.0,
            huber_k: 0.02,
            depth_noise: true,
            photometric_weight: 0.005,
            photometric_huber: 0.1,
            depth_min: 0.3,
            depth_max: 4.0,
            min_update: 1e-5,
            anderson: true,
            min_inlier_share: 0.3,
            max_condition: 1e5,
            max_signal_condition: 1e5,
            check_signal_above: 1e3,
            reinit_after: 10,
        }
    }
}

/// Stage 4b, `keyframes`: copies of the model with their poses, re-anchoring to them, and
/// their pose graph (`stages::keyframes`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct KeyframesConfig {
    /// Keyframes, re-anchoring and the pose graph; false gives frame-to-model tracking alone.
    pub enabled: bool,
    /// The most keyframes kept; past it, the one anchored to least recently is evicted (never
    /// the first, which defines the world, nor the current anchor).
    pub max_keyframes: usize,
    /// A new keyframe is made when the current view's overlap (share of its sampled points
    /// that a keyframe sees within tracking.max_distance) with every keyframe is below this.
    /// Measured (tum_fr3_teddy_48, each frame aligned from its tracked pose to a keyframe
    /// that tracking had used): at overlaps of 0.82 to 0.98 the alignment agrees with
    /// tracking within 0.8 mm; below 0.8 its error grows to 1-9 mm (0.76-0.72). So a
    /// keyframe is made while the best one still overlaps by 0.85.
    pub overlap: f64,
    /// The frame re-anchors to another keyframe than its anchor (a revisit) when that one's
    /// overlap beats the anchor's by more than this.
    pub switch_margin: f64,
    /// Align to the anchor again every this many frames (0: only on a revisit or a new
    /// keyframe). Measured: aligning every frame (fused with tracking) costs one alignment
    /// per frame and lowers no ATE (tum_fr1_xyz_37 0.0055 -> 0.0065 m), so off by default.
    pub realign_every: u32,
    /// Gauss-Newton iterations per pyramid level of an alignment to a keyframe, finest first
    /// (as tracking.iterations); levels beyond maps.levels or this list are not used.
    pub iterations: Vec<u32>,
    /// An alignment is refused when it moves the tracked pose by more than this, in metres
    /// (and in radians of rotation): beyond tracking.max_distance no pair could have moved so far.
    pub max_correction: f64,
    /// Sample every this many pixels, in x and y, of the current depth for the overlap.
    pub stride: u32,
    /// Levenberg-Marquardt iterations of the pose graph per optimisation.
    pub graph_iterations: u32,
    /// Scale of the pose graph's Cauchy kernel, in sigmas of an edge's information.
    pub robust_scale: f64,
    /// After a run of lost frames, try to re-anchor to a keyframe for this many frames before
    /// the model starts anew (tracking.reinit_after applies when there is no keyframe).
    pub relocate_for: u32,
}

impl Default for KeyframesConfig {
    fn default() -> Self {
        KeyframesConfig {
            enabled: true,
            max_keyframes: 64,
            overlap: 0.85,
            switch_margin: 0.1,
            realign_every: 0,
            iterations: vec![10, 5, 4],
            max_correction: 0.1,
            stride: 16,
            graph_iterations: 10,
            robust_scale: 3.0,
            relocate_for: 300,
        }
    }
}

impl KeyframesConfig {
    /// Checks the values' ranges.
    fn validate(&self) -> Result<()> {
        let bad =
            |key: &str, want: &str| Err(Error::input(format!("config {key}: expected {want}")));
        if !(2..=1024).contains(&self.max_keyframes) {
            return bad("keyframes.max_keyframes", "2..1024 keyframes");
        }
        if !(0.0..=1.0).contains(&self.overlap) || !(0.0..=1.0).contains(&self.switch_margin) {
            return bad("keyframes.overlap / switch_margin", "shares in 0..1");
        }
        if self.iterations.is_empty()
            || self.iterations.len() > 6
            || self.iterations.iter().any(|&n| n > MAX_ITERATIONS)
        {
            return bad(
                "keyframes.iterations",
                &format!("1 to 6 iteration counts (0..{MAX_ITERATIONS}), finest level first"),
            );
        }
        if !positive(self.max_correction) || !(1..=64).contains(&self.stride) {
            return bad(
                "keyframes.max_correction / stride",
                "a positive distance in metres and a stride of 1..64 pixels",
            );
        }
        if self.graph_iterations > 1000 || !positive(self.robust_scale) {
            return bad(
                "keyframes.graph_iterations / robust_scale",
                "0..1000 iterations and a positive scale",
            );
        }
        Ok(())
    }
}

/// Stage 5, `accumulate`: eq. 1, the temporal merge of the depth and intensity.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AccumulateConfig {
    /// Eq. 1's delta, in metres: a new depth further than this from the warped one replaces it.
    pub delta: f32,
    /// Eq. 1's weight of the new depth (and intensity) in the blend, 0..1.
    pub blend: f32,
}

impl Default for AccumulateConfig {
    fn default() -> Self {
        AccumulateConfig {
            delta: 0.05,
            blend: 0.2,
        }
    }
}

/// Stage 8, `objects`: how the virtual objects are shaded (eq. 3-4, mirror, glass).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectsConfig {
    /// Default linear RGB colour (K_d = K_a) of an object that gives none.
    pub colour: [f32; 3],
    /// Specular coefficient K_s (times white), >= 0.
    pub ks: f32,
    /// Phong exponent, > 0.
    pub shininess: f32,
    /// Index of refraction of `glass`, > 0.
    pub ior: f32,
    /// Mirror and glass look the box up where the ray meets its stored distances (distance
    /// impostors); false: by direction only, as the paper.
    pub parallax: bool,
    /// V_n: a light is visible from the box centre when the stored distance in its direction
    /// is within this of the light's distance, in metres.
    pub visibility_tolerance: f32,
}

impl Default for ObjectsConfig {
    fn default() -> Self {
        ObjectsConfig {
            colour: [0.8, 0.8, 0.8],
            ks: 0.5,
            shininess: 32.0,
            ior: 1.5,
            parallax: true,
            visibility_tolerance: 0.1,
        }
    }
}

/// Stage 9, `shadows`: the objects' soft shadows on the real surfaces.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ShadowsConfig {
    /// The darkest factor a fully blocked pixel gets, in 0..1 (1: no shadows).
    pub floor: f32,
    /// Cull lights per 16x16 tile by the objects' bounds (false: brute force, same bytes).
    pub cull: bool,
}

impl Default for ShadowsConfig {
    fn default() -> Self {
        ShadowsConfig {
            floor: 0.35,
            cull: true,
        }
    }
}

/// How views are laid out in `stereo/%06d.png`.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    #[default]
    SideBySide,
    TopBottom,
    PerView,
    Interleaved,
    Anaglyph,
}

/// Stage 11, `views`: n views centred on the camera (DESIGN.md, Views).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ViewsConfig {
    /// Number of views, 1..16 (1 skips the stage).
    pub count: u32,
    /// Distance between neighbouring views along the camera's x, metres, >= 0.
    pub baseline: f32,
    pub layout: Layout,
    /// No mesh triangle spans a depth jump of more than this share of its nearest depth.
    pub jump: f32,
    /// `interleaved`: view offset per row (a slanted lenticular or barrier panel).
    pub slant: f32,
    /// `interleaved`: choose the view per colour sub-pixel rather than per pixel.
    pub subpixel: bool,
}

impl Default for ViewsConfig {
    fn default() -> Self {
        ViewsConfig {
            count: 2,
            baseline: 0.064,
            layout: Layout::SideBySide,
            jump: 0.05,
            slant: 0.0,
            subpixel: false,
        }
    }
}

/// The most views.
pub const MAX_VIEWS: u32 = 16;

/// How a presented recording is paced (`present.pace`).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Pace {
    /// A recording is shown no faster than its timestamps (a live sensor as frames come).
    #[default]
    Recorded,
    /// Never wait: frames are shown as fast as they are processed.
    Asap,
}

/// The presenter: the window that shows the views when a display is there (`--present`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PresentConfig {
    pub pace: Pace,
    /// Seconds the window keeps showing the last frame after the outputs are written
    /// (report.json complete), before the run ends; a closed window or SIGINT/SIGTERM ends
    /// it sooner, with exit 0. 0: the run ends with its outputs; inf: until the window is
    /// closed or a signal comes.
    pub linger: f64,
}

impl Default for PresentConfig {
    fn default() -> Self {
        PresentConfig {
            pace: Pace::Recorded,
            linger: 0.0,
        }
    }
}

/// Output settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Write `depth/%06d.png` (raw and filtered depth, false colour).
    pub depth_png: bool,
    /// Far end of the false-colour depth scale, in metres.
    pub depth_png_max: f32,
    /// Write `composite/%06d.png` (the augmented camera image, sRGB).
    pub composite_png: bool,
    /// Write the views' layout (`stereo/%06d.png`, or `views/%06d_%d.png` for `per-view`).
    pub stereo_png: bool,
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            depth_png: true,
            depth_png_max: 5.0,
            composite_png: true,
            stereo_png: true,
        }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub source: SourceConfig,
    pub synthetic: SyntheticConfig,
    pub bilateral: BilateralConfig,
    pub maps: MapsConfig,
    pub tracking: TrackingConfig,
    pub keyframes: KeyframesConfig,
    pub accumulate: AccumulateConfig,
    pub envbox: EnvboxConfig,
    pub lights: LightsConfig,
    pub poses: PosesConfig,
    pub objects: ObjectsConfig,
    pub shadows: ShadowsConfig,
    pub views: ViewsConfig,
    pub present: PresentConfig,
    pub output: OutputConfig,
    /// The `[[object]]` tables; none given means the default object (DESIGN.md, Interface).
    #[serde(rename = "object", skip_serializing_if = "Vec::is_empty")]
    pub object_list: Vec<VirtualObject>,
}

/// The most Gauss-Newton iterations of one pyramid level.
pub const MAX_ITERATIONS: u32 = 100;
/// The most frames of the synthetic room (about 55 minutes at 30 Hz; its ground truth is
/// computed up front).
pub const MAX_SYNTHETIC_FRAMES: usize = 100_000;

impl Config {
    /// Parses the text of a TOML config file (`path` only names it in errors); absent keys
    /// keep their defaults. Like [`Config::set`], it does not check the values' ranges, so that
    /// later `--set`s can still change values that must agree (`maps.levels` and
    /// `tracking.iterations`): call [`Config::validate`] once all are in. The CLI reads the
    /// file with `io::files::read_text`: regular files only, of at most 1 MiB.
    pub fn from_toml(text: &str, path: &std::path::Path) -> Result<Config> {
        let config: Config = toml::from_str(text).map_err(|e| {
            Error::file(
                path,
                format!("not a valid config: {}", one_line(&e.to_string())),
            )
        })?;
        Ok(config)
    }

    /// Applies `section.key=value` (the value parsed as TOML, else taken as a string).
    pub fn set(&mut self, assignment: &str) -> Result<()> {
        let (path, value) = assignment.split_once('=').ok_or_else(|| {
            Error::input(format!("--set {assignment}: expected section.key=value"))
        })?;
        let (section, key) = path.trim().split_once('.').ok_or_else(|| {
            Error::input(format!("--set {assignment}: expected section.key=value"))
        })?;
        let value = value.trim();
        let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_string()));
        let mut table =
            toml::Table::try_from(&*self).map_err(|e| Error::Internal(e.to_string()))?;
        let sect = table
            .get_mut(section)
            .and_then(|s| s.as_table_mut())
            .ok_or_else(|| {
                Error::input(format!("--set {assignment}: no config section [{section}]"))
            })?;
        let old = sect.get(key).ok_or_else(|| {
            Error::input(format!(
                "--set {assignment}: section [{section}] has no key '{key}'"
            ))
        })?;
        let parsed = match (old, parsed) {
            // An integer where a float is expected is fine: `--set bilateral.sigma_space=4`.
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (_, p) => p,
        };
        if old.type_str() != parsed.type_str() {
            return Err(Error::input(format!(
                "--set {assignment}: {section}.{key} expects a {}, got a {}",
                old.type_str(),
                parsed.type_str()
            )));
        }
        sect.insert(key.to_string(), parsed);
        let new: Config = table.try_into().map_err(|e: toml::de::Error| {
            Error::input(format!("--set {assignment}: {}", one_line(&e.to_string())))
        })?;
        *self = new;
        Ok(())
    }

    /// Checks every value's range; errors name the key and what is expected.
    pub fn validate(&self) -> Result<()> {
        let bad =
            |key: &str, want: &str| Err(Error::input(format!("config {key}: expected {want}")));
        if !positive(self.source.depth_scale) {
            return bad("source.depth_scale", "a positive number of units per metre");
        }
        if !nonnegative(self.source.max_pair_dt) {
            return bad("source.max_pair_dt", "seconds >= 0");
        }
        let d = &self.source.colour_distortion;
        if !(d.is_empty() || d.len() == 5) || d.iter().any(|v| !(-100.0..=100.0).contains(v)) {
            return bad(
                "source.colour_distortion",
                "[] or five numbers [k1, k2, p1, p2, k3], each within -100..100",
            );
        }
        if self.bilateral.radius > 8 {
            return bad("bilateral.radius", "a radius of 0 to 8 pixels");
        }
        if !positive(self.bilateral.sigma_space as f64)
            || !positive(self.bilateral.sigma_range as f64)
        {
            return bad("bilateral.sigma_space / sigma_range", "positive sigmas");
        }
        if !(1..=6).contains(&self.maps.levels)
            || !positive(self.maps.sigma_range as f64)
            || !(1..=8).contains(&self.maps.normal_step)
        {
            return bad(
                "maps.levels / sigma_range / normal_step",
                "1 to 6 levels, a positive sigma in metres, a step of 1 to 8 pixels",
            );
        }
        let t = &self.tracking;
        if t.iterations.len() != self.maps.levels as usize
            || t.iterations.iter().any(|&n| n > MAX_ITERATIONS)
        {
            return bad(
                "tracking.iterations",
                &format!("one iteration count (0..{MAX_ITERATIONS}) per maps level, finest first"),
            );
        }
        let angle_ok = positive(t.max_angle_deg as f64) && t.max_angle_deg <= 180.0;
        if !positive(t.max_distance as f64) || !angle_ok || !positive(t.huber_k as f64) {
            return bad(
                "tracking.max_distance / max_angle_deg / huber_k",
                "positive metres and 0..180 degrees",
            );
        }
        if !nonnegative(t.photometric_weight as f64) || !positive(t.photometric_huber as f64) {
            return bad(
                "tracking.photometric_weight / photometric_huber",
                "a weight >= 0 and a positive threshold",
            );
        }
        if !(nonnegative(t.depth_min as f64)
            && t.depth_max > t.depth_min
            && t.depth_max.is_finite())
        {
            return bad(
                "tracking.depth_min / depth_max",
                "0 <= depth_min < depth_max metres",
            );
        }
        if !nonnegative(t.min_update)
            || !(0.0..=1.0).contains(&t.min_inlier_share)
            || !(positive(t.max_condition - 1.0))
        {
            return bad(
                "tracking.min_update / min_inlier_share / max_condition",
                "an update >= 0, a share in 0..1, a condition > 1",
            );
        }
        if !positive(t.max_signal_condition - 1.0) {
            return bad("tracking.max_signal_condition", "a condition > 1");
        }
        if t.check_signal_above.is_nan() || t.check_signal_above < 1.0 {
            return bad("tracking.check_signal_above", "a condition >= 1");
        }
        self.keyframes.validate()?;
        if !positive(self.accumulate.delta as f64) || !(0.0..=1.0).contains(&self.accumulate.blend)
        {
            return bad(
                "accumulate.delta / blend",
                "a positive distance in metres and a blend in 0..1",
            );
        }
        let s = &self.synthetic;
        let frames_ok = (1..=MAX_SYNTHETIC_FRAMES).contains(&s.frames);
        if !frames_ok || s.width < 16 || s.height < 16 || s.width > 4096 || s.height > 4096 {
            return bad(
                "synthetic.frames / width / height",
                &format!("1..{MAX_SYNTHETIC_FRAMES} frames and 16..4096 pixels"),
            );
        }
        let e = &self.envbox;
        if e.face_size < 10 || e.face_size > 1024 {
            return bad("envbox.face_size", "10..1024 texels");
        }
        if !nonnegative(e.alpha as f64) || e.beta <= e.alpha || !e.beta.is_finite() {
            return bad("envbox.alpha / beta", "0 <= alpha < beta, in metres");
        }
        let l = &self.lights;
        if l.cell == 0 || e.face_size % l.cell != 0 {
            return bad(
                "lights.cell",
                &format!(
                    "a cell side that divides envbox.face_size = {}",
                    e.face_size
                ),
            );
        }
        if !(0.0..=1.0).contains(&l.min_value)
            || !(0.0..=1.0).contains(&l.max_saturation)
            || !(0.0..=1.0).contains(&l.phi)
        {
            return bad("lights.min_value / max_saturation / phi", "values in 0..1");
        }
        if !nonnegative(l.min_distance as f64) || l.max_lights == 0 {
            return bad(
                "lights.min_distance / max_lights",
                "a distance >= 0 m and at least 1 light",
            );
        }
        for o in &self.object_list {
            if !object_radius(o.radius) || !o.centre.iter().all(|&c| object_coordinate(c)) {
                return bad(
                    "object",
                    "a centre within 1e9 m of the origin and a positive radius of at most 1e9 m",
                );
            }
            if let Some(c) = o
                .colour
                .filter(|c| !c.iter().all(|v| (0.0..=1.0).contains(v)))
            {
                return bad(
                    "object.colour",
                    &format!("three linear RGB values in 0..1, got {c:?}"),
                );
            }
        }
        let ob = &self.objects;
        if !ob.colour.iter().all(|v| (0.0..=1.0).contains(v)) {
            return bad("objects.colour", "three linear RGB values in 0..1");
        }
        if !nonnegative(ob.ks as f64) {
            return bad("objects.ks", "a specular coefficient >= 0");
        }
        if !positive(ob.shininess as f64) || !positive(ob.ior as f64) {
            return bad(
                "objects.shininess / ior",
                "a Phong exponent > 0 and an index of refraction > 0",
            );
        }
        if !positive(ob.visibility_tolerance as f64) {
            return bad(
                "objects.visibility_tolerance",
                "a positive distance in metres",
            );
        }
        if !(0.0..=1.0).contains(&self.shadows.floor) {
            return bad("shadows.floor", "a factor in 0..1");
        }
        let v = &self.views;
        if !(1..=MAX_VIEWS).contains(&v.count) {
            return bad(
                "views.count",
                &format!("1..{MAX_VIEWS} views, got {}", v.count),
            );
        }
        if !nonnegative(v.baseline as f64) {
            return bad(
                "views.baseline",
                &format!("a baseline >= 0 m, got {}", v.baseline),
            );
        }
        if v.layout == Layout::Anaglyph && v.count != 2 {
            return bad(
                "views.layout",
                &format!("2 views for anaglyph, got views.count = {}", v.count),
            );
        }
        if !positive(v.jump as f64) {
            return bad(
                "views.jump",
                &format!("a positive share of depth, got {}", v.jump),
            );
        }
        if !v.slant.is_finite() {
            return bad("views.slant", "a finite number of views per row");
        }
        let linger = self.present.linger;
        if linger.is_nan() || linger < 0.0 {
            return bad(
                "present.linger",
                "seconds >= 0 (inf: until the window closes)",
            );
        }
        if !positive(self.output.depth_png_max as f64) {
            return bad("output.depth_png_max", "a positive distance in metres");
        }
        Ok(())
    }

    /// The effective configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

/// Whether `x` is a finite number > 0 (false for NaN).
fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// Whether `x` is a finite number >= 0 (false for NaN).
fn nonnegative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
