//! The object's response to one poke, measured from the perceived pose
//! stream (perception's `ObjectPoseEstimate`s; never the simulator's ground
//! truth): pure functions over time-stamped pose samples.
//!
//! # From displacements to the response
//!
//! The response of the data set is `[vx, vy, omega]`: the object's velocity in
//! its own frame at the start of the push, divided by the pusher's speed (see
//! the crate docs). It is measured here as displacements divided by the
//! pusher's travel after the nominal contact `s`:
//!
//! `vx, vy = R(-theta_before) (p_after - p_before) / s`, `omega = wrap(theta_after - theta_before) / s`.
//!
//! The two are the same thing under quasi-static motion, which the paper
//! relies on ("the objects are very light and the friction ... relatively
//! high", the velocity settles in under 200 ms): inertia is negligible, so the
//! object's velocity is the pusher's velocity times a function of the contact
//! configuration alone, `v_obj = J(phi, alpha) v_pusher`. At constant pusher
//! speed `v`, integrating over the contact phase gives
//! `delta x_obj = integral J v dt = mean(J) s`: displacement over travel is the
//! response averaged over the push, and equal to the instantaneous response
//! while the contact configuration changes little during the push. The
//! displacement is rotated into the object frame at the start (the chord of
//! the motion): for a heading change `dtheta` its direction lies `dtheta / 2`
//! from the initial velocity of a constant-twist motion, so short pushes
//! (3 cm) keep that difference small.
//!
//! Pokes that point away from the object leave it still and give `[0, 0, 0]`.

use crate::record::quality;
use poke_contract::ObjectPoseEstimate;

/// Most samples a [`SettleDetector`] window holds.
pub const MAX_SETTLE_WINDOW: usize = 16;

/// One perceived object pose.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseSample {
    /// Exposure time of the camera frame, robot time, ns.
    pub t_ns: u64,
    /// True if perception found both markers (the pose may be used).
    pub valid: bool,
    /// Pose in `world`: x (m), y (m), heading (rad).
    pub pose: [f64; 3],
    /// Perception's filtered velocity: vx, vy (m/s), omega (rad/s).
    pub velocity: [f64; 3],
}

impl From<&ObjectPoseEstimate> for PoseSample {
    fn from(e: &ObjectPoseEstimate) -> Self {
        let finite = e.pose.iter().chain(e.velocity.iter()).all(|v| v.is_finite());
        PoseSample { t_ns: e.stamp.t_ns, valid: e.valid == 1 && finite, pose: e.pose, velocity: e.velocity }
    }
}

/// Thresholds of the measurement (a TOML table; every key optional).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasureConfig {
    /// Consecutive valid samples a settled pose is averaged over (2..=16).
    pub settle_samples: usize,
    /// Largest distance of a window sample from the window's mean position, m.
    pub settle_position_tol: f64,
    /// Largest heading difference of a window sample from the window's mean, rad.
    pub settle_heading_tol: f64,
    /// Largest filtered speed of a window sample, m/s.
    pub settle_speed: f64,
    /// Largest filtered angular speed of a window sample, rad/s.
    pub settle_rate: f64,
    /// Valid samples before the push start averaged into the pose before.
    pub before_samples: usize,
    /// The pose after is taken from samples at least this long after the push end, ns.
    pub after_delay_ns: u64,
}

impl Default for MeasureConfig {
    fn default() -> Self {
        MeasureConfig {
            settle_samples: 5,
            settle_position_tol: 0.001,
            settle_heading_tol: 0.01,
            settle_speed: 0.005,
            settle_rate: 0.05,
            before_samples: 3,
            after_delay_ns: 250_000_000,
        }
    }
}

/// A value of [`MeasureConfig`] or of a measurement's input out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeasureError {
    /// A configuration field is out of range.
    #[error("measure.{field} = {value}: must be {allowed}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The pusher's travel after contact is not finite and > 0.
    #[error("travel after contact = {value} m: must be finite and > 0")]
    Travel {
        /// The travel, m.
        value: f64,
    },
    /// No valid sample before the push start.
    #[error("no valid object pose before the push start (t = {push_start_ns} ns)")]
    NoPoseBefore {
        /// The push start, ns.
        push_start_ns: u64,
    },
    /// No settled window of valid samples after the push end + delay.
    #[error("object pose not settled after the push: {samples} samples after the delay, {valid} valid")]
    NotSettledAfter {
        /// Samples at or after the push end + delay.
        samples: usize,
        /// How many of them were valid.
        valid: usize,
    },
}


impl MeasureConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), MeasureError> {
        let err = |field, value: f64, allowed| Err(MeasureError::Config { field, value, allowed });
        if !(2..=MAX_SETTLE_WINDOW).contains(&self.settle_samples) {
            return err("settle_samples", self.settle_samples as f64, "in 2..=16");
        }
        if !(1..=MAX_SETTLE_WINDOW).contains(&self.before_samples) {
            return err("before_samples", self.before_samples as f64, "in 1..=16");
        }
        for (field, v) in [
            ("settle_position_tol", self.settle_position_tol),
            ("settle_heading_tol", self.settle_heading_tol),
            ("settle_speed", self.settle_speed),
            ("settle_rate", self.settle_rate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return err(field, v, "finite and > 0");
            }
        }
        Ok(())
    }
}

/// An angle wrapped to `(-pi, pi]` (the `%` form of [`poke_numeric::wrap_angle`]).
pub use poke_numeric::wrap_angle;

/// Mean pose of samples (heading averaged as differences from the first).
fn mean_pose<'a>(samples: impl Iterator<Item = &'a PoseSample>) -> Option<[f64; 3]> {
    let (mut n, mut sx, mut sy, mut sd, mut h0) = (0usize, 0.0, 0.0, 0.0, None);
    for s in samples {
        let h0 = *h0.get_or_insert(s.pose[2]);
        sx += s.pose[0];
        sy += s.pose[1];
        sd += wrap_angle(s.pose[2] - h0);
        n += 1;
    }
    let h0 = h0?;
    let k = n as f64;
    Some([sx / k, sy / k, wrap_angle(h0 + sd / k)])
}

/// The response `[vx, vy, omega]` of an object that moved from `before` to
/// `after` (`[x, y, heading]`, `world`) while the pusher travelled `travel`
/// (m) after contact: the displacement rotated into the object frame at
/// `before`, and the heading change, each divided by `travel`.
pub fn response_from_poses(before: [f64; 3], after: [f64; 3], travel: f64) -> [f64; 3] {
    let (s, c) = before[2].sin_cos();
    let d = [after[0] - before[0], after[1] - before[1]];
    let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
    [local[0] / travel, local[1] / travel, wrap_angle(after[2] - before[2]) / travel]
}

/// The last up to [`MAX_SETTLE_WINDOW`] samples, oldest first, in a fixed array.
#[derive(Debug, Clone, Copy)]
struct Window {
    items: [PoseSample; MAX_SETTLE_WINDOW],
    head: usize,
    len: usize,
}

impl Window {
    fn new() -> Self {
        Window { items: [PoseSample::default(); MAX_SETTLE_WINDOW], head: 0, len: 0 }
    }
    fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }
    /// Appends `s`, dropping the oldest sample if `capacity` are held.
    fn push(&mut self, s: PoseSample, capacity: usize) {
        let capacity = capacity.clamp(1, MAX_SETTLE_WINDOW);
        while self.len >= capacity {
            self.head = (self.head + 1) % MAX_SETTLE_WINDOW;
            self.len -= 1;
        }
        self.items[(self.head + self.len) % MAX_SETTLE_WINDOW] = s;
        self.len += 1;
    }
    fn iter(&self) -> impl Iterator<Item = &PoseSample> {
        (0..self.len).map(move |i| &self.items[(self.head + i) % MAX_SETTLE_WINDOW])
    }
}

/// Recognizes a settled object in a stream of samples: the last
/// `settle_samples` are all valid, within the tolerances of their mean, and
/// slow. Fixed-size storage, no allocation.
#[derive(Debug, Clone)]
pub struct SettleDetector {
    config: MeasureConfig,
    window: Window,
}

impl SettleDetector {
    /// A detector with `config`'s thresholds.
    pub fn new(config: &MeasureConfig) -> Result<Self, MeasureError> {
        config.validate()?;
        Ok(SettleDetector { config: config.clone(), window: Window::new() })
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.window.clear();
    }

    /// Adds a sample; returns the settled pose (the window's mean) if the
    /// object is settled now. An invalid sample empties the window.
    pub fn push(&mut self, s: PoseSample) -> Option<[f64; 3]> {
        if !s.valid {
            self.window.clear();
            return None;
        }
        self.window.push(s, self.config.settle_samples);
        self.settled()
    }

    /// The settled pose if the current window qualifies.
    pub fn settled(&self) -> Option<[f64; 3]> {
        let c = &self.config;
        if self.window.len < c.settle_samples {
            return None;
        }
        let mean = mean_pose(self.window.iter())?;
        let ok = self.window.iter().all(|s| {
            (s.pose[0] - mean[0]).hypot(s.pose[1] - mean[1]) <= c.settle_position_tol
                && wrap_angle(s.pose[2] - mean[2]).abs() <= c.settle_heading_tol
                && s.velocity[0].hypot(s.velocity[1]) <= c.settle_speed
                && s.velocity[2].abs() <= c.settle_rate
        });
        ok.then_some(mean)
    }
}

/// The measured outcome of one poke.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PokeMeasurement {
    /// Pose before the push (mean of the last valid samples before its start).
    pub before: [f64; 3],
    /// Settled pose after the push.
    pub after: [f64; 3],
    /// `[vx, vy, omega]` (see the module docs).
    pub response: [f64; 3],
    /// [`quality`] bits: VALID (the poses before and after were measured and
    /// the response is finite), plus MARKER_LOST if any sample from the push
    /// start to the push end + delay was invalid. The response needs only the
    /// poses before and after, so a poke whose markers were hidden for a while
    /// during the push (the arm between the camera and the object) is still
    /// usable; MARKER_LOST lets a user filter such pokes out.
    pub flags: u32,
    /// Invalid samples from the push start to the push end + delay.
    pub invalid_samples: usize,
    /// Exposure time of the last sample of the settled window after, ns.
    pub t_after_ns: u64,
}

impl PokeMeasurement {
    /// Measures one poke from `samples` (in time order) around a push from
    /// `push_start_ns` to `push_end_ns` (robot time) during which the pusher
    /// travelled `travel` after the nominal contact (m).
    pub fn from_samples(
        samples: &[PoseSample],
        push_start_ns: u64,
        push_end_ns: u64,
        travel: f64,
        config: &MeasureConfig,
    ) -> Result<Self, MeasureError> {
        config.validate()?;
        if !(travel.is_finite() && travel > 0.0) {
            return Err(MeasureError::Travel { value: travel });
        }
        let before_n = config.before_samples;
        let mut before_set = Window::new();
        for s in samples.iter().filter(|s| s.valid && s.t_ns < push_start_ns) {
            before_set.push(*s, before_n);
        }
        let before = mean_pose(before_set.iter()).ok_or(MeasureError::NoPoseBefore { push_start_ns })?;
        let after_from = push_end_ns.saturating_add(config.after_delay_ns);
        let invalid_samples =
            samples.iter().filter(|s| s.t_ns >= push_start_ns && s.t_ns < after_from && !s.valid).count();
        let mut detector = SettleDetector::new(config)?;
        let (mut n_after, mut n_valid) = (0usize, 0usize);
        let mut after = None;
        for s in samples.iter().filter(|s| s.t_ns >= after_from) {
            n_after += 1;
            n_valid += s.valid as usize;
            if let Some(p) = detector.push(*s) {
                after = Some((p, s.t_ns));
                break;
            }
        }
        let (after, t_after_ns) = after.ok_or(MeasureError::NotSettledAfter { samples: n_after, valid: n_valid })?;
        let response = response_from_poses(before, after, travel);
        let mut flags = if response.iter().all(|v| v.is_finite()) { quality::VALID } else { 0 };
        if invalid_samples > 0 {
            flags |= quality::MARKER_LOST;
        }
        Ok(PokeMeasurement {
            before,
            after,
            response,
            flags,
            invalid_samples,
            t_after_ns,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    const MS: u64 = 1_000_000;

    /// A pose stream at 30 Hz: still at `a` until `t0`, moving linearly to `b`
    /// until `t1`, still at `b` after.
    fn stream(a: [f64; 3], b: [f64; 3], t0: u64, t1: u64, until: u64) -> Vec<PoseSample> {
        let mut v = Vec::new();
        let mut t = 0;
        while t < until {
            let f = if t <= t0 { 0.0 } else if t >= t1 { 1.0 } else { (t - t0) as f64 / (t1 - t0) as f64 };
            let pose = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
            let moving = t > t0 && t < t1;
            let dt = (t1 - t0) as f64 * 1e-9;
            let velocity = if moving {
                [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt, (b[2] - a[2]) / dt]
            } else {
                [0.0; 3]
            };
            v.push(PoseSample { t_ns: t, valid: true, pose, velocity });
            t += 33_333_333;
        }
        v
    }

    #[test]
    fn a_known_displacement_gives_the_known_response() {
        // Heading 90 deg: a world +y move is object +x. 6 mm along world +y,
        // 3 mm along world -x, +0.06 rad, during 3 cm of pusher travel.
        let a = [0.01, 0.02, PI / 2.0];
        let b = [0.01 - 0.003, 0.02 + 0.006, PI / 2.0 + 0.06];
        let s = stream(a, b, 1000 * MS, 1600 * MS, 3000 * MS);
        let m = PokeMeasurement::from_samples(&s, 1000 * MS, 1600 * MS, 0.03, &MeasureConfig::default()).unwrap();
        assert_eq!(m.flags, quality::VALID);
        let expected = [0.006 / 0.03, 0.003 / 0.03, 0.06 / 0.03];
        for k in 0..3 {
            assert!((m.response[k] - expected[k]).abs() < 1e-9, "{k}: {:?} vs {expected:?}", m.response);
        }
        // The pose after comes from samples >= 250 ms after the push end.
        assert!(m.t_after_ns >= 1850 * MS);
        assert!((m.before[2] - PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn heading_change_across_pi_is_wrapped() {
        let r = response_from_poses([0.0, 0.0, PI - 0.01], [0.0, 0.0, -PI + 0.02], 0.03);
        assert!((r[2] - 0.03 / 0.03).abs() < 1e-9, "{r:?}");
        let still = response_from_poses([0.1, -0.1, 2.0], [0.1, -0.1, 2.0], 0.05);
        assert_eq!(still, [0.0, 0.0, 0.0]);
    }

    #[test]
    fn lost_markers_during_the_push_are_flagged_and_missing_poses_refused() {
        let a = [0.0, 0.0, 0.0];
        let b = [0.01, 0.0, 0.0];
        let mut s = stream(a, b, 1000 * MS, 1500 * MS, 3000 * MS);
        for x in s.iter_mut().filter(|x| x.t_ns > 1100 * MS && x.t_ns < 1300 * MS) {
            x.valid = false;
        }
        let m = PokeMeasurement::from_samples(&s, 1000 * MS, 1500 * MS, 0.02, &MeasureConfig::default()).unwrap();
        assert_eq!(m.flags, quality::VALID | quality::MARKER_LOST);
        assert!(m.invalid_samples >= 5);
        assert!((m.response[0] - 0.5).abs() < 1e-9);
        let e = PokeMeasurement::from_samples(&s, 0, 1500 * MS, 0.02, &MeasureConfig::default()).unwrap_err();
        assert_eq!(e, MeasureError::NoPoseBefore { push_start_ns: 0 });
        // Nothing after the push end: not settled.
        let e = PokeMeasurement::from_samples(&s[..40], 1000 * MS, 1500 * MS, 0.02, &MeasureConfig::default())
            .unwrap_err();
        assert!(matches!(e, MeasureError::NotSettledAfter { .. }), "{e}");
        let e = PokeMeasurement::from_samples(&s, 1000 * MS, 1500 * MS, 0.0, &MeasureConfig::default()).unwrap_err();
        assert_eq!(e.to_string(), "travel after contact = 0 m: must be finite and > 0");
    }

    #[test]
    fn settle_detector_needs_consecutive_still_valid_samples() {
        let cfg = MeasureConfig::default();
        let mut d = SettleDetector::new(&cfg).unwrap();
        let still = |t: u64, x: f64| PoseSample { t_ns: t, valid: true, pose: [x, 0.0, 0.0], velocity: [0.0; 3] };
        for i in 0..4 {
            assert!(d.push(still(i, 0.0)).is_none());
        }
        assert!(d.push(still(4, 0.0)).is_some());
        // One invalid sample restarts the window.
        assert!(d.push(PoseSample { valid: false, ..still(5, 0.0) }).is_none());
        for i in 6..10 {
            assert!(d.push(still(i, 0.0)).is_none());
        }
        assert!(d.push(still(10, 0.0005)).is_some());
        // Moving 2 mm per sample is not settled.
        d.clear();
        for i in 0..10 {
            assert!(d.push(still(i, 0.002 * i as f64)).is_none());
        }
        // A fast filtered velocity is not settled either.
        d.clear();
        for i in 0..10 {
            assert!(d.push(PoseSample { velocity: [0.02, 0.0, 0.0], ..still(i, 0.0) }).is_none());
        }
        let e = SettleDetector::new(&MeasureConfig { settle_samples: 40, ..cfg }).unwrap_err();
        assert_eq!(e.to_string(), "measure.settle_samples = 40: must be in 2..=16");
    }
}
