//! The Rust twin of `glsl/common/shadows.glsl`: the push constants of the shadows kernels and
//! the fixed point of the lights' weights, whose sums are exact integers (so that culling and
//! the order of the lights change no bit).

use bytemuck::{Pod, Zeroable};

use crate::abi::scene::{SceneLight, SceneObject, KIND_SPHERE};

/// `ShadowsPush::flags`: cast only the lights the tiles keep (else brute force).
pub const FLAG_CULL: u32 = 1;
/// `ShadowsPush::flags`: also write each pixel's (num, den).
pub const FLAG_SUMS: u32 = 2;
/// Pixels per side of a culling tile.
pub const TILE: u32 = 16;
/// The most extra rays of one light (`light_hits` keeps a bit per ray in a word).
pub const MAX_EXTRA_RAYS: u32 = 30;
/// The largest weight scale S (weights in 1/65536).
pub const MAX_WEIGHT_SCALE: u32 = 1 << 16;

/// The march of a ray that hits an object against the accumulated depth (`real_occluder` in
/// `glsl/common/shadows.glsl`, whose header gives the rule): samples every `MARCH_STEP` metres
/// from the surface point, at most `MARCH_MAX`.
pub const MARCH_STEP: f32 = 0.02;
/// See [`MARCH_STEP`]: samples beyond 10.24 m are not taken.
pub const MARCH_MAX: u32 = 512;

/// How far (m) behind the stored depth `d` a sample must lie to be solid: 1 cm + 0.004 d^2
/// (`march_bias` in shadows.glsl: over 3 sigma of the Kinect noise at 2 m and over the half-pixel
/// step of a surface seen at 80 degrees). In f32, as the kernel.
pub fn march_bias(d: f32) -> f32 {
    0.01 + 0.004 * d * d
}

/// Twin of `ShadowsPush` in `glsl/common/shadows.glsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ShadowsPush {
    /// Camera-to-world pose, column-major.
    pub t_wc: [f32; 16],
    /// fx, fy, cx, cy in pixels.
    pub intrinsics: [f32; 4],
    pub width: u32,
    pub height: u32,
    pub lights: u32,
    pub objects: u32,
    /// Of which the first `spheres` are spheres, the others cubes ([`sorted_objects`]).
    pub spheres: u32,
    /// Words of one tile's light mask: ceil(lights / 32), at least 1.
    pub words: u32,
    pub tiles_x: u32,
    /// R: the least common multiple of every light's ray count 1 + k.
    pub ray_lcm: u32,
    pub flags: u32,
    /// `[shadows] floor`.
    pub floor_factor: f32,
}

/// The lights' weights in fixed point, as the kernels sum them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FixedWeights {
    /// q_n = round(w_n S), w_n clamped to 0..1.
    pub weights: Vec<u32>,
    /// S, a power of two.
    pub scale: u32,
    /// R, the least common multiple of every light's 1 + k (1 without lights).
    pub ray_lcm: u32,
}

/// Texels (rgba32f) per light record ([`light_texels`]).
pub const TEXELS_PER_LIGHT: usize = 2;

/// `objects` as the kernels read them (`load_object` in shadows.glsl): per object its centre,
/// its colour, then (kind, material, box, flags) as float values.
pub fn object_texels(objects: &[SceneObject]) -> Vec<[f32; 4]> {
    objects
        .iter()
        .flat_map(|o| {
            [
                o.centre,
                o.colour,
                [o.kind, o.material, o.box_index, o.flags].map(|v| v as f32),
            ]
        })
        .collect()
}

/// `objects` in the order the kernels take them: the spheres, then the cubes (each in their
/// order), and the number of spheres.
pub fn sorted_objects(objects: &[SceneObject]) -> (Vec<SceneObject>, u32) {
    let (spheres, cubes): (Vec<SceneObject>, Vec<SceneObject>) =
        objects.iter().partition(|o| o.kind == KIND_SPHERE);
    let n = spheres.len() as u32;
    (spheres.into_iter().chain(cubes).collect(), n)
}

/// `lights` as the kernels read them (`load_light` in shadows.glsl), with their fixed-point
/// weights `q` ([`fixed_weights`]): per light its position and q_n (at most
/// [`MAX_WEIGHT_SCALE`], so exact as a float value), then its disc radius, its extra rays (as a
/// float value) and the cosine and sine of 2 pi / k (of 2 pi for no extra rays). What a pixel
/// reads of a light is in one or two gathers (the denominator's loop reads the first only).
pub fn light_texels(lights: &[SceneLight], q: &[u32]) -> Vec<[f32; 4]> {
    assert_eq!(lights.len(), q.len(), "one fixed-point weight per light");
    lights
        .iter()
        .zip(q)
        .flat_map(|(l, &q)| {
            let step = std::f64::consts::TAU / l.rays.max(1) as f64;
            [
                [l.position[0], l.position[1], l.position[2], q as f32],
                [
                    l.colour[3],
                    l.rays as f32,
                    step.cos() as f32,
                    step.sin() as f32,
                ],
            ]
        })
        .collect()
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// The fixed point of `lights`' weights: S is the largest power of two up to
/// [`MAX_WEIGHT_SCALE`] with R times the sum of every q_n below 2^32, so that the numerator
/// `sum hits_n (R / rays_n) q_n <= R sum q_n` fits a u32. `None` when even S = 1 does not (over
/// 2^32 / R lights; R is 26 for the ray counts 1, 2 and 13 that the weights give).
pub fn fixed_weights(lights: &[SceneLight]) -> Option<FixedWeights> {
    let mut lcm = 1u64;
    for l in lights {
        let rays = 1 + l.rays as u64;
        lcm = lcm / gcd(lcm, rays) * rays;
        if lcm > u32::MAX as u64 {
            return None;
        }
    }
    let quantise = |scale: u32| -> Vec<u32> {
        lights
            .iter()
            .map(|l| {
                let w = (l.position[3] as f64).clamp(0.0, 1.0);
                (w * scale as f64).round() as u32
            })
            .collect()
    };
    let mut scale = MAX_WEIGHT_SCALE;
    loop {
        let weights = quantise(scale);
        let total: u64 = weights.iter().map(|&q| q as u64).sum();
        if total * lcm <= u32::MAX as u64 {
            return Some(FixedWeights {
                weights,
                scale,
                ray_lcm: lcm as u32,
            });
        }
        if scale == 1 {
            return None;
        }
        scale /= 2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::abi::scene::extra_rays;

    fn light(w: f32) -> SceneLight {
        SceneLight {
            position: [0.0, 0.0, 0.0, w],
            rays: extra_rays(w as f64),
            ..Default::default()
        }
    }

    #[test]
    fn weights_fit_and_keep_their_ratio() {
        let lights: Vec<SceneLight> = [0.46, 0.6, 0.8, 1.0].map(light).to_vec();
        let f = fixed_weights(&lights).unwrap();
        // Ray counts 1, 2, 13, 13: R = 26.
        assert_eq!(f.ray_lcm, 26);
        assert_eq!(f.scale, MAX_WEIGHT_SCALE);
        assert_eq!(f.weights[3], 65536);
        assert_eq!(f.weights[0], (0.46f32 as f64 * 65536.0).round() as u32);
        // Many heavy lights: the scale halves until R sum q fits 32 bits.
        // (8000 lights of 13 rays: R = 13.)
        let many = vec![light(1.0); 8000];
        let f = fixed_weights(&many).unwrap();
        assert_eq!(f.ray_lcm, 13);
        assert!(f.scale < MAX_WEIGHT_SCALE);
        assert!(13 * 8000 * f.scale as u64 <= u32::MAX as u64);
        assert!(13 * 8000 * 2 * f.scale as u64 > u32::MAX as u64);
        assert_eq!(fixed_weights(&[]).unwrap().ray_lcm, 1);
    }
}
