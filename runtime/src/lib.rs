//! The process runtime shared by every process of the poke set: termination
//! signals, the heartbeat publisher, the monotonic and periodic clocks, the
//! latency histogram, and the clients of the controller's and the simulator's
//! services.
//!
//! The message types and service definitions themselves live in
//! `poke_contract`; this crate is the layer just above it.

#![deny(missing_docs)]

pub mod client;
pub mod process;
pub mod time;
