//! The controller process's algorithms above the kinematics
//! (`poke_kinematics`): pure, fixed-size storage, no IPC; `main.rs` wires
//! them to the contract and runs the 1 kHz loop.
//!
//! - [`poke_executor`]: the poke primitive as a state machine ([`PokeExecutor`]).
//! - [`control_cycle`]: the whole 1 kHz cycle ([`ControlCycle`]): mode
//!   machine, goal and poke acceptance, vision offset, status and command.
//! - [`goal_validation`]: [`validate_goal`] for `PusherGoal`s.
//! - [`overrun_guard`]: the overrun policy ([`OverrunGuard`]).

#![warn(missing_docs)]

mod active_goal;
pub mod control_cycle;
pub mod cycle_event;
pub mod cycle_input;
pub mod cycle_output;
pub mod goal_validation;
pub mod overrun_guard;
pub mod poke_executor;
mod vision_servo;

#[cfg(test)]
mod closed_loop_tests;
#[cfg(test)]
mod control_cycle_tests;
#[cfg(test)]
mod test_support;

pub use control_cycle::{ControlCycle, CycleConfig, CycleError, STATUS_PERIOD};
pub use cycle_event::CycleEvent;
pub use cycle_input::CycleInput;
pub use cycle_output::{CycleCounters, CycleOutput, HardwareHealth};
pub use goal_validation::{validate_goal, GoalError};
pub use overrun_guard::{OverrunGuard, OVERRUN_RELEASE_CYCLES};
pub use poke_executor::{validate_poke, PokeError, PokeExecutor, PokeStep, MAX_PUSH_LENGTH};
