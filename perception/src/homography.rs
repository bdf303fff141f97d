//! Plane-to-plane projective mapping, fitted by the normalized DLT and refined
//! by Levenberg–Marquardt on the reprojection error.

use poke_numeric::lm::{self, LmOptions};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Vector3};

/// A homography that maps (ideal, undistorted) image pixels to points of a
/// plane: `[x, y, 1]ᵀ ∝ m · [u, v, 1]ᵀ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Homography {
    /// The 3×3 matrix, image → plane, scaled to unit Frobenius norm.
    pub m: Matrix3<f64>,
}

/// Why a homography could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// The two point lists have different lengths.
    #[error("point lists: {image} image points but {plane} plane points: must be equal")]
    LengthMismatch {
        /// Number of image points.
        image: usize,
        /// Number of plane points.
        plane: usize,
    },
    /// Fewer points than the fit needs.
    #[error("point count = {n}: must be >= {min}")]
    TooFewPoints {
        /// Points given.
        n: usize,
        /// Points needed.
        min: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("point[{index}] is not finite")]
    NotFinite {
        /// Index of the point.
        index: usize,
    },
    /// The points do not determine the mapping (collinear, coincident):
    /// `ratio` is the second-smallest / largest singular value of the DLT system.
    #[error(
        "point configuration is degenerate (singular value ratio = {ratio:.3e}: must be >= {min:.0e}); spread the points over the plane"
    )]
    Degenerate {
        /// The singular value ratio found.
        ratio: f64,
        /// The smallest ratio accepted.
        min: f64,
    },
    /// The fitted matrix is singular.
    #[error("the fitted mapping is singular")]
    Singular,
}

/// Hartley normalization of 2-D points: a similarity moving the centroid to
/// the origin and scaling the mean distance to √2.
pub(crate) fn normalization_2d(pts: impl Iterator<Item = [f64; 2]> + Clone) -> Matrix3<f64> {
    let n = pts.clone().count().max(1) as f64;
    let (mut cx, mut cy) = (0.0, 0.0);
    for p in pts.clone() {
        cx += p[0];
        cy += p[1];
    }
    cx /= n;
    cy /= n;
    let mut d = 0.0;
    for p in pts {
        d += ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt();
    }
    d /= n;
    let s = if d > 0.0 { 2f64.sqrt() / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0)
}

/// Hartley normalization of 3-D points (mean distance √3).
pub(crate) fn normalization_3d(pts: impl Iterator<Item = [f64; 3]> + Clone) -> Matrix4<f64> {
    let n = pts.clone().count().max(1) as f64;
    let mut c = [0.0; 3];
    for p in pts.clone() {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    for v in c.iter_mut() {
        *v /= n;
    }
    let mut d = 0.0;
    for p in pts {
        d += ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
    }
    d /= n;
    let s = if d > 0.0 { 3f64.sqrt() / d } else { 1.0 };
    Matrix4::new(s, 0.0, 0.0, -s * c[0], 0.0, s, 0.0, -s * c[1], 0.0, 0.0, s, -s * c[2], 0.0, 0.0, 0.0, 1.0)
}

/// Smallest-singular-value right vector of `a` and the ratio second-smallest
/// / largest singular value.
pub(crate) fn null_vector(a: DMatrix<f64>) -> Option<(DVector<f64>, f64)> {
    let n = a.ncols();
    // Square it up so the SVD has all n right singular vectors.
    let a = if a.nrows() < n {
        let mut b = DMatrix::zeros(n, n);
        b.view_mut((0, 0), (a.nrows(), n)).copy_from(&a);
        b
    } else {
        a
    };
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let sv = &svd.singular_values;
    let mut idx: Vec<usize> = (0..sv.len()).collect();
    idx.sort_by(|&i, &j| sv[i].partial_cmp(&sv[j]).unwrap_or(core::cmp::Ordering::Equal));
    let smallest = idx[0];
    let second = sv[idx[1]];
    let largest = sv[idx[sv.len() - 1]];
    let ratio = if largest > 0.0 { second / largest } else { 0.0 };
    Some((vt.row(smallest).transpose(), ratio))
}

/// Smallest accepted singular-value ratio of a DLT system.
pub(crate) const MIN_DLT_RATIO: f64 = 1e-9;

/// Applies a 3×3 projective map to a 2-D point; `None` if w ≈ 0.
pub(crate) fn apply3(m: &Matrix3<f64>, p: [f64; 2]) -> Option<[f64; 2]> {
    let v = m * Vector3::new(p[0], p[1], 1.0);
    if v.z.abs() < 1e-300 || !v.z.is_finite() {
        return None;
    }
    let r = [v.x / v.z, v.y / v.z];
    (r[0].is_finite() && r[1].is_finite()).then_some(r)
}

fn check_pairs(image: &[[f64; 2]], plane: &[[f64; 2]], min: usize) -> Result<(), FitError> {
    if image.len() != plane.len() {
        return Err(FitError::LengthMismatch { image: image.len(), plane: plane.len() });
    }
    if image.len() < min {
        return Err(FitError::TooFewPoints { n: image.len(), min });
    }
    for (i, (a, b)) in image.iter().zip(plane).enumerate() {
        if !(a[0].is_finite() && a[1].is_finite() && b[0].is_finite() && b[1].is_finite()) {
            return Err(FitError::NotFinite { index: i });
        }
    }
    Ok(())
}

/// Normalized DLT of the map `from → to` (3×3, unnormalized result).
pub(crate) fn dlt_2d(from: &[[f64; 2]], to: &[[f64; 2]]) -> Result<Matrix3<f64>, FitError> {
    let tf = normalization_2d(from.iter().copied());
    let tt = normalization_2d(to.iter().copied());
    let n = from.len();
    let mut a = DMatrix::zeros(2 * n, 9);
    for (i, (p, q)) in from.iter().zip(to).enumerate() {
        let pn = tf * Vector3::new(p[0], p[1], 1.0);
        let qn = tt * Vector3::new(q[0], q[1], 1.0);
        let (x, y) = (pn.x / pn.z, pn.y / pn.z);
        let (u, v) = (qn.x / qn.z, qn.y / qn.z);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for k in 0..9 {
            a[(2 * i, k)] = r0[k];
            a[(2 * i + 1, k)] = r1[k];
        }
    }
    let (h, ratio) = null_vector(a).ok_or(FitError::Singular)?;
    if ratio < MIN_DLT_RATIO {
        return Err(FitError::Degenerate { ratio, min: MIN_DLT_RATIO });
    }
    let hn = Matrix3::from_row_slice(h.as_slice());
    let tt_inv = tt.try_inverse().ok_or(FitError::Singular)?;
    let m = tt_inv * hn * tf;
    if m.determinant().abs() < 1e-300 {
        return Err(FitError::Singular);
    }
    Ok(m)
}

impl Homography {
    /// A homography from a matrix (image → plane); `None` if it is not finite
    /// or singular.
    pub fn from_matrix(m: Matrix3<f64>) -> Option<Homography> {
        if !m.iter().all(|v| v.is_finite()) {
            return None;
        }
        let norm = m.norm();
        if norm <= 0.0 {
            return None;
        }
        let m = m / norm;
        (m.determinant().abs() > 1e-15).then_some(Homography { m })
    }

    /// Maps an image pixel to the plane; `None` at the horizon (w ≈ 0).
    pub fn apply(&self, pixel: [f64; 2]) -> Option<[f64; 2]> {
        apply3(&self.m, pixel)
    }

    /// Maps a plane point to the image.
    pub fn apply_inverse(&self, point: [f64; 2]) -> Option<[f64; 2]> {
        apply3(&self.m.try_inverse()?, point)
    }

    /// The inverse mapping (plane → image) as a homography.
    pub fn inverse(&self) -> Option<Homography> {
        Homography::from_matrix(self.m.try_inverse()?)
    }

    /// Normalized DLT (Hartley): image points → plane points, ≥ 4 pairs.
    pub fn fit_dlt(image: &[[f64; 2]], plane: &[[f64; 2]]) -> Result<Homography, FitError> {
        check_pairs(image, plane, 4)?;
        Homography::from_matrix(dlt_2d(image, plane)?).ok_or(FitError::Singular)
    }

    /// Refines the mapping by Levenberg–Marquardt, minimizing the
    /// reprojection error Σ |H⁻¹(planeᵢ) − imageᵢ|² in pixels (the noise is in
    /// the image); parameters are the plane → image matrix in Hartley-normalized
    /// coordinates.
    pub fn refine(&self, image: &[[f64; 2]], plane: &[[f64; 2]], opts: &LmOptions) -> Result<Homography, FitError> {
        check_pairs(image, plane, 4)?;
        let ti = normalization_2d(image.iter().copied());
        let tw = normalization_2d(plane.iter().copied());
        let ti_inv = ti.try_inverse().ok_or(FitError::Singular)?;
        let tw_inv = tw.try_inverse().ok_or(FitError::Singular)?;
        let g = self.m.try_inverse().ok_or(FitError::Singular)?;
        // Normalized plane → image matrix, scaled so its (2,2) entry is 1.
        let gn = ti * g * tw_inv;
        if gn[(2, 2)].abs() < 1e-12 * gn.norm() {
            return Err(FitError::Singular);
        }
        let gn = gn / gn[(2, 2)];
        let x0 = DVector::from_iterator(8, gn.transpose().iter().take(8).copied());
        let unpack = |x: &DVector<f64>| {
            let mut m = Matrix3::zeros();
            for k in 0..8 {
                m[(k / 3, k % 3)] = x[k];
            }
            m[(2, 2)] = 1.0;
            ti_inv * m * tw
        };
        let report = lm::minimize(
            |x, r| {
                let g = unpack(x);
                for (i, (p, q)) in image.iter().zip(plane).enumerate() {
                    match apply3(&g, *q) {
                        Some(u) => {
                            r[2 * i] = u[0] - p[0];
                            r[2 * i + 1] = u[1] - p[1];
                        }
                        None => {
                            r[2 * i] = f64::INFINITY;
                            r[2 * i + 1] = f64::INFINITY;
                        }
                    }
                }
            },
            x0,
            2 * image.len(),
            opts,
        );
        let g = unpack(&report.x);
        Homography::from_matrix(g.try_inverse().ok_or(FitError::Singular)?).ok_or(FitError::Singular)
    }

    /// Reprojection errors |H⁻¹(planeᵢ) − imageᵢ| (pixels) and transfer errors
    /// |H(imageᵢ) − planeᵢ| (plane units): `(rms_px, max_px, rms_plane, max_plane)`.
    pub fn errors(&self, image: &[[f64; 2]], plane: &[[f64; 2]]) -> (f64, f64, f64, f64) {
        let inv = self.m.try_inverse();
        let (mut s_px, mut m_px, mut s_pl, mut m_pl) = (0.0, 0.0f64, 0.0, 0.0f64);
        let n = image.len().min(plane.len()).max(1) as f64;
        for (p, q) in image.iter().zip(plane) {
            let e_px = inv
                .as_ref()
                .and_then(|g| apply3(g, *q))
                .map_or(f64::INFINITY, |u| ((u[0] - p[0]).powi(2) + (u[1] - p[1]).powi(2)).sqrt());
            let e_pl = self.apply(*p).map_or(f64::INFINITY, |w| ((w[0] - q[0]).powi(2) + (w[1] - q[1]).powi(2)).sqrt());
            s_px += e_px * e_px;
            m_px = m_px.max(e_px);
            s_pl += e_pl * e_pl;
            m_pl = m_pl.max(e_pl);
        }
        ((s_px / n).sqrt(), m_px, (s_pl / n).sqrt(), m_pl)
    }
}
