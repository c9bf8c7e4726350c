//! The Rust twin of `glsl/common/depth_noise.glsl` (and tracking's weight by it).

/// The Kinect v1's axial depth noise at depth `z` (Nguyen, Izadi & Lovell 2012), m. Twin of
/// `depth_sigma` in `glsl/common/depth_noise.glsl` (the synthetic room adds this noise).
pub fn depth_sigma(z: f32) -> f32 {
    0.0012 + 0.0019 * (z - 0.4) * (z - 0.4)
}

/// A point-to-plane row's weight with `tracking.depth_noise`: the inverse variance of the depth
/// noise at depth `z`, relative to 1 m. Twin of `depth_noise_weight` in the shader.
pub fn depth_noise_weight(z: f32) -> f32 {
    let s = depth_sigma(1.0) / depth_sigma(z);
    s * s
}
