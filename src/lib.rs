//! arlight: stereoscopic augmented reality with pseudo-realistic global illumination effects
//! (de Sorbier & Saito), as a headless Vulkan compute engine.

pub mod error;
pub mod gpu;
pub mod io;

pub use error::{Error, Result};
pub mod eval;
#[cfg(feature = "openni")]
pub mod openni;
