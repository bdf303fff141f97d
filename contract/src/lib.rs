//! The message contract of the poke process set.
//!
//! This crate is the only place where a message type ([`messages`]), a
//! service name ([`services`]), a service's quality-of-service settings
//! ([`qos`]) or a timing rule ([`timing`]) is defined. Every process of the set
//! (`sim_robot`, `rt_control`, `perception`, `learner`, the `poke` launcher)
//! and any bridge to the real robot depends on it. The human-readable
//! reference is `contract/CONTRACT.md`; it and this crate change together.
//!
//! Conventions, for every message:
//! - SI units: metres, radians, seconds, m/s, rad/s.
//! - `world` is the table frame: origin at the table centre on its surface,
//!   x away from the robot, y to the robot's left, z up.
//! - Every message starts with a [`Stamp`]: robot time in ns and a
//!   per-publisher sequence number (iceoryx2's header carries neither).
//! - Joint arrays have [`MAX_JOINTS`] slots; `n_joints` says how many are used.
//!   Unused slots are zero.

#![deny(missing_docs)]

pub mod domain;
pub mod messages;
pub mod qos;
pub mod services;
pub mod timing;

pub use domain::{leftovers, Domain, DomainError};
pub use messages::*;
pub use services::*;
pub use timing::TICK_NS;

/// Version of the wire contract. Every message's iceoryx2 type name is
/// `poke.v<CONTRACT_VERSION>.<Type>` ([`TYPE_NAME_PREFIX`]); CONTRACT.md
/// ("Type names and versions") says which changes require a new version.
pub const CONTRACT_VERSION: u32 = 1;

/// The prefix of every message's iceoryx2 type name, `poke.v1.`.
pub const TYPE_NAME_PREFIX: &str = "poke.v1.";

/// Largest number of joints any robot in the contract may have (the PA-10 has 7).
pub const MAX_JOINTS: usize = 7;

/// Largest number of points in one pusher polyline goal.
pub const MAX_WAYPOINTS: usize = 32;
