//! One Rust twin per `glsl/common/*.glsl` include, under the same name: push-constant blocks,
//! shared structs and the helpers the CPU references and the stages compute alike. Every
//! `#[repr(C)]` block here matches its GLSL block member for member.

pub mod accumulate;
pub mod bilateral;
pub mod camera;
pub mod colour;
pub mod composite;
pub mod depth_noise;
pub mod envbox;
pub mod envbox_params;
pub mod lights;
pub mod maps;
pub mod objects;
pub mod packing;
pub mod scene;
pub mod shadows;
pub mod source;
pub mod synthetic;
pub mod tracking;
pub mod views;
