//! The lengths of the poke geometry ([`PokeGeometryConfig`]).

use crate::geometry_error::GeometryError;
use crate::poke_geometry::MAX_PUSH_LENGTH;
use serde::{Deserialize, Serialize};

/// Lengths of the poke geometry, m (a TOML table; every key optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PokeGeometryConfig {
    /// Pusher travel from the start to the nominal contact (inward pushes), m.
    pub gap: f64,
    /// Pusher travel after the nominal contact, m.
    pub travel_after_contact: f64,
    /// Least distance between the pusher's surface and the object's boundary
    /// where the pusher descends, m.
    pub min_clearance: f64,
    /// Approach height above the object's top (capped by the tool's reach), m.
    pub approach_clearance: f64,
    /// The pusher passes over the object only if the approach height is at
    /// least this much above the object's top; otherwise it goes around, m.
    pub min_overhead: f64,
    /// Radius of the via circle beyond `circumradius + pusher radius`, m.
    pub via_margin: f64,
    /// Least distance between the pusher's surface and the object along the
    /// approach when it goes around the object, m.
    pub path_clearance: f64,
}

impl Default for PokeGeometryConfig {
    fn default() -> Self {
        PokeGeometryConfig {
            gap: 0.02,
            travel_after_contact: 0.03,
            // The perceived object and the commanded pusher disagree by up to
            // ~1 cm on the simulated PA-10 (its kinematic error has a 12 mm z
            // component that the camera calibration maps into x, y): a
            // pusher descending 4 mm beside the object landed on it.
            min_clearance: 0.012,
            approach_clearance: 0.025,
            min_overhead: 0.01,
            via_margin: 0.015,
            path_clearance: 0.004,
        }
    }
}

impl PokeGeometryConfig {
    /// Checks every field: all finite, `gap`, `travel_after_contact`,
    /// `approach_clearance` and `via_margin` > 0, the clearances >= 0, and
    /// `path_clearance < via_margin` (else no chord of the via circle clears).
    pub fn validate(&self) -> Result<(), GeometryError> {
        let positive = [
            ("gap", self.gap),
            ("travel_after_contact", self.travel_after_contact),
            ("approach_clearance", self.approach_clearance),
            ("via_margin", self.via_margin),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(GeometryError::Config { field, value, allowed: "finite and > 0 m" });
            }
        }
        let non_negative =
            [("min_clearance", self.min_clearance), ("min_overhead", self.min_overhead), ("path_clearance", self.path_clearance)];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(GeometryError::Config { field, value, allowed: "finite and >= 0 m" });
            }
        }
        if self.path_clearance >= self.via_margin {
            return Err(GeometryError::Config {
                field: "path_clearance",
                value: self.path_clearance,
                allowed: "< via_margin",
            });
        }
        if self.gap + self.travel_after_contact > MAX_PUSH_LENGTH {
            return Err(GeometryError::Config {
                field: "travel_after_contact",
                value: self.travel_after_contact,
                allowed: "gap + travel_after_contact <= 0.15 m",
            });
        }
        Ok(())
    }
}
