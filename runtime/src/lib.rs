//! The process runtime shared by every process of the poke set: termination
//! signals, the heartbeat publisher, the monotonic and periodic clocks, the
//! latency histogram, the real-time setup of a loop's thread, and the clients of the controller's and the simulator's
//! services.
//!
//! The message types and service definitions themselves live in
//! `poke_contract`; this crate is the layer just above it.

#![deny(missing_docs)]

pub mod client;
pub mod deadline_schedule;
pub mod process;
pub mod realtime_setup;
pub mod time;
pub mod timing_statistics;
