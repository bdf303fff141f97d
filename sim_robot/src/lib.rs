//! The simulated Hoap-3 / PA-10 hardware: joint servos and encoders, command
//! checking, rapier3d table physics and the camera. Pure algorithms, no IPC;
//! `main.rs` wires them to the contract.

pub mod arm_scene;
pub mod camera;
pub mod command;
pub mod demonstrator;
pub mod object;
pub mod servo;
pub mod world;
