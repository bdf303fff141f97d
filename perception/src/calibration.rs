//! The camera → table calibration, fitted from pusher-marker observations.
//!
//! The robot moves the pusher marker to known points (from its kinematics);
//! each sample pairs the marker's image centroid with the marker centre's
//! position in `world`. The model maps world points to ideal pixels by a
//! 3×4 projective matrix `P` and ideal pixels to observed pixels by a
//! [`LensDistortion`]:
//!
//! - **`plane`** (all samples at one height h, within 1 mm): `P` is a
//!   homography of the plane z = h (its z column is zero). It maps image
//!   points to *that plane only*: the plane of the pusher **marker's centre**
//!   (the marker is on top of the pusher, so h = tip height + marker offset),
//!   not the table surface and not the object's top.
//! - **`camera`** (samples at two or more heights spanning ≥ 5 mm): `P` is a
//!   full projective camera. A pixel then maps to any horizontal plane z
//!   (its ray is intersected with the plane), exactly for every height
//!   between the calibrated ones and up to 5 cm beyond them. This is how
//!   object markers (on the object's top face, at the object's height) are
//!   mapped: calibrate with the pusher marker at two heights bracketing the
//!   object heights that matter (e.g. tip on the table and tip raised).
//!
//! The fit: normalized DLT (Hartley) for the initial `P`, then
//! Levenberg–Marquardt on the reprojection error in pixels jointly over `P`
//! and the chosen distortion terms (with a weak prior holding an estimated
//! distortion centre near the image centre,
//! [`CalibrationOptions::centre_sigma_px`]), then outlier rejection (residual above
//! `outlier_factor` × median) and a refit.
//!
//! Mapping functions use fixed-size storage only (no allocation): they can be
//! called per frame.

use crate::distortion::LensDistortion;
use crate::homography::{dlt_2d, normalization_2d, normalization_3d, null_vector, FitError, Homography, MIN_DLT_RATIO};
use poke_numeric::lm::{self, LmOptions};
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Matrix3x4, Matrix4, Vector3, Vector4};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The calibration file version this build reads and writes.
pub const CALIBRATION_VERSION: u32 = 1;
/// Samples whose heights differ by at most this much form one plane, m.
pub const PLANE_TOLERANCE: f64 = 1e-3;
/// Smallest height span for a `camera` calibration, m.
pub const MIN_HEIGHT_SPAN: f64 = 5e-3;
/// How far beyond the calibrated heights a `camera` calibration maps, m.
pub const HEIGHT_EXTRAPOLATION: f64 = 0.05;
/// Standard deviation of a marker centroid that the distortion centre's
/// prior is weighed against, pixels ([`CalibrationOptions::centre_sigma_px`]).
const PIXEL_SIGMA: f64 = 0.5;

/// One calibration measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationSample {
    /// Observed marker centroid, pixels.
    pub image: [f64; 2],
    /// Marker centre in `world` (from the kinematics), m.
    pub world: [f64; 3],
}

/// Which lens distortion terms the fit estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DistortionTerms {
    /// None: a plain projective mapping (the paper's model).
    None,
    /// Radial k1.
    K1,
    /// Radial k1, k2.
    K1K2,
    /// Radial k1, k2 and the distortion centre.
    K1K2Centre,
    /// Radial k1, k2, tangential p1, p2 and the centre.
    Full,
}

impl DistortionTerms {
    fn count(self) -> usize {
        match self {
            DistortionTerms::None => 0,
            DistortionTerms::K1 => 1,
            DistortionTerms::K1K2 => 2,
            DistortionTerms::K1K2Centre => 4,
            DistortionTerms::Full => 6,
        }
    }
}

/// Settings of [`Calibration::fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// Image size the samples come from, pixels.
    pub image_size: [u32; 2],
    /// Distortion terms to estimate.
    pub distortion: DistortionTerms,
    /// Height of the reference plane (the pusher marker's plane while poking;
    /// the blend's "calibrated plane"), m. `None`: the lowest sample height.
    pub reference_height: Option<f64>,
    /// A sample whose residual exceeds this × the median residual is an outlier.
    pub outlier_factor: f64,
    /// ... but residuals below this are never outliers, pixels.
    pub min_outlier_px: f64,
    /// Prior on the distortion centre when it is estimated, pixels: a
    /// standard deviation about the image centre, weighed against a 0.5 px
    /// standard deviation of each pixel residual. Markers that cover a small
    /// part of the image hardly observe the centre; without the prior it can
    /// drift far outside the image, where the fitted distortion fits the
    /// samples' pixels but cannot be inverted to map them back.
    pub centre_sigma_px: f64,
    /// Solver settings.
    pub lm: LmOptions,
}

impl CalibrationOptions {
    /// Defaults for an image size: k1, k2 and centre, outliers at 4× median
    /// (never below 0.5 px).
    pub fn new(width: u32, height: u32) -> CalibrationOptions {
        CalibrationOptions {
            image_size: [width, height],
            distortion: DistortionTerms::K1K2Centre,
            reference_height: None,
            outlier_factor: 4.0,
            min_outlier_px: 0.5,
            centre_sigma_px: 50.0,
            lm: LmOptions::default(),
        }
    }
}

/// The kind of model (see module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationKind {
    /// One plane: maps only to z = `height_range[0]`.
    Plane,
    /// A projective camera: maps to any height in the valid range.
    Camera,
}

/// Residual statistics of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Residuals {
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
    /// Largest reprojection error, pixels.
    pub max_px: f64,
    /// RMS error of image → plane mapping against the sample's world point, m.
    pub rms_m: f64,
    /// Largest such error, m.
    pub max_m: f64,
}

/// A fitted image ↔ world calibration (fixed size, `Copy`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The model kind.
    pub kind: CalibrationKind,
    /// World `[x, y, z, 1]` → ideal homogeneous pixel. For `Plane` the z
    /// column is zero.
    pub matrix: Matrix3x4<f64>,
    /// Ideal → observed pixel.
    pub distortion: LensDistortion,
    /// Image size, pixels.
    pub image_size: [u32; 2],
    /// The reference ("calibrated") plane height, m: the pusher marker's
    /// plane during poking.
    pub reference_height: f64,
    /// Lowest and highest sample heights, m.
    pub height_range: [f64; 2],
    /// Residuals over the inlier samples.
    pub residuals: Residuals,
    /// Samples used (inliers).
    pub n_points: usize,
    /// Samples rejected as outliers.
    pub n_rejected: usize,
    /// This (robot) frame → the table's frame, from the table's reference
    /// marks; `None` if the calibration run saw none.
    pub registration: Option<crate::registration::Registration>,
    /// A fingerprint of the arm model the samples' world positions came
    /// from, as the calibrating program computes it (`poke calibrate`: a
    /// hash of the robot's nominal kinematics and tool). Perception does not
    /// read it; a program can tell from it that a calibration was made for
    /// another arm. `None` if not recorded. In the file: `arm`, 16 hex digits.
    pub arm: Option<u64>,
}

/// Everything [`Calibration::fit`] found out.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationReport {
    /// The calibration.
    pub calibration: Calibration,
    /// Residuals of the normalized DLT alone (no distortion, no refinement),
    /// over all samples.
    pub dlt: Residuals,
    /// Indices of the rejected samples.
    pub rejected: Vec<usize>,
    /// Levenberg–Marquardt iterations (all rounds).
    pub iterations: usize,
}

/// Why a calibration could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Too few samples for the model.
    #[error("calibration samples = {n}: must be >= {min}")]
    TooFewPoints {
        /// Samples given (after outlier rejection, if that is where it failed).
        n: usize,
        /// Samples needed.
        min: usize,
    },
    /// A sample has a NaN or infinite coordinate.
    #[error("calibration sample[{index}] is not finite")]
    NotFinite {
        /// Sample index.
        index: usize,
    },
    /// A sample's pixel lies outside the image.
    #[error("calibration sample[{index}].image = ({:.1}, {:.1}): must lie inside the image", .pixel[0], .pixel[1])]
    OutsideImage {
        /// Sample index.
        index: usize,
        /// The pixel.
        pixel: [f64; 2],
    },
    /// The sample heights span more than one plane but too little for a camera.
    #[error(
        "calibration sample heights span {:.4} m: must be <= {PLANE_TOLERANCE} m (one plane) or >= {MIN_HEIGHT_SPAN} m (camera)",
        .span
    )]
    HeightSpan {
        /// Span found, m.
        span: f64,
    },
    /// The reference height is outside the valid range of the model.
    #[error("calibration reference_height = {value} m: must be in {:.4} ..= {:.4} m", .range[0], .range[1])]
    ReferenceHeight {
        /// The height given, m.
        value: f64,
        /// Valid range, m.
        range: [f64; 2],
    },
    /// An image size of zero.
    #[error("calibration image_size = {}x{}: must be non-zero", .size[0], .size[1])]
    ImageSize {
        /// The size given.
        size: [u32; 2],
    },
    /// A distortion-centre prior that is not a positive, finite number.
    #[error("calibration centre_sigma_px = {value}: must be > 0 and finite")]
    CentreSigma {
        /// The value given, pixels.
        value: f64,
    },
    /// The DLT failed (degenerate points).
    #[error("calibration: {0}")]
    Fit(FitError),
}

/// Why a pixel could not be mapped to a plane.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MapError {
    /// The plane height is outside what the calibration maps.
    #[error("plane height z = {z} m: the calibration maps {:.4} ..= {:.4} m", .range[0], .range[1])]
    Height {
        /// Height asked for, m.
        z: f64,
        /// Valid range, m.
        range: [f64; 2],
    },
    /// The lens distortion cannot be inverted at this pixel.
    #[error("pixel ({:.1}, {:.1}): lens distortion not invertible there", .pixel[0], .pixel[1])]
    Distortion {
        /// The pixel.
        pixel: [f64; 2],
    },
    /// The pixel's ray is parallel to the plane, or the input is not finite.
    #[error("pixel ray parallel to the plane or input not finite")]
    Degenerate,
}

/// How the text of a calibration is named in errors when it did not come
/// from a file.
const CALIBRATION_ORIGIN: &str = "calibration file";

/// Why a calibration file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationLoadError {
    /// The file could not be read, its text is not valid TOML for this
    /// schema, or its `version` is not [`CALIBRATION_VERSION`].
    #[error(transparent)]
    File(#[from] poke_description::ConfigError),
    /// The file could not be written.
    #[error("calibration file {path}: {reason}")]
    Write {
        /// The path.
        path: String,
        /// The operating system's message.
        reason: String,
    },
    /// `kind` is not `plane` or `camera`.
    #[error("calibration file kind = {found:?}: must be \"plane\" or \"camera\"")]
    Kind {
        /// Kind found.
        found: String,
    },
    /// A value out of range.
    #[error("calibration file {field} = {value}: must be {allowed}")]
    Value {
        /// Field name.
        field: &'static str,
        /// The value.
        value: f64,
        /// The allowed range in words.
        allowed: &'static str,
    },
    /// `arm` is not 16 hex digits.
    #[error("calibration file arm = {found:?}: must be 16 hex digits")]
    Arm {
        /// The value found.
        found: String,
    },
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DistortionFile {
    centre: [f64; 2],
    scale: f64,
    k1: f64,
    k2: f64,
    p1: f64,
    p2: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ResidualsFile {
    rms_px: f64,
    max_px: f64,
    rms_m: f64,
    max_m: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationFile {
    version: u32,
    kind: String,
    image_size: [u32; 2],
    reference_height: f64,
    height_range: [f64; 2],
    /// World [x, y, z, 1] -> ideal homogeneous pixel, row-major.
    matrix: [[f64; 4]; 3],
    n_points: usize,
    n_rejected: usize,
    /// Before the tables: TOML puts plain keys first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    arm: Option<String>,
    distortion: DistortionFile,
    residuals: ResidualsFile,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    registration: Option<RegistrationFile>,
}

/// `[registration]`: robot frame -> table frame, `table = A robot + b`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RegistrationFile {
    /// Rows [a11, a12, b1], [a21, a22, b2].
    matrix: [[f64; 3]; 2],
    n_marks: usize,
    rms_m: f64,
    max_m: f64,
}

/// Normalized DLT camera resection: world (3-D) → image, ≥ 6 points.
fn dlt_3d(world: &[[f64; 3]], image: &[[f64; 2]]) -> Result<Matrix3x4<f64>, FitError> {
    let tw = normalization_3d(world.iter().copied());
    let ti = normalization_2d(image.iter().copied());
    let n = world.len();
    let mut a = DMatrix::zeros(2 * n, 12);
    for (i, (w, p)) in world.iter().zip(image).enumerate() {
        let xn = tw * Vector4::new(w[0], w[1], w[2], 1.0);
        let pn = ti * Vector3::new(p[0], p[1], 1.0);
        let (u, v) = (pn.x / pn.z, pn.y / pn.z);
        for k in 0..4 {
            a[(2 * i, k)] = xn[k];
            a[(2 * i, 8 + k)] = -u * xn[k];
            a[(2 * i + 1, 4 + k)] = xn[k];
            a[(2 * i + 1, 8 + k)] = -v * xn[k];
        }
    }
    let (h, ratio) = null_vector(a).ok_or(FitError::Singular)?;
    if ratio < MIN_DLT_RATIO {
        return Err(FitError::Degenerate { ratio, min: MIN_DLT_RATIO });
    }
    let pn = Matrix3x4::from_row_slice(h.as_slice());
    let ti_inv = ti.try_inverse().ok_or(FitError::Singular)?;
    Ok(ti_inv * pn * tw)
}

fn project(p: &Matrix3x4<f64>, w: [f64; 3]) -> Option<[f64; 2]> {
    let v = p * Vector4::new(w[0], w[1], w[2], 1.0);
    if v.z.abs() < 1e-300 {
        return None;
    }
    let r = [v.x / v.z, v.y / v.z];
    (r[0].is_finite() && r[1].is_finite()).then_some(r)
}

/// Which entries of the normalized matrix are free parameters.
fn free_entries(kind: CalibrationKind) -> &'static [(usize, usize)] {
    match kind {
        CalibrationKind::Plane => &[(0, 0), (0, 1), (0, 3), (1, 0), (1, 1), (1, 3), (2, 0), (2, 1)],
        CalibrationKind::Camera => {
            &[(0, 0), (0, 1), (0, 2), (0, 3), (1, 0), (1, 1), (1, 2), (1, 3), (2, 0), (2, 1), (2, 2)]
        }
    }
}

impl Calibration {
    /// Fits a calibration to samples (see the module docs for the model).
    pub fn fit(samples: &[CalibrationSample], opts: &CalibrationOptions) -> Result<CalibrationReport, CalibrationError> {
        let [w, h] = opts.image_size;
        if w == 0 || h == 0 {
            return Err(CalibrationError::ImageSize { size: opts.image_size });
        }
        if !(opts.centre_sigma_px > 0.0 && opts.centre_sigma_px.is_finite()) {
            return Err(CalibrationError::CentreSigma { value: opts.centre_sigma_px });
        }
        for (i, s) in samples.iter().enumerate() {
            if !(s.image.iter().chain(s.world.iter()).all(|v| v.is_finite())) {
                return Err(CalibrationError::NotFinite { index: i });
            }
            if s.image[0] < -0.5 || s.image[1] < -0.5 || s.image[0] > w as f64 - 0.5 || s.image[1] > h as f64 - 0.5 {
                return Err(CalibrationError::OutsideImage { index: i, pixel: s.image });
            }
        }
        let zmin = samples.iter().map(|s| s.world[2]).fold(f64::INFINITY, f64::min);
        let zmax = samples.iter().map(|s| s.world[2]).fold(f64::NEG_INFINITY, f64::max);
        let span = zmax - zmin;
        let kind = if samples.is_empty() || span <= PLANE_TOLERANCE {
            CalibrationKind::Plane
        } else if span >= MIN_HEIGHT_SPAN {
            CalibrationKind::Camera
        } else {
            return Err(CalibrationError::HeightSpan { span });
        };
        let n_free = free_entries(kind).len() + opts.distortion.count();
        let min = ((n_free + 4) / 2 + 1).max(if kind == CalibrationKind::Plane { 6 } else { 8 });
        if samples.len() < min {
            return Err(CalibrationError::TooFewPoints { n: samples.len(), min });
        }
        let plane_z = if kind == CalibrationKind::Plane {
            samples.iter().map(|s| s.world[2]).sum::<f64>() / samples.len() as f64
        } else {
            0.0
        };
        let height_range = if kind == CalibrationKind::Plane { [plane_z, plane_z] } else { [zmin, zmax] };
        let reference_height = opts.reference_height.unwrap_or(height_range[0]);
        let valid = valid_range(kind, height_range);
        if !(reference_height >= valid[0] && reference_height <= valid[1]) {
            return Err(CalibrationError::ReferenceHeight { value: reference_height, range: valid });
        }
        // 1. Normalized DLT.
        let image: Vec<[f64; 2]> = samples.iter().map(|s| s.image).collect();
        let p_dlt = match kind {
            CalibrationKind::Plane => {
                let plane: Vec<[f64; 2]> = samples.iter().map(|s| [s.world[0], s.world[1]]).collect();
                let g = dlt_2d(&plane, &image).map_err(CalibrationError::Fit)?;
                Matrix3x4::from_columns(&[g.column(0).into(), g.column(1).into(), Vector3::zeros(), g.column(2).into()])
            }
            CalibrationKind::Camera => {
                let world: Vec<[f64; 3]> = samples.iter().map(|s| s.world).collect();
                dlt_3d(&world, &image).map_err(CalibrationError::Fit)?
            }
        };
        let base = Calibration {
            kind,
            matrix: p_dlt,
            distortion: LensDistortion::identity(w, h),
            image_size: opts.image_size,
            reference_height,
            height_range,
            residuals: Residuals::default(),
            n_points: samples.len(),
            n_rejected: 0,
            registration: None,
            arm: None,
        };
        let all: Vec<usize> = (0..samples.len()).collect();
        let dlt = base.residuals_of(samples, &all);
        // 2. Normalizations for the refinement.
        let ti = normalization_2d(image.iter().copied());
        let ti_inv = ti.try_inverse().ok_or(CalibrationError::Fit(FitError::Singular))?;
        let tw: Matrix4<f64> = match kind {
            CalibrationKind::Plane => {
                let t2 = normalization_2d(samples.iter().map(|s| [s.world[0], s.world[1]]));
                Matrix4::new(t2[(0, 0)], 0.0, 0.0, t2[(0, 2)], 0.0, t2[(1, 1)], 0.0, t2[(1, 2)], 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
            }
            CalibrationKind::Camera => normalization_3d(samples.iter().map(|s| s.world)),
        };
        let tw_inv = tw.try_inverse().ok_or(CalibrationError::Fit(FitError::Singular))?;
        let pn = ti * p_dlt * tw_inv;
        let scale = pn[(2, 3)];
        if scale.abs() < 1e-9 * pn.norm() {
            return Err(CalibrationError::Fit(FitError::Singular));
        }
        let pn = pn / scale;
        let entries = free_entries(kind);
        let terms = opts.distortion;
        let dist0 = LensDistortion::identity(w, h);
        let unpack = |x: &DVector<f64>| -> (Matrix3x4<f64>, LensDistortion) {
            let mut m = Matrix3x4::zeros();
            for (k, &(r, c)) in entries.iter().enumerate() {
                m[(r, c)] = x[k];
            }
            m[(2, 3)] = 1.0;
            let p = ti_inv * m * tw;
            let mut d = dist0;
            let o = entries.len();
            match terms {
                DistortionTerms::None => {}
                DistortionTerms::K1 => d.k1 = x[o],
                DistortionTerms::K1K2 => {
                    d.k1 = x[o];
                    d.k2 = x[o + 1];
                }
                DistortionTerms::K1K2Centre | DistortionTerms::Full => {
                    d.k1 = x[o];
                    d.k2 = x[o + 1];
                    d.centre = [dist0.centre[0] + dist0.scale * x[o + 2], dist0.centre[1] + dist0.scale * x[o + 3]];
                    if terms == DistortionTerms::Full {
                        d.p1 = x[o + 4];
                        d.p2 = x[o + 5];
                    }
                }
            }
            (p, d)
        };
        let mut x = DVector::zeros(entries.len() + terms.count());
        for (k, &(r, c)) in entries.iter().enumerate() {
            x[k] = pn[(r, c)];
        }
        // 3. LM rounds with outlier rejection.
        let prior_rows = if matches!(terms, DistortionTerms::K1K2Centre | DistortionTerms::Full) { 2 } else { 0 };
        let mut inliers = all.clone();
        let mut iterations = 0;
        for _round in 0..4 {
            if inliers.len() < min {
                return Err(CalibrationError::TooFewPoints { n: inliers.len(), min });
            }
            let idx = &inliers;
            let report = lm::minimize(
                |x, r| {
                    let (p, d) = unpack(x);
                    for (k, &i) in idx.iter().enumerate() {
                        let s = &samples[i];
                        match project(&p, s.world) {
                            Some(u) => {
                                let o = d.distort(u);
                                r[2 * k] = o[0] - s.image[0];
                                r[2 * k + 1] = o[1] - s.image[1];
                            }
                            None => {
                                r[2 * k] = f64::INFINITY;
                                r[2 * k + 1] = f64::INFINITY;
                            }
                        }
                    }
                    if prior_rows == 2 {
                        let k = 2 * idx.len();
                        let w = PIXEL_SIGMA / opts.centre_sigma_px;
                        r[k] = w * (d.centre[0] - dist0.centre[0]);
                        r[k + 1] = w * (d.centre[1] - dist0.centre[1]);
                    }
                },
                x.clone(),
                2 * idx.len() + prior_rows,
                &opts.lm,
            );
            iterations += report.iterations;
            x = report.x;
            let (p, d) = unpack(&x);
            let errs: Vec<f64> = all
                .iter()
                .map(|&i| {
                    let s = &samples[i];
                    project(&p, s.world).map_or(f64::INFINITY, |u| {
                        let o = d.distort(u);
                        ((o[0] - s.image[0]).powi(2) + (o[1] - s.image[1]).powi(2)).sqrt()
                    })
                })
                .collect();
            let mut inl: Vec<f64> = inliers.iter().map(|&i| errs[i]).collect();
            inl.sort_by(|a, b| a.partial_cmp(b).unwrap_or(core::cmp::Ordering::Equal));
            let median = inl[inl.len() / 2];
            let thr = (opts.outlier_factor * median).max(opts.min_outlier_px);
            let next: Vec<usize> = all.iter().copied().filter(|&i| errs[i] <= thr).collect();
            if next == inliers {
                break;
            }
            inliers = next;
        }
        let (p, d) = unpack(&x);
        let mut cal = Calibration { matrix: p, distortion: d, ..base };
        cal.residuals = cal.residuals_of(samples, &inliers);
        cal.n_points = inliers.len();
        cal.n_rejected = samples.len() - inliers.len();
        let rejected = all.iter().copied().filter(|i| !inliers.contains(i)).collect();
        Ok(CalibrationReport { calibration: cal, dlt, rejected, iterations })
    }

    fn residuals_of(&self, samples: &[CalibrationSample], idx: &[usize]) -> Residuals {
        let mut r = Residuals::default();
        let (mut s_px, mut s_m) = (0.0, 0.0);
        for &i in idx {
            let s = &samples[i];
            let e_px = self.world_to_image(s.world).map_or(f64::INFINITY, |o| {
                ((o[0] - s.image[0]).powi(2) + (o[1] - s.image[1]).powi(2)).sqrt()
            });
            let e_m = self.image_to_plane(s.image, s.world[2]).map_or(f64::INFINITY, |q| {
                ((q[0] - s.world[0]).powi(2) + (q[1] - s.world[1]).powi(2)).sqrt()
            });
            s_px += e_px * e_px;
            s_m += e_m * e_m;
            r.max_px = r.max_px.max(e_px);
            r.max_m = r.max_m.max(e_m);
        }
        let n = idx.len().max(1) as f64;
        r.rms_px = (s_px / n).sqrt();
        r.rms_m = (s_m / n).sqrt();
        r
    }

    /// The camera's optical centre in `world`, m (a `camera` calibration:
    /// the point its projective matrix maps to nothing); `None` for a
    /// `plane` calibration, or a matrix with no finite centre.
    pub fn camera_centre(&self) -> Option<[f64; 3]> {
        if self.kind != CalibrationKind::Camera {
            return None;
        }
        let m = self.matrix.fixed_view::<3, 3>(0, 0).into_owned();
        let c = -m.try_inverse()? * self.matrix.column(3);
        c.iter().all(|v| v.is_finite()).then_some([c[0], c[1], c[2]])
    }

    /// Range of plane heights this calibration maps, m: the plane's height for
    /// `Plane` (± 1 mm), the sample heights ± 5 cm for `Camera`.
    pub fn valid_heights(&self) -> [f64; 2] {
        valid_range(self.kind, self.height_range)
    }

    /// The homography ideal pixel → plane z (no distortion).
    pub fn homography_at(&self, z: f64) -> Result<Homography, MapError> {
        let range = self.valid_heights();
        if !(z >= range[0] && z <= range[1]) {
            return Err(MapError::Height { z, range });
        }
        let p = &self.matrix;
        let c2: Vector3<f64> = p.column(2).into_owned() * z + p.column(3);
        let g = Matrix3::from_columns(&[p.column(0).into_owned(), p.column(1).into_owned(), c2]);
        let m = g.try_inverse().ok_or(MapError::Degenerate)?;
        Homography::from_matrix(m).ok_or(MapError::Degenerate)
    }

    /// Maps an observed pixel to the point of the horizontal plane z it sees
    /// (`world` x, y). No allocation.
    pub fn image_to_plane(&self, pixel: [f64; 2], z: f64) -> Result<[f64; 2], MapError> {
        if !(pixel[0].is_finite() && pixel[1].is_finite() && z.is_finite()) {
            return Err(MapError::Degenerate);
        }
        let h = self.homography_at(z)?;
        let ideal = self.distortion.undistort(pixel).ok_or(MapError::Distortion { pixel })?;
        h.apply(ideal).ok_or(MapError::Degenerate)
    }

    /// Projects a world point to the observed pixel. For `Plane` calibrations
    /// the point's z is ignored (it is taken to lie on the calibrated plane).
    pub fn world_to_image(&self, world: [f64; 3]) -> Option<[f64; 2]> {
        project(&self.matrix, world).map(|u| self.distortion.distort(u))
    }

    /// Jacobian d(x, y)/d(u, v) of [`Calibration::image_to_plane`] at a pixel,
    /// m per pixel (central differences, ±0.25 px).
    pub fn image_to_plane_jacobian(&self, pixel: [f64; 2], z: f64) -> Result<Matrix2<f64>, MapError> {
        let h = 0.25;
        let mut j = Matrix2::zeros();
        for k in 0..2 {
            let mut a = pixel;
            let mut b = pixel;
            a[k] += h;
            b[k] -= h;
            let (pa, pb) = (self.image_to_plane(a, z)?, self.image_to_plane(b, z)?);
            j[(0, k)] = (pa[0] - pb[0]) / (2.0 * h);
            j[(1, k)] = (pa[1] - pb[1]) / (2.0 * h);
        }
        Ok(j)
    }

    /// The calibration as TOML text (the format [`Calibration::from_toml_str`] reads).
    pub fn to_toml_string(&self) -> String {
        let m = &self.matrix;
        let file = CalibrationFile {
            version: CALIBRATION_VERSION,
            kind: match self.kind {
                CalibrationKind::Plane => "plane".into(),
                CalibrationKind::Camera => "camera".into(),
            },
            image_size: self.image_size,
            reference_height: self.reference_height,
            height_range: self.height_range,
            matrix: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)], m[(0, 3)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)], m[(1, 3)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)], m[(2, 3)]],
            ],
            n_points: self.n_points,
            n_rejected: self.n_rejected,
            arm: self.arm.map(|a| format!("{a:016x}")),
            distortion: DistortionFile {
                centre: self.distortion.centre,
                scale: self.distortion.scale,
                k1: self.distortion.k1,
                k2: self.distortion.k2,
                p1: self.distortion.p1,
                p2: self.distortion.p2,
            },
            residuals: ResidualsFile {
                rms_px: self.residuals.rms_px,
                max_px: self.residuals.max_px,
                rms_m: self.residuals.rms_m,
                max_m: self.residuals.max_m,
            },
            registration: self.registration.map(|r| RegistrationFile {
                matrix: r.matrix,
                n_marks: r.n_marks,
                rms_m: r.rms_m,
                max_m: r.max_m,
            }),
        };
        let body = toml::to_string(&file).unwrap_or_default();
        format!(
            "# poke camera -> table calibration (written by perception).\n\
             # matrix: world [x, y, z, 1] -> ideal homogeneous pixel; distortion: ideal -> observed pixel.\n\
             # kind \"plane\" maps only to z = height_range[0]; \"camera\" maps to any plane within\n\
             # height_range +- {HEIGHT_EXTRAPOLATION} m. Heights are those of the pusher marker's centre.\n{body}"
        )
    }

    /// Parses and validates a calibration file's text.
    pub fn from_toml_str(text: &str) -> Result<Calibration, CalibrationLoadError> {
        Self::parse(text, CALIBRATION_ORIGIN)
    }

    /// Parses and validates the text; `origin` names it in errors of the file.
    fn parse(text: &str, origin: &str) -> Result<Calibration, CalibrationLoadError> {
        let f: CalibrationFile = poke_description::parse_toml(text, origin)?;
        poke_description::check_version(origin, f.version, CALIBRATION_VERSION)?;
        let kind = match f.kind.as_str() {
            "plane" => CalibrationKind::Plane,
            "camera" => CalibrationKind::Camera,
            other => return Err(CalibrationLoadError::Kind { found: other.into() }),
        };
        let val = |field: &'static str, value: f64, ok: bool, allowed: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(CalibrationLoadError::Value { field, value, allowed })
            }
        };
        val("image_size[0]", f.image_size[0] as f64, (1..=65535).contains(&f.image_size[0]), "in 1..=65535")?;
        val("image_size[1]", f.image_size[1] as f64, (1..=65535).contains(&f.image_size[1]), "in 1..=65535")?;
        for row in &f.matrix {
            for &v in row {
                val("matrix", v, true, "finite")?;
            }
        }
        val("height_range[0]", f.height_range[0], f.height_range[0].abs() < 10.0, "finite, |z| < 10 m")?;
        val("height_range[1]", f.height_range[1], f.height_range[1] >= f.height_range[0] && f.height_range[1] < 10.0, ">= height_range[0]")?;
        if kind == CalibrationKind::Plane {
            val("height_range[1]", f.height_range[1], f.height_range[1] == f.height_range[0], "== height_range[0] for kind \"plane\"")?;
            for (r, row) in f.matrix.iter().enumerate() {
                let _ = r;
                val("matrix z column", row[2], row[2] == 0.0, "0 for kind \"plane\"")?;
            }
        }
        let d = &f.distortion;
        val("distortion.scale", d.scale, d.scale > 0.0, "> 0 px")?;
        for (field, v) in [
            ("distortion.centre[0]", d.centre[0]),
            ("distortion.centre[1]", d.centre[1]),
        ] {
            val(field, v, v.abs() < 1e6, "finite")?;
        }
        for (field, v) in [("distortion.k1", d.k1), ("distortion.k2", d.k2), ("distortion.p1", d.p1), ("distortion.p2", d.p2)] {
            val(field, v, v.abs() <= 10.0, "in -10..=10")?;
        }
        let r = &f.residuals;
        for (field, v) in [("residuals.rms_px", r.rms_px), ("residuals.max_px", r.max_px), ("residuals.rms_m", r.rms_m), ("residuals.max_m", r.max_m)] {
            val(field, v, v >= 0.0, ">= 0 and finite")?;
        }
        let arm = match &f.arm {
            None => None,
            Some(a) => match u64::from_str_radix(a, 16) {
                Ok(v) if a.len() == 16 => Some(v),
                _ => return Err(CalibrationLoadError::Arm { found: a.clone() }),
            },
        };
        let m = &f.matrix;
        let cal = Calibration {
            kind,
            matrix: Matrix3x4::new(
                m[0][0], m[0][1], m[0][2], m[0][3], m[1][0], m[1][1], m[1][2], m[1][3], m[2][0], m[2][1], m[2][2], m[2][3],
            ),
            distortion: LensDistortion { centre: d.centre, scale: d.scale, k1: d.k1, k2: d.k2, p1: d.p1, p2: d.p2 },
            image_size: f.image_size,
            reference_height: f.reference_height,
            height_range: f.height_range,
            residuals: Residuals { rms_px: r.rms_px, max_px: r.max_px, rms_m: r.rms_m, max_m: r.max_m },
            n_points: f.n_points,
            n_rejected: f.n_rejected,
            registration: None,
            arm,
        };
        let range = cal.valid_heights();
        val(
            "reference_height",
            f.reference_height,
            f.reference_height >= range[0] && f.reference_height <= range[1],
            "inside the calibrated height range",
        )?;
        let mut cal = cal;
        if let Some(r) = &f.registration {
            for row in &r.matrix {
                for &v in row {
                    val("registration.matrix", v, true, "finite")?;
                }
            }
            let reg = crate::registration::Registration { matrix: r.matrix, n_marks: r.n_marks, rms_m: r.rms_m, max_m: r.max_m };
            let [lo, hi] = crate::registration::DETERMINANT_RANGE;
            let det = reg.determinant();
            val("registration.matrix", det, det > lo && det < hi, "a map close to a rigid motion (determinant in 0.5..2)")?;
            val("registration.rms_m", r.rms_m, r.rms_m >= 0.0, ">= 0 and finite")?;
            val("registration.max_m", r.max_m, r.max_m >= 0.0, ">= 0 and finite")?;
            cal.registration = Some(reg);
        }
        if cal.homography_at(cal.reference_height).is_err() {
            return Err(CalibrationLoadError::Value {
                field: "matrix",
                value: 0.0,
                allowed: "non-singular at reference_height",
            });
        }
        Ok(cal)
    }

    /// Writes the calibration to a TOML file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), CalibrationLoadError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_toml_string())
            .map_err(|e| CalibrationLoadError::Write { path: path.display().to_string(), reason: e.to_string() })
    }

    /// Reads and validates a calibration file.
    pub fn load(path: impl AsRef<Path>) -> Result<Calibration, CalibrationLoadError> {
        let (text, origin) = poke_description::read_toml_text(path.as_ref())?;
        Self::parse(&text, &origin)
    }
}

fn valid_range(kind: CalibrationKind, range: [f64; 2]) -> [f64; 2] {
    match kind {
        CalibrationKind::Plane => [range[0] - PLANE_TOLERANCE, range[0] + PLANE_TOLERANCE],
        CalibrationKind::Camera => [range[0] - HEIGHT_EXTRAPOLATION, range[1] + HEIGHT_EXTRAPOLATION],
    }
}
