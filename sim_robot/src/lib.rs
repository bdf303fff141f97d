//! The simulated Hoap-3 / PA-10 hardware: joint servos and encoders, rapier3d
//! table physics and the camera. Pure algorithms, no IPC; `main.rs` wires
//! them to the contract. Command checking and the command watchdog are the
//! hardware interface's (`poke_hardware`), shared with bridges to real robots.

pub mod arm_scene;
pub mod camera;
pub mod demonstrator;
pub mod object;
pub mod servo;
pub mod world;
