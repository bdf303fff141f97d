//! Why a poke geometry could not be planned ([`GeometryError`]).

use crate::poke_geometry::{MAX_PUSH_LENGTH, MAX_VIA};
use learner::FootprintError;

/// Why a poke geometry could not be planned (the candidate is then dropped).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A configuration value is out of range.
    #[error("poke_geometry.{field} = {value}: must be {allowed}")]
    Config {
        /// The field of [`PokeGeometryConfig`] or of the setup.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The footprint is not usable.
    #[error("poke geometry: {0}")]
    Footprint(FootprintError),
    /// A poke parameter or the pose is out of range or not finite.
    #[error("poke {field} = {value}: must be {allowed}")]
    Input {
        /// `phi`, `alpha`, `pose[0]`, ..., `from[1]`.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The approach height is not above the push height.
    #[error("approach height = {approach} m: must be above the push height {push} m (tool reach z max too low)")]
    Heights {
        /// Approach height, m.
        approach: f64,
        /// Push height, m.
        push: f64,
    },
    /// The push would be longer than [`MAX_PUSH_LENGTH`] (a grazing angle needs
    /// a long run-up to keep the descent clear of the object).
    #[error("push_length = {value} m: must be <= {MAX_PUSH_LENGTH} m (grazing angle)")]
    PushLength {
        /// The push length needed, m.
        value: f64,
    },
    /// A point of the poke lies outside the tool's reachable box.
    #[error(
        "{point} = [{:.4}, {:.4}] m: must be inside the tool's reach box x {:.3}..{:.3}, y {:.3}..{:.3} m",
        .value[0], .value[1], .reach_min[0], .reach_max[0], .reach_min[1], .reach_max[1]
    )]
    Unreachable {
        /// `start`, `end` or `via`.
        point: &'static str,
        /// The point (x, y), m.
        value: [f64; 2],
        /// The box's lower corner (x, y), m.
        reach_min: [f64; 2],
        /// The box's upper corner (x, y), m.
        reach_max: [f64; 2],
    },
    /// No route around the object with at most [`MAX_VIA`] via points inside the reach box.
    #[error("route around the object: {needed} via points needed inside the reach box: allowed at most {MAX_VIA}")]
    NoRoute {
        /// Via points the shortest route around needs.
        needed: usize,
    },
    /// Another tool's tip (on the same hand) would come too close to the object.
    #[error(
        "{point}: the tip of tool {tool} (on the same hand) passes {:.1} mm from the object: must be >= {:.1} mm",
        .clearance * 1e3,
        .need * 1e3
    )]
    Companion {
        /// Where: `start` (the descent), `push`, or `route`.
        point: &'static str,
        /// Index of that tool.
        tool: usize,
        /// Its distance from the object's footprint where the check found
        /// it too close (not necessarily the least along the way), m.
        clearance: f64,
        /// The distance it needs, m.
        need: f64,
    },
}

