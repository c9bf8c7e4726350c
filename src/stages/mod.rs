//! One module per stage (DESIGN.md's table); each owns its kernels and persistent resources
//! and records its dispatches into the frame under a profiler scope of its name.

pub mod accumulate;
pub mod bilateral;
pub mod composite;
pub mod envbox;
pub mod keyframes;
pub mod lights;
pub mod maps;
pub mod objects;
pub mod shadows;
pub mod source;
pub mod tracking;
pub mod views;
