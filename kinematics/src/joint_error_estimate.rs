//! [`JointErrorEstimate`]: the arm's kinematic error, identified from where
//! vision sees the pusher marker, for the part of visual servoing one marker
//! cannot see.
//!
//! Visual servoing shifts the commanded tip by the offset between the marker
//! vision sees and the marker the kinematics predict. That offset is the
//! marker's, not the tip's: a drifted arm also tilts the tool (times the
//! marker's height above the tip), and one camera cannot see the marker's
//! height error, which moves its image along the camera's line of sight. In
//! the Hoap-3's near box these leave 1.2-2.1 mm at the tip.
//!
//! Both come from the same few parameters as the offset itself: each joint's
//! zero (theta), DH `d` and DH `a` errors, `3 n` unknowns. Each vision sample
//! at joint angles `q` is two linear equations in them, through the
//! parameter Jacobian of the marker position (by finite differences of the
//! nominal chain, [`KinematicChain::with_error`]) and the sample's height
//! parallax:
//!
//! `offset_xy = (J_marker_xy + parallax * J_marker_z) p`.
//!
//! The estimate is the regularized least-squares `p` (a Gaussian prior on
//! each parameter, forgetting old samples slowly), and the tip correction is
//! what the marker offset misses: `(J_tip_xy - J_seen) p`, added to the
//! measured offset. With no samples it is zero, and servoing is what it was.
//!
//! It assumes vision reports true positions: a camera calibrated in the true
//! frame (while the arm matched its model, or by other means) and an arm
//! that drifted since. A robot-driven calibration pairs the image with the
//! nominal kinematics and so absorbs the error into its frame; what is left
//! is not a joint error, and fitting it does not help (`rt_control` runs the
//! estimate only with `--joint-error-estimate`).
//!
//! Fixed-size storage only (nalgebra static matrices): every method may run
//! in the 1 kHz loop; [`JointErrorEstimate::add`] costs `3 n + 1` walks of the
//! chain and a 21 x 21 Cholesky factorization.

use crate::kinematic_chain::{JointVector, KinematicChain};
use poke_contract::MAX_JOINTS;
use nalgebra::{SMatrix, SVector, Vector2};

/// Parameters: theta, d and a errors of up to [`MAX_JOINTS`] joints.
pub const PARAMS: usize = 3 * MAX_JOINTS;

type Row = SMatrix<f64, 1, PARAMS>;

/// Settings of a [`JointErrorEstimate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointErrorConfig {
    /// Prior standard deviation of each joint-zero error, rad.
    pub theta_sigma: f64,
    /// Prior standard deviation of each DH `d` and `a` error, m.
    pub length_sigma: f64,
    /// Standard deviation of one observed offset component, m.
    pub noise_sigma: f64,
    /// Weight kept by the older samples at each new one (1: no forgetting).
    pub forgetting: f64,
    /// A sample whose offset differs from the estimate's prediction by more
    /// than this is not used (an occluded marker, a bad frame), m; only once
    /// [`JointErrorConfig::min_samples`] were used.
    pub outlier: f64,
    /// Samples before the correction is applied.
    pub min_samples: usize,
}

impl Default for JointErrorConfig {
    fn default() -> Self {
        JointErrorConfig {
            theta_sigma: 2f64.to_radians(),
            length_sigma: 0.003,
            noise_sigma: 0.0003,
            forgetting: 0.999,
            outlier: 0.005,
            min_samples: 20,
        }
    }
}

/// The running estimate (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointErrorEstimate {
    config: JointErrorConfig,
    /// Information matrix and vector of the samples (without the prior).
    info: SMatrix<f64, PARAMS, PARAMS>,
    rhs: SVector<f64, PARAMS>,
    params: SVector<f64, PARAMS>,
    used: usize,
    rejected: usize,
}

/// Finite-difference steps: rad for theta, m for d and a.
const STEP_THETA: f64 = 1e-5;
const STEP_LENGTH: f64 = 1e-6;

impl JointErrorEstimate {
    /// No samples: the estimate is zero.
    pub fn new(config: JointErrorConfig) -> Self {
        JointErrorEstimate {
            config,
            info: SMatrix::zeros(),
            rhs: SVector::zeros(),
            params: SVector::zeros(),
            used: 0,
            rejected: 0,
        }
    }

    /// The estimated errors: theta (rad), then d (m), then a (m), per joint
    /// of a chain with `n` joints (`n <= MAX_JOINTS`).
    pub fn errors(&self, n: usize) -> ([f64; MAX_JOINTS], [f64; MAX_JOINTS], [f64; MAX_JOINTS]) {
        let (mut t, mut d, mut a) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
        for i in 0..n.min(MAX_JOINTS) {
            t[i] = self.params[i];
            d[i] = self.params[n + i];
            a[i] = self.params[2 * n + i];
        }
        (t, d, a)
    }

    /// Samples used, and rejected as outliers.
    pub fn samples(&self) -> (usize, usize) {
        (self.used, self.rejected)
    }

    /// The rows of the observed offset (x, y) at `q`: the marker's parameter
    /// Jacobian plus `parallax` times its z row; and the tip's x, y rows.
    fn rows(chain: &KinematicChain, q: &JointVector, parallax: [f64; 2]) -> ([Row; 2], [Row; 2]) {
        let n = chain.n();
        let (t0, m0) = chain.tip_and_marker(q);
        let mut seen = [Row::zeros(); 2];
        let mut tip = [Row::zeros(); 2];
        for k in 0..3 * n {
            let h = if k < n { STEP_THETA } else { STEP_LENGTH };
            let (t, m) = chain.with_error(k, h).tip_and_marker(q);
            let (dm, dt) = ((m - m0) / h, (t - t0) / h);
            for r in 0..2 {
                seen[r][k] = dm[r] + parallax[r] * dm.z;
                tip[r][k] = dt[r];
            }
        }
        (seen, tip)
    }

    /// One vision sample: at joint angles `q` of `chain` (the nominal chain
    /// of the tool whose marker was seen), vision saw the marker `offset`
    /// (x, y, m) from where the chain puts it, with `parallax`
    /// ([`poke_contract::PusherEstimate::height_parallax`]). Returns whether
    /// it was used.
    pub fn add(&mut self, chain: &KinematicChain, q: &JointVector, offset: [f64; 2], parallax: [f64; 2]) -> bool {
        if !(offset.iter().chain(parallax.iter()).all(|v| v.is_finite())) {
            return false;
        }
        let (seen, _) = Self::rows(chain, q, parallax);
        self.add_rows(&seen, chain.n(), offset)
    }

    /// [`JointErrorEstimate::add`], then [`JointErrorEstimate::tip_correction`]
    /// at the same `q` (the chain's parameter Jacobian computed once).
    pub fn add_and_correct(&mut self, chain: &KinematicChain, q: &JointVector, offset: [f64; 2], parallax: [f64; 2]) -> Vector2<f64> {
        if !(offset.iter().chain(parallax.iter()).all(|v| v.is_finite())) {
            return self.tip_correction(chain, q, parallax);
        }
        let (seen, tip) = Self::rows(chain, q, parallax);
        self.add_rows(&seen, chain.n(), offset);
        self.correction(&seen, &tip)
    }

    fn add_rows(&mut self, seen: &[Row; 2], n: usize, offset: [f64; 2]) -> bool {
        if self.used >= self.config.min_samples {
            let predicted = [(seen[0] * self.params)[0], (seen[1] * self.params)[0]];
            if (predicted[0] - offset[0]).hypot(predicted[1] - offset[1]) > self.config.outlier {
                self.rejected += 1;
                return false;
            }
        }
        let w = 1.0 / (self.config.noise_sigma * self.config.noise_sigma);
        self.info *= self.config.forgetting;
        self.rhs *= self.config.forgetting;
        for r in 0..2 {
            self.info += seen[r].transpose() * seen[r] * w;
            self.rhs += seen[r].transpose() * (offset[r] * w);
        }
        let mut a = self.info;
        for k in 0..PARAMS {
            let sigma = if k < n {
                self.config.theta_sigma
            } else if k < 3 * n {
                self.config.length_sigma
            } else {
                // Beyond the chain's joints: held at zero.
                1e-9
            };
            a[(k, k)] += 1.0 / (sigma * sigma);
        }
        if let Some(ch) = a.cholesky() {
            self.params = ch.solve(&self.rhs);
        }
        self.used += 1;
        true
    }

    /// What the marker offset misses of the tip's error at `q` (x, y, m):
    /// add it to the measured offset. Zero before `min_samples` samples.
    pub fn tip_correction(&self, chain: &KinematicChain, q: &JointVector, parallax: [f64; 2]) -> Vector2<f64> {
        if self.used < self.config.min_samples || !parallax.iter().all(|v| v.is_finite()) {
            return Vector2::zeros();
        }
        let (seen, tip) = Self::rows(chain, q, parallax);
        self.correction(&seen, &tip)
    }

    fn correction(&self, seen: &[Row; 2], tip: &[Row; 2]) -> Vector2<f64> {
        if self.used < self.config.min_samples {
            return Vector2::zeros();
        }
        Vector2::new(((tip[0] - seen[0]) * self.params)[0], ((tip[1] - seen[1]) * self.params)[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::companion_tip_map::drive_tip;
    use crate::task_controller::TaskController;
    use crate::test_support::{hoap3, ready_q};
    use nalgebra::Vector3;

    /// Where one camera, centred at `cam`, sees the true marker `mt` when it
    /// cuts the ray at the nominal marker height, and the parallax there.
    fn seen(cam: Vector3<f64>, mt: Vector3<f64>, nominal_z: f64) -> (Vector3<f64>, [f64; 2]) {
        let s = (cam.z - nominal_z) / (cam.z - mt.z);
        let p = cam + (mt - cam) * s;
        (p, [(p.x - cam.x) / (cam.z - nominal_z), (p.y - cam.y) / (cam.z - nominal_z)])
    }

    #[test]
    fn the_identified_errors_correct_what_the_marker_offset_misses_at_the_tip() {
        // The Hoap-3's nominal and drifted arms (its robot file's sim_error),
        // a camera above and behind the table; the arm visits ten points of
        // its near box and vision samples every centimetre of the way.
        let desc = hoap3();
        let nominal = KinematicChain::nominal(&desc, 0).unwrap();
        let truth = KinematicChain::perturbed(&desc, 0).unwrap();
        let cam = Vector3::new(-0.30, 0.0, 0.40);
        let mut ctl = TaskController::new(&desc, nominal).unwrap();
        let mut q = ready_q(&desc);
        let t = &desc.tools[0];
        let at = |fx: f64, fy: f64| {
            Vector3::new(
                t.reach_min[0] + fx * (t.reach_max[0] - t.reach_min[0]),
                t.reach_min[1] + fy * (t.reach_max[1] - t.reach_min[1]),
                desc.control.pushing_height,
            )
        };
        let mut est = JointErrorEstimate::new(JointErrorConfig::default());
        let (mut marker_only, mut corrected) = (0.0f64, 0.0f64);
        let points = [(0.7, 0.31), (0.2, 0.2), (0.5, 0.2), (0.8, 0.2), (0.2, 0.5), (0.5, 0.5), (0.8, 0.5), (0.2, 0.8), (0.5, 0.8), (0.8, 0.8)];
        // Two tours: the second is judged (the first one teaches).
        for (i, (fx, fy)) in points.iter().chain(points.iter()).copied().enumerate() {
            let goal = at(fx, fy);
            let start = nominal.tip(&q).position;
            let steps = (((goal - start).norm() / 0.01).ceil() as usize).max(1);
            for s in 1..=steps {
                drive_tip(&mut ctl, &nominal, &mut q, start + (goal - start) * (s as f64 / steps as f64), 20_000);
                let mn = nominal.marker_position(&q);
                let (p, parallax) = seen(cam, truth.marker_position(&q), mn.z);
                est.add(&nominal, &q, [p.x - mn.x, p.y - mn.y], parallax);
            }
            // At the point: the tip error, against the marker offset alone
            // and with the correction.
            let mn = nominal.marker_position(&q);
            let (p, parallax) = seen(cam, truth.marker_position(&q), mn.z);
            let e_tip = truth.tip(&q).position - nominal.tip(&q).position;
            let offset = Vector2::new(p.x - mn.x, p.y - mn.y);
            let fix = offset + est.tip_correction(&nominal, &q, parallax);
            let (a, b) = ((e_tip.xy() - offset).norm(), (e_tip.xy() - fix).norm());
            eprintln!("point {i}: tip missed by {:.2} mm with the marker offset, {:.2} mm corrected", a * 1e3, b * 1e3);
            if i >= points.len() {
                marker_only = marker_only.max(a);
                corrected = corrected.max(b);
            }
        }
        let (used, rejected) = est.samples();
        eprintln!("{used} samples used, {rejected} rejected; worst {:.2} mm -> {:.2} mm", marker_only * 1e3, corrected * 1e3);
        assert!(marker_only > 1.5e-3, "the marker offset alone should miss: {marker_only}");
        assert!(corrected < 0.4 * marker_only, "{corrected} vs {marker_only}");
        assert_eq!(rejected, 0);
    }

    #[test]
    fn no_samples_no_correction_and_bad_samples_are_refused() {
        let desc = hoap3();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let q = ready_q(&desc);
        let mut est = JointErrorEstimate::new(JointErrorConfig::default());
        assert_eq!(est.tip_correction(&chain, &q, [0.3, 0.1]), Vector2::zeros());
        assert!(!est.add(&chain, &q, [f64::NAN, 0.0], [0.0; 2]));
        assert!(!est.add(&chain, &q, [0.0, 0.0], [f64::INFINITY, 0.0]));
        assert_eq!(est.samples(), (0, 0));
        for _ in 0..25 {
            assert!(est.add(&chain, &q, [0.001, 0.0], [0.3, 0.0]));
        }
        // Far from what 25 consistent samples predict: an outlier.
        assert!(!est.add(&chain, &q, [0.02, 0.0], [0.3, 0.0]));
        assert_eq!(est.samples(), (25, 1));
        // One walk of the Jacobian for both: the same as the two calls.
        let (mut a, mut b) = (est, est);
        let c = a.add_and_correct(&chain, &q, [0.0012, 0.0001], [0.3, 0.0]);
        assert!(b.add(&chain, &q, [0.0012, 0.0001], [0.3, 0.0]));
        assert_eq!(a, b);
        assert_eq!(c, b.tip_correction(&chain, &q, [0.3, 0.0]));
    }
}
