//! The pusher position: vision blended with kinematics by height above the
//! calibrated plane (the paper's continuous switch, Sec. III).
//!
//! On the calibrated plane (the pusher marker's plane while poking) vision is
//! trusted fully; above it the kinematics take over: the vision weight is 1 up
//! to `full_vision_below` above the plane, falls smoothly (smoothstep, C¹) and
//! is 0 from `zero_vision_above` on.

use crate::calibration::Calibration;
use crate::config::BlendConfig;
use crate::tracker::MarkerObservation;

/// A blended pusher position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PusherFix {
    /// Pusher tip position in `world`, m.
    pub position: [f64; 3],
    /// Weight of vision, 0 (kinematics only) .. 1 (vision only).
    pub vision_weight: f64,
    /// True if a valid marker observation entered the blend (weight > 0).
    pub vision_used: bool,
    /// The marker position vision measured (x, y in `world`), if any.
    pub vision_marker: Option<[f64; 2]>,
}

/// An invalid blend setting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("pusher blend {field} = {value}: must be {allowed}")]
pub struct BlendError {
    /// Field name.
    pub field: &'static str,
    /// The value.
    pub value: f64,
    /// The allowed range in words.
    pub allowed: &'static str,
}

/// The vision/kinematics blend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PusherBlend {
    full: f64,
    zero: f64,
    reference_height: f64,
}

impl PusherBlend {
    /// A blend around the calibrated plane z = `reference_height` (the
    /// calibration's `reference_height`: the pusher marker's plane).
    pub fn new(cfg: &BlendConfig, reference_height: f64) -> Result<PusherBlend, BlendError> {
        if !(cfg.full_vision_below.is_finite() && cfg.full_vision_below >= 0.0) {
            return Err(BlendError { field: "full_vision_below", value: cfg.full_vision_below, allowed: ">= 0 m" });
        }
        if !(cfg.zero_vision_above.is_finite() && cfg.zero_vision_above > cfg.full_vision_below) {
            return Err(BlendError { field: "zero_vision_above", value: cfg.zero_vision_above, allowed: "> full_vision_below" });
        }
        if !reference_height.is_finite() {
            return Err(BlendError { field: "reference_height", value: reference_height, allowed: "finite" });
        }
        Ok(PusherBlend { full: cfg.full_vision_below, zero: cfg.zero_vision_above, reference_height })
    }

    /// The calibrated plane's height, m.
    pub fn reference_height(&self) -> f64 {
        self.reference_height
    }

    /// Vision weight for the pusher marker at height `marker_z` (from the
    /// kinematics): 1 at or below `full_vision_below` above the plane, 0 at or
    /// above `zero_vision_above`, smoothstep between. NaN gives 0.
    pub fn weight(&self, marker_z: f64) -> f64 {
        let h = marker_z - self.reference_height;
        if !h.is_finite() {
            return 0.0;
        }
        if h <= self.full {
            return 1.0;
        }
        if h >= self.zero {
            return 0.0;
        }
        let s = (h - self.full) / (self.zero - self.full);
        1.0 - s * s * (3.0 - 2.0 * s)
    }

    /// Blends: `kin_tip` and `kin_marker` are the pusher tip and the marker
    /// centre from the kinematics; `vision_marker` the marker's (x, y) from
    /// vision. The kinematic tip is shifted by the weighted vision correction
    /// of the marker: `tip + w · (vision − kin_marker)` in x, y; z stays
    /// kinematic.
    pub fn blend(&self, kin_tip: [f64; 3], kin_marker: [f64; 3], vision_marker: Option<[f64; 2]>) -> PusherFix {
        let w = self.weight(kin_marker[2]);
        match vision_marker {
            Some(v) if w > 0.0 && v[0].is_finite() && v[1].is_finite() => PusherFix {
                position: [
                    kin_tip[0] + w * (v[0] - kin_marker[0]),
                    kin_tip[1] + w * (v[1] - kin_marker[1]),
                    kin_tip[2],
                ],
                vision_weight: w,
                vision_used: true,
                vision_marker: Some(v),
            },
            _ => PusherFix { position: kin_tip, vision_weight: 0.0, vision_used: false, vision_marker },
        }
    }

    /// Maps a pusher marker observation with the calibration (at the
    /// kinematic marker height, clamped into the calibration's valid heights)
    /// and blends. An invalid observation or a failed mapping gives kinematics only.
    pub fn estimate(&self, obs: &MarkerObservation, cal: &Calibration, kin_tip: [f64; 3], kin_marker: [f64; 3]) -> PusherFix {
        let vision = if obs.is_valid() {
            let r = cal.valid_heights();
            let z = kin_marker[2].clamp(r[0], r[1]);
            cal.image_to_plane(obs.centroid, z).ok()
        } else {
            None
        };
        self.blend(kin_tip, kin_marker, vision)
    }
}

/// [`poke_contract::PusherEstimate::height_parallax`]: how a marker position
/// mapped from the image at the kinematic marker height `marker_z` moves per
/// metre that the marker truly stands higher, for a camera centred at
/// `camera` (m, `world`), times the blend weight `weight`:
/// `weight * (mapped - camera)` in x, y over `camera.z - marker_z`. Zero if
/// the camera is not above the marker.
pub fn height_parallax(camera: [f64; 3], mapped: [f64; 2], marker_z: f64, weight: f64) -> [f64; 2] {
    let h = camera[2] - marker_z;
    if !(h > 1e-6 && h.is_finite()) {
        return [0.0; 2];
    }
    [weight * (mapped[0] - camera[0]) / h, weight * (mapped[1] - camera[1]) / h]
}
