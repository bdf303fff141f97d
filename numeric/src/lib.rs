//! Small numeric helpers shared by every layer of the poke stack.
//!
//! - [`SplitMix64`]: the one pseudo-random generator of the project (runs
//!   repeat bit for bit from a seed).
//! - [`angles`]: angle wrapping in the poke conventions.
//! - [`vec2`]: plane vectors as `[f64; 2]`; [`polygon`]: point, segment and
//!   convex polygon distances.
//! - [`lm`]: a Levenberg–Marquardt least-squares solver (offline fits such
//!   as the camera calibration).

#![deny(missing_docs)]

pub mod angles;
pub mod polygon;
pub mod lm;
pub mod split_mix64;
pub mod vec2;

pub use angles::{angle_distance, wrap_2pi, wrap_angle, wrap_pi};
pub use polygon::{inside_convex, point_segment_distance, segment_polygon_distance, segments_cross};
pub use lm::{LmOptions, LmReport};
pub use split_mix64::SplitMix64;
