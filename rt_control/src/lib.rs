//! The controller process's algorithms above the kinematics
//! (`poke_kinematics`): pure, fixed-size storage, no IPC; `main.rs` wires
//! them to the contract and runs the 1 kHz loop.
//!
//! - [`poke_executor`]: the poke primitive as a state machine ([`PokeExecutor`]).
//! - [`goal_validation`]: [`validate_goal`] for `PusherGoal`s.

#![warn(missing_docs)]

pub mod goal_validation;
pub mod poke_executor;

#[cfg(test)]
mod closed_loop_tests;
#[cfg(test)]
mod test_support;

pub use goal_validation::{validate_goal, GoalError};
pub use poke_executor::{validate_poke, PokeError, PokeExecutor, PokeStep, MAX_PUSH_LENGTH};
