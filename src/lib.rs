//! arlight: stereoscopic augmented reality with pseudo-realistic global illumination effects
//! (de Sorbier & Saito), as a headless Vulkan compute engine.

pub mod abi;
pub mod camera;
pub mod capture;
pub mod config;
pub mod cpu;
pub mod error;
pub mod eval;
pub mod frame;
pub mod gpu;
pub mod io;
#[cfg(feature = "openni")]
pub mod openni;
pub mod pose;
pub mod present;
pub mod report;
pub mod run;
pub mod stages;

pub use error::{Error, Result};
