//! Why a poke geometry could not be planned ([`GeometryError`]).

use crate::poke_geometry::{MAX_PUSH_LENGTH, MAX_VIA};
use core::fmt;
use learner::FootprintError;

/// Why a poke geometry could not be planned (the candidate is then dropped).
#[derive(Debug, Clone, PartialEq)]
pub enum GeometryError {
    /// A configuration value is out of range.
    Config {
        /// The field of [`PokeGeometryConfig`] or of the setup.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The footprint is not usable.
    Footprint(FootprintError),
    /// A poke parameter or the pose is out of range or not finite.
    Input {
        /// `phi`, `alpha`, `pose[0]`, ..., `from[1]`.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The approach height is not above the push height.
    Heights {
        /// Approach height, m.
        approach: f64,
        /// Push height, m.
        push: f64,
    },
    /// The push would be longer than [`MAX_PUSH_LENGTH`] (a grazing angle needs
    /// a long run-up to keep the descent clear of the object).
    PushLength {
        /// The push length needed, m.
        value: f64,
    },
    /// A point of the poke lies outside the tool's reachable box.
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
    NoRoute {
        /// Via points the shortest route around needs.
        needed: usize,
    },
    /// Another tool's tip (on the same hand) would come too close to the object.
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

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GeometryError::Config { field, value, allowed } => write!(f, "poke_geometry.{field} = {value}: must be {allowed}"),
            GeometryError::Footprint(e) => write!(f, "poke geometry: {e}"),
            GeometryError::Input { field, value, allowed } => write!(f, "poke {field} = {value}: must be {allowed}"),
            GeometryError::Heights { approach, push } => write!(
                f,
                "approach height = {approach} m: must be above the push height {push} m (tool reach z max too low)"
            ),
            GeometryError::PushLength { value } => {
                write!(f, "push_length = {value} m: must be <= {MAX_PUSH_LENGTH} m (grazing angle)")
            }
            GeometryError::Unreachable { point, value, reach_min, reach_max } => write!(
                f,
                "{point} = [{:.4}, {:.4}] m: must be inside the tool's reach box x {:.3}..{:.3}, y {:.3}..{:.3} m",
                value[0], value[1], reach_min[0], reach_max[0], reach_min[1], reach_max[1]
            ),
            GeometryError::NoRoute { needed } => write!(
                f,
                "route around the object: {needed} via points needed inside the reach box: allowed at most {MAX_VIA}"
            ),
            GeometryError::Companion { point, tool, clearance, need } => write!(
                f,
                "{point}: the tip of tool {tool} (on the same hand) passes {:.1} mm from the object: must be >= {:.1} mm",
                clearance * 1e3,
                need * 1e3
            ),
        }
    }
}

impl std::error::Error for GeometryError {}
