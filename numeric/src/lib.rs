//! Small numeric helpers shared by every layer of the poke stack.
//!
//! - [`SplitMix64`]: the one pseudo-random generator of the project (runs
//!   repeat bit for bit from a seed).
//! - [`angles`]: angle wrapping in the poke conventions.
//! - [`lm`]: a Levenberg–Marquardt least-squares solver (offline fits such
//!   as the camera calibration).

#![deny(missing_docs)]

pub mod angles;
pub mod lm;
pub mod split_mix64;

pub use angles::{angle_distance, wrap_2pi, wrap_angle, wrap_pi};
pub use lm::{LmOptions, LmReport};
pub use split_mix64::SplitMix64;
