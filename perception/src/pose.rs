//! Object pose (x, y, heading) from the two object markers.

use crate::calibration::{Calibration, MapError};
use crate::config::PoseConfig;
use crate::tracker::{MarkerGeometry, MarkerStatus, Observation};
use nalgebra::{Matrix2, SMatrix, Vector2};

/// Where the object's two markers are, in the object frame (plain input; the
/// caller maps it from the object description).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectMarkers {
    /// Centre of marker A (`object_a` colour) in the object frame (x, y), m.
    pub a: [f64; 2],
    /// Centre of marker B (`object_b` colour) in the object frame (x, y), m.
    pub b: [f64; 2],
    /// Marker radius, m.
    pub radius: f64,
    /// Height of the markers' plane above the table (the object's top face), m.
    pub height: f64,
}

impl ObjectMarkers {
    /// The markers' geometry for [`crate::Tracker::set_object_marker_geometry`].
    pub fn geometry(&self) -> MarkerGeometry {
        MarkerGeometry { radius: self.radius, height: self.height }
    }

    /// Checks the values: finite, markers ≥ 1 cm apart, radius in (0, 0.1) m,
    /// height in [0, 1) m.
    pub fn validate(&self) -> Result<(), MarkersError> {
        let v = |field: &'static str, value: f64, ok: bool, allowed: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(MarkersError { field, value, allowed })
            }
        };
        for (field, x) in [("a[0]", self.a[0]), ("a[1]", self.a[1]), ("b[0]", self.b[0]), ("b[1]", self.b[1])] {
            v(field, x, x.abs() < 1.0, "finite, |v| < 1 m")?;
        }
        let d = ((self.b[0] - self.a[0]).powi(2) + (self.b[1] - self.a[1]).powi(2)).sqrt();
        v("|b - a|", d, d >= 0.01, ">= 0.01 m")?;
        v("radius", self.radius, self.radius > 0.0 && self.radius < 0.1, "in (0, 0.1) m")?;
        v("height", self.height, self.height >= 0.0 && self.height < 1.0, "in [0, 1) m")?;
        Ok(())
    }
}

/// An invalid [`ObjectMarkers`] value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("object markers {field} = {value}: must be {allowed}")]
pub struct MarkersError {
    /// The field, e.g. `radius`.
    pub field: &'static str,
    /// The value.
    pub value: f64,
    /// The allowed range in words.
    pub allowed: &'static str,
}

/// Which object marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// Marker A.
    A,
    /// Marker B.
    B,
}

/// Why no pose was produced.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// A marker's observation is not `Ok`.
    #[error("object marker {which:?}: {}", .status.name())]
    Marker {
        /// Which marker.
        which: Marker,
        /// Its status.
        status: MarkerStatus,
    },
    /// A marker's centroid could not be mapped to the markers' plane.
    #[error("object marker {which:?}: {error}")]
    Map {
        /// Which marker.
        which: Marker,
        /// The mapping error.
        error: MapError,
    },
    /// The measured marker distance disagrees with the known one: a wrong blob.
    #[error("object marker distance = {measured:.4} m: expected {expected:.4} m +- {tolerance:.4}")]
    Distance {
        /// Measured distance, m.
        measured: f64,
        /// Known distance, m.
        expected: f64,
        /// Largest accepted difference, m.
        tolerance: f64,
    },
}

/// A measured object pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPose {
    /// x (m), y (m), heading (rad, in (−π, π]) of the object frame in `world`.
    pub pose: [f64; 3],
    /// Standard deviations of x, y (m) and heading (rad).
    pub std: [f64; 3],
    /// The markers' positions in `world` (x, y), m: `[a, b]`.
    pub markers_world: [[f64; 2]; 2],
    /// Confidence 0..1: the smaller of the two markers' confidences.
    pub confidence: f64,
}

/// Estimates the object pose from an [`Observation`] and a [`Calibration`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPoseEstimator {
    markers: ObjectMarkers,
    cfg: PoseConfig,
}

fn wrap(a: f64) -> f64 {
    let mut a = a % core::f64::consts::TAU;
    if a > core::f64::consts::PI {
        a -= core::f64::consts::TAU;
    } else if a <= -core::f64::consts::PI {
        a += core::f64::consts::TAU;
    }
    a
}

impl ObjectPoseEstimator {
    /// An estimator for an object's markers.
    pub fn new(markers: ObjectMarkers, cfg: PoseConfig) -> Result<ObjectPoseEstimator, MarkersError> {
        markers.validate()?;
        Ok(ObjectPoseEstimator { markers, cfg })
    }

    /// The markers this estimator uses.
    pub fn markers(&self) -> &ObjectMarkers {
        &self.markers
    }

    /// The pose whose markers lie at `pa`, `pb` (world x, y): heading from the
    /// direction a → b, position from the least-squares fit of both markers.
    pub fn pose_from_points(&self, pa: [f64; 2], pb: [f64; 2]) -> [f64; 3] {
        let m = &self.markers;
        let e = [m.b[0] - m.a[0], m.b[1] - m.a[1]];
        let d = [pb[0] - pa[0], pb[1] - pa[1]];
        let th = wrap(d[1].atan2(d[0]) - e[1].atan2(e[0]));
        let (s, c) = th.sin_cos();
        let mid = [(m.a[0] + m.b[0]) / 2.0, (m.a[1] + m.b[1]) / 2.0];
        let x = (pa[0] + pb[0]) / 2.0 - (c * mid[0] - s * mid[1]);
        let y = (pa[1] + pb[1]) / 2.0 - (s * mid[0] + c * mid[1]);
        [x, y, th]
    }

    /// The pose from an observation. Uses fixed-size storage only.
    pub fn estimate(&self, obs: &Observation, cal: &Calibration) -> Result<ObjectPose, PoseError> {
        let m = &self.markers;
        for (which, o) in [(Marker::A, &obs.object_a), (Marker::B, &obs.object_b)] {
            if !o.is_valid() {
                return Err(PoseError::Marker { which, status: o.status });
            }
        }
        let map = |which: Marker, px: [f64; 2]| -> Result<([f64; 2], Matrix2<f64>), PoseError> {
            let p = cal.image_to_plane(px, m.height).map_err(|error| PoseError::Map { which, error })?;
            let j = cal.image_to_plane_jacobian(px, m.height).map_err(|error| PoseError::Map { which, error })?;
            Ok((p, j))
        };
        let (pa, ja) = map(Marker::A, obs.object_a.centroid)?;
        let (pb, jb) = map(Marker::B, obs.object_b.centroid)?;
        let expected = ((m.b[0] - m.a[0]).powi(2) + (m.b[1] - m.a[1]).powi(2)).sqrt();
        let d = [pb[0] - pa[0], pb[1] - pa[1]];
        let measured = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if (measured - expected).abs() > self.cfg.max_distance_error {
            return Err(PoseError::Distance { measured, expected, tolerance: self.cfg.max_distance_error });
        }
        let pose = self.pose_from_points(pa, pb);
        // Uncertainty: centroid noise through the local mapping, plus the
        // calibration residual, propagated through the pose function.
        let sp2 = self.cfg.centroid_sigma_px.powi(2);
        let sc2 = cal.residuals.rms_m.powi(2) / 2.0;
        let cov_a = ja * ja.transpose() * sp2 + Matrix2::identity() * sc2;
        let cov_b = jb * jb.transpose() * sp2 + Matrix2::identity() * sc2;
        let dd = d[0] * d[0] + d[1] * d[1];
        let dth_db = Vector2::new(-d[1] / dd, d[0] / dd);
        let (s, c) = pose[2].sin_cos();
        let mid = [(m.a[0] + m.b[0]) / 2.0, (m.a[1] + m.b[1]) / 2.0];
        let rdm = Vector2::new(-s * mid[0] - c * mid[1], c * mid[0] - s * mid[1]);
        let mut j = SMatrix::<f64, 3, 4>::zeros();
        let half = Matrix2::identity() * 0.5;
        let dc_da = half + rdm * dth_db.transpose(); // dθ/dpa = −dθ/dpb
        let dc_db = half - rdm * dth_db.transpose();
        j.fixed_view_mut::<2, 2>(0, 0).copy_from(&dc_da);
        j.fixed_view_mut::<2, 2>(0, 2).copy_from(&dc_db);
        j[(2, 0)] = -dth_db[0];
        j[(2, 1)] = -dth_db[1];
        j[(2, 2)] = dth_db[0];
        j[(2, 3)] = dth_db[1];
        let mut cov_in = SMatrix::<f64, 4, 4>::zeros();
        cov_in.fixed_view_mut::<2, 2>(0, 0).copy_from(&cov_a);
        cov_in.fixed_view_mut::<2, 2>(2, 2).copy_from(&cov_b);
        let cov = j * cov_in * j.transpose();
        Ok(ObjectPose {
            pose,
            std: [cov[(0, 0)].sqrt(), cov[(1, 1)].sqrt(), cov[(2, 2)].sqrt()],
            markers_world: [pa, pb],
            confidence: obs.object_a.confidence.min(obs.object_b.confidence),
        })
    }
}
