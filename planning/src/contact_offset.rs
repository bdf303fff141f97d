//! Where the pusher meets the object, against where it was planned to: a running
//! estimate, from perception only, of the offset between the
//! perceived object and the commanded pusher.
//!
//! A robot-driven camera calibration maps the object into the robot's own
//! frame only up to what one camera can see: the arm's height error, for
//! example, shifts the perceived object along the camera's line of sight
//! (about 1.4 mm per mm of height error at the far side of the PA-10's table).
//! A push planned to travel 12 mm after contact then ends before it touches
//! the object, and a controller that shortens its pushes near a waypoint
//! stalls there.
//!
//! [`ContactOffset`] learns the offset, a vector in the table plane, from the
//! pokes themselves; each poke sees it along its push direction only:
//! - a poke that moved the object: the pusher travel at which the perceived
//!   object started to move ([`contact_onset_travel`]) minus the planned gap;
//! - a poke that left the object still, though the model predicted motion:
//!   a measurement a step beyond the current estimate along its push.
//!
//! The task plans the contact geometry of its next pokes at the perceived
//! pose shifted by the estimate.
//! Nothing here reads the simulator's ground truth or models pushing physics.

use learner::measure::PoseSample;
use nalgebra::{Matrix3, Vector3};

/// Settings of a [`ContactOffset`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactOffsetConfig {
    /// Largest offset, m (the estimate is clamped to this length). At most
    /// the poke geometry's `min_clearance` (a task clamps it so): the pusher
    /// descends that far from where it plans the object to be, so a larger
    /// shift that is wrong puts the descent on the object. It also bounds
    /// the lag and each onset measurement, which do not move the descent;
    /// 12 mm is the value evaluated for all three.
    pub max: f64,
    /// A poke that missed the object counts as a measurement this much beyond
    /// the current estimate along its push, m.
    pub miss_step: f64,
    /// Largest angle between a push and the inward normal at its planned
    /// contact for which a still object counts as a miss, rad. Beyond it the
    /// pusher slides along the face or moves away from it, and a still object
    /// says nothing about where the face is.
    pub miss_alpha_max: f64,
    /// Prior standard deviation of each component of the offset, m.
    pub prior_sigma: f64,
    /// Prior standard deviation of the lag, m.
    pub lag_prior_sigma: f64,
    /// Standard deviation of one onset measurement, m.
    pub measurement_sigma: f64,
    /// Random-walk standard deviation of each component of the offset per
    /// poke, m (the offset changes over the table).
    pub drift_sigma: f64,
    /// Random-walk standard deviation of the lag per poke, m.
    pub lag_drift_sigma: f64,
    /// Object displacement that marks the start of the motion, m.
    pub onset_threshold: f64,
    /// Onsets before this fraction of the gap are not measurements: the
    /// object moved before the push proper (touched during the descent).
    pub min_onset_fraction: f64,
}

impl Default for ContactOffsetConfig {
    fn default() -> Self {
        ContactOffsetConfig {
            // Was 0.025. Square runs wound it up to the clamp in most runs
            // (pokes that missed pushed it a step further each); at 25 mm the
            // pusher landed on the object during a descent elsewhere on the
            // table and dragged it 5 cm. Five models x camera seeds 1-3 with
            // the local correction: all targets met in 14 of 15 runs at
            // 0.025, 15 of 15 at 0.012.
            max: 0.012,
            miss_step: 0.008,
            miss_alpha_max: core::f64::consts::FRAC_PI_4,
            prior_sigma: 0.01,
            lag_prior_sigma: 0.005,
            measurement_sigma: 0.003,
            drift_sigma: 0.003,
            lag_drift_sigma: 0.001,
            onset_threshold: 0.0015,
            min_onset_fraction: 0.25,
        }
    }
}

/// The running estimate (see the module docs), a Kalman filter over three
/// unknowns that drift slowly (a random walk per poke):
/// - `d` (x, y in the table plane): the object's position in the pusher's
///   frame minus its perceived position; planning shifts the pose by it;
/// - `lag`: a contact delay the same in every direction (the controller's
///   start of the push, the onset detection, contact compliance); it
///   lengthens the push but does not move the contact geometry.
///
/// A poke along `u` measures `d . u + lag`. Pokes in one direction cannot
/// tell the two apart; pokes in several directions can.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactOffset {
    config: ContactOffsetConfig,
    theta: Vector3<f64>,
    p: Matrix3<f64>,
}

impl ContactOffset {
    /// A zero estimate with the prior covariance.
    pub fn new(config: ContactOffsetConfig) -> Self {
        ContactOffset { config, theta: Vector3::zeros(), p: Self::prior(&config) }
    }

    fn prior(c: &ContactOffsetConfig) -> Matrix3<f64> {
        let (v, l) = (c.prior_sigma * c.prior_sigma, c.lag_prior_sigma * c.lag_prior_sigma);
        Matrix3::from_diagonal(&Vector3::new(v, v, l))
    }

    /// The offset `d`, m: add it to a perceived position to get the position
    /// in the pusher's frame.
    /// Its length is at most `max`.
    pub fn offset(&self) -> [f64; 2] {
        let (x, y) = (self.theta[0], self.theta[1]);
        let s = (self.config.max / x.hypot(y).max(1e-12)).min(1.0);
        [x * s, y * s]
    }

    /// The direction-independent contact delay, m of pusher travel.
    /// At most `max` in magnitude.
    pub fn lag(&self) -> f64 {
        self.theta[2].clamp(-self.config.max, self.config.max)
    }

    /// Extra travel after contact to command, m: the lag, not below 0 (the
    /// offset `d` is taken care of by planning at the shifted pose).
    pub fn extra_travel(&self) -> f64 {
        self.lag().max(0.0)
    }

    /// The expected delay of the contact along `u` (unit), m: `d . u + lag`.
    pub fn along(&self, u: [f64; 2]) -> f64 {
        let d = self.offset();
        d[0] * u[0] + d[1] * u[1] + self.lag()
    }

    /// A poke along `u` (unit), planned at the pose shifted by the current
    /// `d`, moved the object after `onset_travel` of pusher travel, where its
    /// geometry put the contact at `gap`.
    pub fn moved(&mut self, u: [f64; 2], onset_travel: f64, gap: f64) {
        if !(onset_travel.is_finite() && gap.is_finite()) || onset_travel < self.config.min_onset_fraction * gap {
            return;
        }
        let m = self.config.max;
        let d = self.offset();
        let y = d[0] * u[0] + d[1] * u[1] + (onset_travel - gap).clamp(-m, m);
        self.update(u, y);
    }

    /// A poke along `u` (unit) with gap `gap` moved the object: measures where
    /// its motion started in the perceived `samples` ([`contact_onset_travel`],
    /// from the pose `before`, during the push from `push_start_ns` to
    /// `push_end_ns` at `speed`) and updates the estimate ([`Self::moved`]).
    /// No measurement if the samples do not show the start.
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &mut self,
        u: [f64; 2],
        gap: f64,
        samples: &[PoseSample],
        before: [f64; 3],
        push_start_ns: u64,
        push_end_ns: u64,
        speed: f64,
    ) {
        if let Some(onset) = contact_onset_travel(samples, before, push_start_ns, push_end_ns, speed, self.config.onset_threshold) {
            self.moved(u, onset, gap);
        }
    }

    /// A poke along `u` (unit), at `alpha` from the inward normal at its
    /// planned contact, predicted to move the object, left it still. Not a
    /// measurement when `|alpha|` exceeds `miss_alpha_max`.
    pub fn missed(&mut self, u: [f64; 2], alpha: f64) {
        let n = u[0].hypot(u[1]);
        if !(n > 1e-9 && alpha.abs() <= self.config.miss_alpha_max) {
            return;
        }
        let phi = Vector3::new(u[0] / n, u[1] / n, 1.0);
        let predicted = phi.dot(&self.theta);
        if predicted >= 2.0 * self.config.max {
            return; // no wind-up beyond what the outputs can use
        }
        let y = predicted + self.config.miss_step;
        self.update(u, y);
    }

    /// One scalar measurement `y = d . u + lag`.
    fn update(&mut self, u: [f64; 2], y: f64) {
        let n = u[0].hypot(u[1]);
        if !(n > 1e-9 && y.is_finite()) {
            return;
        }
        let phi = Vector3::new(u[0] / n, u[1] / n, 1.0);
        let r = self.config.measurement_sigma * self.config.measurement_sigma;
        let (q, ql) = (self.config.drift_sigma.powi(2), self.config.lag_drift_sigma.powi(2));
        let p = self.p + Matrix3::from_diagonal(&Vector3::new(q, q, ql));
        let pu = p * phi;
        let gain = pu / (phi.dot(&pu) + r);
        self.theta += gain * (y - phi.dot(&self.theta));
        self.p = p - gain * pu.transpose();
    }
}

/// The pusher travel from the push start at which the perceived object
/// started to move away from `before`, or `None` if no valid sample between
/// `push_start_ns` and `push_end_ns` shows it moved by `threshold`.
///
/// The displacement (position only) of the first sample past `threshold` and
/// of the one after it are extrapolated back to zero displacement (the object
/// moves at a nearly constant speed once pushed); the start is not put before
/// the last sample that had not moved (by a third of `threshold`). `speed` is the pusher speed (m/s).
pub fn contact_onset_travel(
    samples: &[PoseSample],
    before: [f64; 3],
    push_start_ns: u64,
    push_end_ns: u64,
    speed: f64,
    threshold: f64,
) -> Option<f64> {
    let during: Vec<(f64, f64)> = samples
        .iter()
        .filter(|s| s.valid && s.t_ns >= push_start_ns && s.t_ns <= push_end_ns)
        .map(|s| ((s.t_ns - push_start_ns) as f64 * 1e-9, (s.pose[0] - before[0]).hypot(s.pose[1] - before[1])))
        .collect();
    let k = during.iter().position(|&(_, d)| d > threshold)?;
    let (t1, d1) = during[k];
    let earliest = during[..k].iter().rev().find(|&&(_, d)| d < threshold / 3.0).map_or(0.0, |&(t, _)| t);
    let t0 = match during.get(k + 1) {
        Some(&(t2, d2)) if d2 > d1 => t1 - d1 * (t2 - t1) / (d2 - d1),
        _ => t1,
    };
    Some(t0.clamp(earliest, t1) * speed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_ms: u64, x: f64, valid: bool) -> PoseSample {
        PoseSample { t_ns: t_ms * 1_000_000, valid, pose: [x, 0.0, 0.0], velocity: [0.0; 3] }
    }

    #[test]
    fn onset_is_the_first_valid_sample_past_the_threshold() {
        // Pusher at 0.05 m/s from t = 1000 ms; the object starts to move at
        // 1400 ms (20 mm of travel) at 0.7 of the pusher speed.
        let mut s = Vec::new();
        for k in 0..40u64 {
            let t = 900 + 33 * k;
            let travel = (t as f64 - 1000.0) * 1e-3 * 0.05;
            let x = 0.7 * (travel - 0.02).max(0.0);
            s.push(sample(t, x, k != 18));
        }
        let onset = contact_onset_travel(&s, [0.0; 3], 1_000_000_000, 2_000_000_000, 0.05, 0.0015).unwrap();
        assert!((onset - 0.020).abs() < 0.0005, "{onset}");
    }

    #[test]
    fn onset_is_none_when_the_object_stays() {
        let s: Vec<_> = (0..30).map(|k| sample(1000 + 33 * k, 0.0005, true)).collect();
        assert_eq!(contact_onset_travel(&s, [0.0; 3], 1_000_000_000, 2_000_000_000, 0.05, 0.0015), None);
    }

    #[test]
    fn pokes_in_several_directions_recover_the_offset_and_the_lag() {
        let mut c = ContactOffset::new(ContactOffsetConfig::default());
        let truth = [0.008, -0.006];
        let lag = 0.004;
        let dot = |u: [f64; 2]| truth[0] * u[0] + truth[1] * u[1];
        for k in 0..12 {
            let a = k as f64 * 0.9;
            let u = [a.cos(), a.sin()];
            // The geometry was planned at the pose shifted by the current
            // estimate of d; the contact comes later by the rest of d . u
            // plus the lag.
            let d = c.offset();
            let onset = 0.02 + dot(u) - (d[0] * u[0] + d[1] * u[1]) + lag;
            c.moved(u, onset, 0.02);
        }
        let d = c.offset();
        assert!((d[0] - truth[0]).abs() < 5e-4 && (d[1] - truth[1]).abs() < 5e-4, "{d:?}");
        assert!((c.lag() - lag).abs() < 5e-4, "{}", c.lag());
    }

    #[test]
    fn misses_grow_the_expected_delay_along_the_push_within_bounds() {
        let mut c = ContactOffset::new(ContactOffsetConfig::default());
        c.missed([1.0, 0.0], 0.0);
        let first = c.along([1.0, 0.0]);
        assert!(first > 0.004 && first <= 0.008, "{first}");
        // Across the push: only the shared lag (half of the step) shows.
        assert!((c.along([0.0, 1.0]) - c.lag()).abs() < 1e-9);
        for _ in 0..40 {
            c.missed([1.0, 0.0], 0.0);
        }
        let max = ContactOffsetConfig::default().max;
        assert!((c.offset()[0].hypot(c.offset()[1]) - max).abs() < 1e-12, "the misses wind it up to the bound: {:?}", c.offset());
        assert!(c.lag().abs() <= max);
        let many = c.along([1.0, 0.0]);
        assert!(many > 2.0 * first, "{:?} {}", c.offset(), c.lag());
        c.moved([1.0, 0.0], f64::NAN, 0.02);
        assert!(c.offset()[0].is_finite());
        // Moved during the descent: not a measurement.
        let before = c;
        c.moved([1.0, 0.0], 0.001, 0.02);
        assert_eq!(c, before);
    }

    #[test]
    fn a_push_along_or_away_from_the_face_that_left_the_object_still_is_not_a_miss() {
        // Regression: in two failed `hoap3_point` runs, where no push along
        // the normal was reachable, 19 of 21 and 15 of 26 pokes left the
        // object still, 33 of those 34 at 47-157 deg from the normal. Counted as
        // misses they raised the lag to 20-25 mm, and in the second run the
        // next push that touched the object carried it 2 cm past the goal.
        let mut c = ContactOffset::new(ContactOffsetConfig::default());
        for alpha in [1.0, -1.6, 2.0, -3.0, f64::NAN] {
            c.missed([1.0, 0.0], alpha);
        }
        assert_eq!(c, ContactOffset::new(ContactOffsetConfig::default()));
        c.missed([1.0, 0.0], -0.7);
        assert!(c.along([1.0, 0.0]) > 0.004, "{}", c.along([1.0, 0.0]));
    }
}
