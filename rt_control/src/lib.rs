//! Robot description, kinematics, the velocity task controller and the
//! trajectory generator. Pure algorithms with fixed-size storage, no IPC;
//! `main.rs` wires them to the contract and runs the 1 kHz loop.
