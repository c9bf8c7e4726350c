//! Plain-Rust references of every kernel, with the same names as `stages/`, used by tests.

pub mod accumulate;
pub mod bilateral;
pub mod colour;
pub mod composite;
pub mod envbox;
pub mod lights;
pub mod maps;
pub mod objects;
pub mod shadows;
pub mod source;
pub mod tracking;
pub mod views;
