//! Kinematics of a robot description, in fixed-size storage (no heap in
//! anything the 1 kHz loop calls). The simulated hardware, perception, the
//! executives and the controller all use it; it links nothing above the
//! contract and the description.
//!
//! - [`kinematic_chain`]: forward kinematics, Jacobians, arm points of a
//!   description's DH chain with one tool ([`KinematicChain`]).
//! - [`pseudo_inverse`]: damped / exact pseudo-inverses of task Jacobians.
//! - [`task_controller`]: the velocity task controller ([`TaskController`]):
//!   tip position, cylinder axis in its null space, joint limits.
//! - [`polyline_trajectory`]: the tip trajectory of a polyline ([`PolylineTrajectory`]).
//! - [`push_travel`](mod@push_travel): how far a poke's push has gone after a time.
//! - [`companion_tip_map`](mod@companion_tip_map): where the other tools' tips
//!   are while one tool works.
//! - [`joint_error_estimate`]: the arm's kinematic error from vision ([`JointErrorEstimate`]).

#![warn(missing_docs)]

pub mod companion_tip_map;
pub mod joint_error_estimate;
pub mod kinematic_chain;
pub mod polyline_trajectory;
pub mod pseudo_inverse;
pub mod push_travel;
pub mod task_controller;

#[cfg(any(test, feature = "test-support"))]
pub mod test_support;

pub use companion_tip_map::{companion_tip_map, drive_tip, CompanionMapError};
pub use joint_error_estimate::{JointErrorConfig, JointErrorEstimate};
pub use kinematic_chain::{joint_vector, ArmPoints, ChainError, Jacobian3, JointVector, KinematicChain, TipPose, MAX_ARM_POINTS};
pub use polyline_trajectory::{PolylineTrajectory, TrajectoryError, ACCELERATION_TIME, MAX_POLYLINE_POINTS};
pub use pseudo_inverse::PseudoInverse;
pub use push_travel::push_travel;
pub use task_controller::{ControlOutput, ControllerDiagnostics, ControllerError, TaskController, TaskTarget};
