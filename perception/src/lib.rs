//! Perception: camera frames to table poses.
//!
//! Pure algorithms, no IPC (`main.rs` wires them to the contract):
//! - [`Segmenter`]: colour classes (HSV boxes via a lookup table), runs,
//!   connected components, sub-pixel centroids, area and shape.
//! - [`Tracker`]: validates a frame ([`FrameError`]) and returns the two object
//!   markers and the pusher marker with a status and confidence each.
//! - [`Homography`] (normalized DLT + Levenberg–Marquardt) and [`Calibration`]
//!   (plane or projective camera, optional lens distortion, residuals, TOML).
//! - [`ObjectPoseEstimator`]: x, y, heading and their standard deviations.
//! - [`PusherBlend`]: vision/kinematics blend by height above the calibrated plane.
//! - [`VelocityFilter`]: filtered (vx, vy, ω) with heading unwrapping.
//!
//! Real-time-path functions (`Tracker::process`, `Calibration::image_to_plane`,
//! `ObjectPoseEstimator::estimate`, `PusherBlend::*`, `VelocityFilter::update`)
//! do not allocate. Configuration: `config/perception.toml` ([`PerceptionConfig`]).

#![deny(missing_docs)]

pub mod blend;
pub mod calibration;
pub mod config;
pub mod distortion;
pub mod homography;
pub mod pose;
pub mod registration;
pub mod segmenter;
pub mod tracker;
pub mod velocity;

pub use blend::{height_parallax, BlendError, PusherBlend, PusherFix};
pub use calibration::{
    Calibration, CalibrationError, CalibrationKind, CalibrationLoadError, CalibrationOptions, CalibrationReport,
    CalibrationSample, DistortionTerms, MapError, Residuals,
};
pub use config::{ColourClass, ConfigError, DemonstratorConfig, PerceptionConfig, DEMONSTRATOR_CLASS};
pub use distortion::LensDistortion;
pub use homography::{FitError, Homography};
pub use registration::{Registration, RegistrationError};
pub use pose::{Marker, MarkersError, ObjectMarkers, ObjectPose, ObjectPoseEstimator, PoseError};
pub use segmenter::{Blob, Run, SegmentError, Segmenter};
pub use tracker::{FrameError, MarkerGeometry, MarkerObservation, MarkerStatus, Observation, Tracker};
pub use velocity::{VelocityError, VelocityFilter};

#[cfg(test)]
mod tests;
