//! Robot description, kinematics, the velocity task controller and the
//! trajectory generator. Pure algorithms with fixed-size storage, no IPC;
//! `main.rs` wires them to the contract and runs the 1 kHz loop.
//!
//! - [`kinematic_chain`]: forward kinematics, Jacobians, arm points of a
//!   description's DH chain with one tool ([`KinematicChain`]).
//! - [`task_controller`]: the velocity task controller ([`TaskController`]):
//!   tip position, cylinder axis in its null space, joint limits.
//! - [`polyline_trajectory`]: the tip trajectory of a polyline goal ([`PolylineTrajectory`]).
//! - [`poke_executor`]: the poke primitive as a state machine ([`PokeExecutor`]).
//! - [`control_cycle`]: the whole 1 kHz cycle ([`ControlCycle`]): mode
//!   machine, goal and poke acceptance, vision offset, status and command.
//! - [`goal_validation`]: [`validate_goal`] for `PusherGoal`s.
//! - [`pseudo_inverse`]: damped / exact pseudo-inverses of task Jacobians.

#![warn(missing_docs)]

mod active_goal;
pub mod companion_tip_map;
pub mod control_cycle;
pub mod cycle_event;
pub mod cycle_input;
pub mod cycle_output;
pub mod goal_validation;
pub mod joint_error_estimate;
pub mod kinematic_chain;
pub mod poke_executor;
pub mod polyline_trajectory;
pub mod pseudo_inverse;
pub mod task_controller;
mod vision_servo;

#[cfg(test)]
mod closed_loop_tests;
#[cfg(test)]
mod control_cycle_tests;
#[cfg(test)]
mod test_support;

pub use control_cycle::{ControlCycle, CycleConfig, CycleError, STALE_TICKS, STATUS_PERIOD};
pub use cycle_event::CycleEvent;
pub use cycle_input::CycleInput;
pub use cycle_output::{CycleCounters, CycleOutput, HardwareHealth};
pub use companion_tip_map::{companion_tip_map, drive_tip, CompanionMapError};
pub use goal_validation::{validate_goal, GoalError};
pub use joint_error_estimate::{JointErrorConfig, JointErrorEstimate};
pub use kinematic_chain::{
    joint_vector, ArmPoints, ChainError, Jacobian3, JointVector, KinematicChain, TipPose, MAX_ARM_POINTS, MAX_JOINTS,
};
pub use poke_executor::{push_travel, validate_poke, PokeError, PokeExecutor, PokeStep, MAX_PUSH_LENGTH};
pub use polyline_trajectory::{PolylineTrajectory, TrajectoryError, ACCELERATION_TIME, MAX_POLYLINE_POINTS};
pub use pseudo_inverse::PseudoInverse;
pub use task_controller::{ControlOutput, ControllerDiagnostics, ControllerError, TaskController, TaskTarget};
