//! Poke planning: choosing the next poke from a response model's
//! predictions, and the planar geometry that turns a poke into a pusher
//! path.
//!
//! - [`Planner`]: the poke `(phi, alpha, push_length)` whose predicted
//!   motion best matches the desired one (the paper's inverse problem);
//! - [`PokeGeometry`] over a [`PokeSetup`]: where the pusher starts, pushes
//!   and ends, and the via points of its approach around the object
//!   ([`RouteCache`], [`grid_route`]);
//! - [`LocalCorrection`], [`ContactOffset`]: what a task learns from its own
//!   pokes (residuals of the model near them, the offset between the
//!   perceived object and the pusher);
//! - [`TaskDescription`] (`tasks/*.toml`), [`aim_point`] and [`PushWatch`]:
//!   where a task aims and when it ends a push early.
//!
//! Conventions of `phi`, `alpha` and the response are those of the
//! `learner` crate. Everything here is pure (no IPC).

#![deny(missing_docs)]

pub mod aim_point;
pub mod contact_offset;
pub mod geometry_error;
pub mod grid_route;
pub mod local_correction;
pub mod planner;
pub mod poke_geometry;
pub mod poke_geometry_config;
pub mod poke_setup;
pub mod push_watch;
mod route_around;
pub mod route_cache;
pub mod target_region;
pub mod task_description;

pub use aim_point::aim_point;
pub use contact_offset::{contact_onset_travel, ContactOffset, ContactOffsetConfig};
pub use geometry_error::GeometryError;
pub use grid_route::grid_route;
pub use local_correction::{Corrected, LocalCorrection, LocalCorrectionConfig, LocalCorrectionError};
pub use planner::{CostMode, PlanError, Planner, PlannerConfig, PlannerConfigError, PokeCandidate, PokePlan, MAX_STARTS};
pub use poke_geometry::{PokeGeometry, MAX_PUSH_LENGTH, MAX_VIA};
pub use poke_geometry_config::PokeGeometryConfig;
pub use poke_setup::PokeSetup;
pub use push_watch::{CutReason, PushWatch, WATCH_NOISE, WATCH_SLACK};
pub use route_cache::RouteCache;
pub use target_region::{inradius, TargetError, TargetRegion};
pub use task_description::{TaskDescription, TaskError, MAX_TASK_WAYPOINTS};

// A route to a parking point is sent as one `PusherGoal` polyline: the
// pusher's position, up to MAX_VIA via points and the target.
const _: () = assert!(MAX_VIA + 2 <= poke_contract::MAX_WAYPOINTS);
