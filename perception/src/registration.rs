//! [`Registration`]: the robot's frame → the table's frame, from the table's
//! reference marks (`config/table.toml`).
//!
//! A robot-driven calibration maps the image into the frame of the robot's
//! nominal kinematics: where the arm *thinks* its marker was. An arm with a
//! kinematic error is shifted (and slightly turned and stretched) against
//! the table, so the poses perception reports are too. The table's marks
//! stand at known table positions; seen through the calibration they land at
//! their robot-frame positions. A least-squares 2-D affine map between the
//! two is the registration; its residual at the marks says how well one
//! affine map covers the arm's error field. Pure: no I/O.

use nalgebra::{Matrix3, Vector3};

/// The determinants of `A` a registration may have: a map close to a rigid
/// motion (a kinematic error shifts, turns and stretches the frame by a few
/// per cent; far outside that the marks were paired wrongly).
pub const DETERMINANT_RANGE: [f64; 2] = [0.5, 2.0];

/// Robot frame → table frame: `table = A robot + b` (x, y, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registration {
    /// Rows `[a11, a12, b1]` and `[a21, a22, b2]`.
    pub matrix: [[f64; 3]; 2],
    /// Marks the fit used.
    pub n_marks: usize,
    /// RMS distance, at the marks, between the mapped and the known positions, m.
    pub rms_m: f64,
    /// Largest such distance, m.
    pub max_m: f64,
}

/// Why [`Registration::fit`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// Fewer than three marks were seen.
    #[error("registration: {n} table marks to fit: must be >= 3")]
    TooFewMarks {
        /// Marks seen.
        n: usize,
    },
    /// A position is not finite.
    #[error("registration: mark pair {index} is not finite")]
    NotFinite {
        /// Index of the pair.
        index: usize,
    },
    /// The marks seen lie (nearly) on one line.
    #[error("registration: the table marks seen lie on one line")]
    Collinear,
    /// The fitted map is far from a rigid motion (determinant outside
    /// [`DETERMINANT_RANGE`]).
    #[error(
        "registration: the fitted map's determinant is {determinant:.3}: must be in {}..{} (marks paired wrongly?)",
        DETERMINANT_RANGE[0],
        DETERMINANT_RANGE[1]
    )]
    NotNearRigid {
        /// Determinant of `A`.
        determinant: f64,
    },
}

impl Registration {
    /// The identity (robot frame = table frame).
    pub const IDENTITY: Registration = Registration { matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], n_marks: 0, rms_m: 0.0, max_m: 0.0 };

    /// Least-squares affine map from `pairs` of (robot-frame, table-frame) positions.
    pub fn fit(pairs: &[([f64; 2], [f64; 2])]) -> Result<Registration, RegistrationError> {
        if pairs.len() < 3 {
            return Err(RegistrationError::TooFewMarks { n: pairs.len() });
        }
        if let Some(i) = pairs.iter().position(|(r, t)| !r.iter().chain(t.iter()).all(|v| v.is_finite())) {
            return Err(RegistrationError::NotFinite { index: i });
        }
        // Centred for conditioning.
        let n = pairs.len() as f64;
        let c = pairs.iter().fold([0.0; 2], |a, (r, _)| [a[0] + r[0] / n, a[1] + r[1] / n]);
        let mut ata = Matrix3::zeros();
        let mut atb = [Vector3::zeros(), Vector3::zeros()];
        for (r, t) in pairs {
            let a = Vector3::new(r[0] - c[0], r[1] - c[1], 1.0);
            ata += a * a.transpose();
            for k in 0..2 {
                atb[k] += a * t[k];
            }
        }
        let spread = ata[(0, 0)] * ata[(1, 1)] - ata[(0, 1)] * ata[(1, 0)];
        let scale = ata[(0, 0)] + ata[(1, 1)];
        if !(spread > 1e-6 * scale * scale) {
            return Err(RegistrationError::Collinear);
        }
        let inv = ata.try_inverse().ok_or(RegistrationError::Collinear)?;
        let mut matrix = [[0.0; 3]; 2];
        for k in 0..2 {
            let x = inv * atb[k];
            // Undo the centring: t = a1 (rx - cx) + a2 (ry - cy) + b.
            matrix[k] = [x[0], x[1], x[2] - x[0] * c[0] - x[1] * c[1]];
        }
        let mut reg = Registration { matrix, n_marks: pairs.len(), rms_m: 0.0, max_m: 0.0 };
        let (mut sum, mut max) = (0.0f64, 0.0f64);
        for (r, t) in pairs {
            let m = reg.to_table(*r);
            let d = (m[0] - t[0]).hypot(m[1] - t[1]);
            sum += d * d;
            max = max.max(d);
        }
        reg.rms_m = (sum / n).sqrt();
        reg.max_m = max;
        let determinant = reg.determinant();
        if !(determinant > DETERMINANT_RANGE[0] && determinant < DETERMINANT_RANGE[1]) {
            return Err(RegistrationError::NotNearRigid { determinant });
        }
        Ok(reg)
    }

    /// Determinant of the linear part `A`.
    pub fn determinant(&self) -> f64 {
        let m = &self.matrix;
        m[0][0] * m[1][1] - m[0][1] * m[1][0]
    }

    /// A robot-frame point in the table frame.
    pub fn to_table(&self, p: [f64; 2]) -> [f64; 2] {
        let m = &self.matrix;
        [m[0][0] * p[0] + m[0][1] * p[1] + m[0][2], m[1][0] * p[0] + m[1][1] * p[1] + m[1][2]]
    }

    /// A table-frame point in the robot frame (the inverse map; `None` if
    /// the map is singular, which a fitted one is not).
    pub fn to_robot(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let m = &self.matrix;
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        if !(det.abs() > 1e-12) {
            return None;
        }
        let (x, y) = (p[0] - m[0][2], p[1] - m[1][2]);
        Some([(m[1][1] * x - m[0][1] * y) / det, (-m[1][0] * x + m[0][0] * y) / det])
    }

    /// The rotation of the table frame against the robot frame, rad (a
    /// table-frame heading is this much more than the same robot-frame one).
    pub fn rotation(&self) -> f64 {
        let m = &self.matrix;
        (m[1][0] - m[0][1]).atan2(m[0][0] + m[1][1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_rigid_shift_and_turn_and_reports_the_residual() {
        // table = R(2 deg) robot + (0.02, -0.015)
        let (s, c) = 2f64.to_radians().sin_cos();
        let truth = |r: [f64; 2]| [c * r[0] - s * r[1] + 0.02, s * r[0] + c * r[1] - 0.015];
        let robot = [[0.25, -0.18], [0.25, 0.18], [0.05, -0.25], [0.05, 0.25], [-0.16, 0.17]];
        let pairs: Vec<_> = robot.iter().map(|r| (*r, truth(*r))).collect();
        let reg = Registration::fit(&pairs).unwrap();
        assert!(reg.rms_m < 1e-12 && reg.n_marks == 5);
        let p = [0.1, -0.07];
        let t = reg.to_table(p);
        let want = truth(p);
        assert!((t[0] - want[0]).abs() < 1e-12 && (t[1] - want[1]).abs() < 1e-12);
        let back = reg.to_robot(t).unwrap();
        assert!((back[0] - p[0]).abs() < 1e-12 && (back[1] - p[1]).abs() < 1e-12);
        assert!((reg.rotation() - 2f64.to_radians()).abs() < 1e-12);
        // One mark seen 3 mm off: a residual, and the fit still close.
        let mut noisy = pairs.clone();
        noisy[0].1[0] += 0.003;
        let reg = Registration::fit(&noisy).unwrap();
        assert!(reg.rms_m > 5e-4 && reg.max_m < 3e-3, "{reg:?}");
    }

    #[test]
    fn too_few_or_collinear_marks_are_refused() {
        let p = |x: f64, y: f64| ([x, y], [x, y]);
        assert_eq!(Registration::fit(&[p(0.0, 0.0), p(0.1, 0.0)]), Err(RegistrationError::TooFewMarks { n: 2 }));
        assert_eq!(Registration::fit(&[p(0.0, 0.0), p(0.1, 0.0), p(0.2, 0.0)]), Err(RegistrationError::Collinear));
        // Mirrored marks: a reflection, not a frame error.
        let mirrored = [([0.0, 0.0], [0.0, 0.0]), ([0.1, 0.0], [0.1, 0.0]), ([0.0, 0.1], [0.0, -0.1])];
        assert!(matches!(Registration::fit(&mirrored), Err(RegistrationError::NotNearRigid { .. })));
        let e = Registration::fit(&[p(0.0, 0.0), p(0.1, 0.0), ([f64::NAN, 0.0], [0.0, 0.0])]).unwrap_err();
        assert_eq!(e.to_string(), "registration: mark pair 2 is not finite");
    }
}
