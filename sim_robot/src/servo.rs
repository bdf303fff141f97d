//! Simulated joint servos and encoders.
//!
//! Each joint follows its commanded velocity with a first-order lag, limited
//! in velocity and acceleration, inside its position limits. A position
//! command becomes a velocity toward the target. The encoders are quantized
//! (Hoap-3: 209 pulses per degree) and the reported velocity is estimated
//! from encoder counts with a first-order filter, as the hardware does.
//!
//! Everything here uses fixed-size arrays: [`ServoArray::step`] does not
//! allocate, lock or log, and is meant for the 1 kHz loop.

use serde::Deserialize;

pub use poke_hardware::{ServoCommand, ServoMode, MAX_SERVO_JOINTS};

/// Hoap-3 encoder resolution: 209 pulses per degree, in pulses per radian.
pub const HOAP3_PULSES_PER_RAD: f64 = 209.0 * 180.0 / core::f64::consts::PI;

/// A joint is "at its limit" when its encoder position is within this
/// distance of `min` or `max`, rad (0.1°, the contract's `AT_LIMIT` flag).
pub const AT_LIMIT_TOLERANCE: f64 = 0.1 * core::f64::consts::PI / 180.0;

/// Parameters of one simulated joint servo.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointServoParams {
    /// Lower position limit, rad.
    pub min: f64,
    /// Upper position limit, rad (> `min`).
    pub max: f64,
    /// Velocity limit, rad/s (> 0).
    pub max_velocity: f64,
    /// Acceleration limit, rad/s² (> 0).
    pub max_acceleration: f64,
    /// Time constant of the first-order velocity response, s (≥ 0; 0 = no lag).
    pub time_constant_s: f64,
    /// Encoder resolution, pulses per radian (> 0; Hoap-3: [`HOAP3_PULSES_PER_RAD`]).
    pub pulses_per_rad: f64,
}

/// Parameters shared by all joints of a [`ServoArray`] (`[servo]` of `config/sim.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoArrayParams {
    /// Time constant of the encoder velocity estimate filter, s (≥ 0; 0 = raw differences).
    pub velocity_filter_s: f64,
    /// Gain turning a position error into a velocity in position mode, 1/s
    /// (> 0). Per joint it is capped at `1 / (4 time_constant_s)`, which makes
    /// the position loop critically damped (no overshoot).
    pub position_gain: f64,
}

impl Default for ServoArrayParams {
    fn default() -> Self {
        ServoArrayParams { velocity_filter_s: 0.005, position_gain: 40.0 }
    }
}

/// Why servo parameters or positions were refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ServoError {
    /// The joint count is 0 or above [`MAX_SERVO_JOINTS`].
    #[error("joint count = {n}: must be in 1..={MAX_SERVO_JOINTS}")]
    JointCount {
        /// Number of joints given.
        n: usize,
    },
    /// A joint parameter is out of its range.
    #[error("joint[{joint}].{field} = {value} {unit}: {rule}")]
    JointParam {
        /// Joint index.
        joint: usize,
        /// Parameter name.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// Unit of the value.
        unit: &'static str,
        /// The rule, e.g. `must be > 0`.
        rule: &'static str,
    },
    /// An array parameter is out of its range.
    #[error("servo.{field} = {value} {unit}: {rule}")]
    ArrayParam {
        /// Parameter name.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// Unit of the value.
        unit: &'static str,
        /// The rule.
        rule: &'static str,
    },
    /// A position (initial or reset) is not finite or outside the joint limits.
    #[error("position[{joint}] = {value} rad: must be finite and in [{min}, {max}] rad")]
    Position {
        /// Joint index.
        joint: usize,
        /// The offending position, rad.
        value: f64,
        /// Lower limit, rad.
        min: f64,
        /// Upper limit, rad.
        max: f64,
    },
    /// A position slice has the wrong length.
    #[error("positions: {given} given: robot has {expected} joints")]
    PositionCount {
        /// Length given.
        given: usize,
        /// Joint count.
        expected: usize,
    },
}


impl JointServoParams {
    /// Checks the parameters of joint `joint`.
    pub fn validate(&self, joint: usize) -> Result<(), ServoError> {
        let err = |field, value, unit, rule| Err(ServoError::JointParam { joint, field, value, unit, rule });
        // The command limits are the hardware interface's rule; the servo adds its dynamics.
        let limits = poke_hardware::JointLimits { min: self.min, max: self.max, max_velocity: self.max_velocity };
        if let Err(poke_hardware::LimitsError::Joint { field, value, unit, rule, .. }) = limits.validate(joint) {
            return err(field, value, unit, rule);
        }
        if !(self.max_acceleration.is_finite() && self.max_acceleration > 0.0) {
            return err("max_acceleration", self.max_acceleration, "rad/s^2", "must be finite and > 0");
        }
        if !(self.time_constant_s.is_finite() && self.time_constant_s >= 0.0) {
            return err("time_constant_s", self.time_constant_s, "s", "must be finite and >= 0");
        }
        if !(self.pulses_per_rad.is_finite() && self.pulses_per_rad > 0.0) {
            return err("pulses_per_rad", self.pulses_per_rad, "1/rad", "must be finite and > 0");
        }
        Ok(())
    }
}

impl ServoArrayParams {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ServoError> {
        if !(self.velocity_filter_s.is_finite() && self.velocity_filter_s >= 0.0) {
            return Err(ServoError::ArrayParam { field: "velocity_filter_s", value: self.velocity_filter_s, unit: "s", rule: "must be finite and >= 0" });
        }
        if !(self.position_gain.is_finite() && self.position_gain > 0.0) {
            return Err(ServoError::ArrayParam { field: "position_gain", value: self.position_gain, unit: "1/s", rule: "must be finite and > 0" });
        }
        Ok(())
    }
}

const UNUSED_JOINT: JointServoParams = JointServoParams {
    min: 0.0,
    max: 0.0,
    max_velocity: 0.0,
    max_acceleration: 0.0,
    time_constant_s: 0.0,
    pulses_per_rad: 1.0,
};

/// Up to [`MAX_SERVO_JOINTS`] simulated joint servos with encoders.
#[derive(Debug, Clone)]
pub struct ServoArray {
    n: usize,
    joints: [JointServoParams; MAX_SERVO_JOINTS],
    array: ServoArrayParams,
    q: [f64; MAX_SERVO_JOINTS],
    v: [f64; MAX_SERVO_JOINTS],
    counts: [i64; MAX_SERVO_JOINTS],
    v_est: [f64; MAX_SERVO_JOINTS],
}

impl ServoArray {
    /// Creates the servos of `joints` at rest at `initial` positions (rad).
    pub fn new(joints: &[JointServoParams], array: &ServoArrayParams, initial: &[f64]) -> Result<Self, ServoError> {
        let n = joints.len();
        if n == 0 || n > MAX_SERVO_JOINTS {
            return Err(ServoError::JointCount { n });
        }
        for (i, j) in joints.iter().enumerate() {
            j.validate(i)?;
        }
        array.validate()?;
        let mut params = [UNUSED_JOINT; MAX_SERVO_JOINTS];
        params[..n].copy_from_slice(joints);
        let mut s = ServoArray {
            n,
            joints: params,
            array: *array,
            q: [0.0; MAX_SERVO_JOINTS],
            v: [0.0; MAX_SERVO_JOINTS],
            counts: [0; MAX_SERVO_JOINTS],
            v_est: [0.0; MAX_SERVO_JOINTS],
        };
        s.set_positions(initial)?;
        Ok(s)
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.n
    }

    /// The joints' parameters.
    pub fn joint_params(&self) -> &[JointServoParams] {
        &self.joints[..self.n]
    }

    /// Puts the joints at rest at `q` (rad), e.g. on a simulator reset.
    /// Refused (state unchanged) if a position is not finite or outside its limits.
    pub fn set_positions(&mut self, q: &[f64]) -> Result<(), ServoError> {
        if q.len() != self.n {
            return Err(ServoError::PositionCount { given: q.len(), expected: self.n });
        }
        for (i, (&qi, p)) in q.iter().zip(&self.joints).enumerate() {
            if !(qi.is_finite() && qi >= p.min && qi <= p.max) {
                return Err(ServoError::Position { joint: i, value: qi, min: p.min, max: p.max });
            }
        }
        for i in 0..self.n {
            self.q[i] = q[i];
            self.v[i] = 0.0;
            self.counts[i] = self.quantize(i, q[i]);
            self.v_est[i] = 0.0;
        }
        Ok(())
    }

    fn quantize(&self, i: usize, q: f64) -> i64 {
        // q is finite and inside the limits, so the product is finite and
        // small; the cast saturates anyway.
        (q * self.joints[i].pulses_per_rad).round() as i64
    }

    /// Advances every joint by `dt` seconds following `cmd`. A non-finite or
    /// non-positive `dt` does nothing; a non-finite command value is
    /// treated as zero velocity (the validator rejects those before).
    pub fn step(&mut self, cmd: &ServoCommand, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let filter_alpha = if self.array.velocity_filter_s > 0.0 {
            1.0 - (-dt / self.array.velocity_filter_s).exp()
        } else {
            1.0
        };
        for i in 0..self.n {
            let p = self.joints[i];
            let q = self.q[i];
            let v = self.v[i];
            let c = cmd.value[i];
            // Target velocity.
            let mut vt = if !c.is_finite() {
                0.0
            } else {
                match cmd.mode {
                    ServoMode::Velocity => c,
                    ServoMode::Position => {
                        let e = c.clamp(p.min, p.max) - q;
                        // Proportional, with the gain capped at 1/(4 tau) so
                        // the loop through the first-order lag is at least
                        // critically damped, and never faster than what
                        // stops at the target under the acceleration limit.
                        let gain = if p.time_constant_s > 0.0 {
                            self.array.position_gain.min(0.25 / p.time_constant_s)
                        } else {
                            self.array.position_gain
                        };
                        let vp = gain * e.abs();
                        let vstop = (2.0 * p.max_acceleration * e.abs()).sqrt();
                        vp.min(vstop).copysign(e)
                    }
                }
            };
            vt = vt.clamp(-p.max_velocity, p.max_velocity);
            // First-order lag, limited in acceleration.
            let lag = if p.time_constant_s > 0.0 { 1.0 - (-dt / p.time_constant_s).exp() } else { 1.0 };
            let dv_max = p.max_acceleration * dt;
            let dv = ((vt - v) * lag).clamp(-dv_max, dv_max);
            let mut v_new = (v + dv).clamp(-p.max_velocity, p.max_velocity);
            let mut q_new = q + v_new * dt;
            // Joint limits: clamp, and zero the velocity into the limit.
            if q_new >= p.max {
                q_new = p.max;
                if v_new > 0.0 {
                    v_new = 0.0;
                }
            } else if q_new <= p.min {
                q_new = p.min;
                if v_new < 0.0 {
                    v_new = 0.0;
                }
            }
            self.q[i] = q_new;
            self.v[i] = v_new;
            // Encoder and velocity estimate from counts.
            let counts = self.quantize(i, q_new);
            let raw = (counts - self.counts[i]) as f64 / p.pulses_per_rad / dt;
            self.counts[i] = counts;
            self.v_est[i] += filter_alpha * (raw - self.v_est[i]);
        }
    }

    /// True joint positions, rad (unused slots 0). Simulation truth only.
    pub fn true_positions(&self) -> [f64; MAX_SERVO_JOINTS] {
        self.q
    }

    /// True joint velocities, rad/s (unused slots 0). Simulation truth only.
    pub fn true_velocities(&self) -> [f64; MAX_SERVO_JOINTS] {
        self.v
    }

    /// Encoder counts (unused slots 0).
    pub fn encoder_counts(&self) -> [i64; MAX_SERVO_JOINTS] {
        self.counts
    }

    /// Joint positions as the encoders report them, rad: counts / pulses_per_rad.
    pub fn encoder_positions(&self) -> [f64; MAX_SERVO_JOINTS] {
        let mut out = [0.0; MAX_SERVO_JOINTS];
        for i in 0..self.n {
            out[i] = self.counts[i] as f64 / self.joints[i].pulses_per_rad;
        }
        out
    }

    /// Joint velocities estimated from encoder counts (filtered), rad/s.
    pub fn velocities(&self) -> [f64; MAX_SERVO_JOINTS] {
        self.v_est
    }

    /// Bit `i` set when joint `i`'s encoder position is within
    /// [`AT_LIMIT_TOLERANCE`] of its `min` or `max`.
    pub fn at_limit_mask(&self) -> u32 {
        let enc = self.encoder_positions();
        let mut mask = 0;
        for i in 0..self.n {
            let p = &self.joints[i];
            if enc[i] <= p.min + AT_LIMIT_TOLERANCE || enc[i] >= p.max - AT_LIMIT_TOLERANCE {
                mask |= 1 << i;
            }
        }
        mask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint() -> JointServoParams {
        JointServoParams {
            min: -1.5,
            max: 1.5,
            max_velocity: 2.0,
            max_acceleration: 1000.0,
            time_constant_s: 0.02,
            pulses_per_rad: HOAP3_PULSES_PER_RAD,
        }
    }

    fn array(j: JointServoParams) -> ServoArray {
        ServoArray::new(&[j], &ServoArrayParams { velocity_filter_s: 0.005, position_gain: 40.0 }, &[0.0]).unwrap()
    }

    #[test]
    fn first_order_velocity_response() {
        let mut s = array(joint());
        let cmd = ServoCommand::velocity(&[0.5]);
        let mut q_expect = 0.0;
        for k in 1..=60 {
            s.step(&cmd, 0.001);
            let v_expect = 0.5 * (1.0 - (-(k as f64) * 0.001 / 0.02).exp());
            q_expect += v_expect * 0.001;
            assert!((s.true_velocities()[0] - v_expect).abs() < 1e-12, "k={k}");
        }
        // After one time constant (20 ms) the velocity is 63.2 % of the step.
        assert!((s.true_positions()[0] - q_expect).abs() < 1e-12);
    }

    #[test]
    fn velocity_limit_holds() {
        let mut s = array(joint());
        let cmd = ServoCommand::velocity(&[10.0]);
        let mut vmax: f64 = 0.0;
        for _ in 0..300 {
            s.step(&cmd, 0.001);
            vmax = vmax.max(s.true_velocities()[0]);
        }
        assert!(vmax <= 2.0 + 1e-12, "{vmax}");
        assert!(s.true_velocities()[0] > 1.99);
    }

    #[test]
    fn acceleration_limit_holds() {
        let mut j = joint();
        j.time_constant_s = 0.0;
        j.max_acceleration = 10.0;
        let mut s = array(j);
        let cmd = ServoCommand::velocity(&[1.0]);
        for _ in 0..50 {
            s.step(&cmd, 0.001);
        }
        assert!((s.true_velocities()[0] - 0.5).abs() < 1e-12, "{}", s.true_velocities()[0]);
        for _ in 0..100 {
            s.step(&cmd, 0.001);
        }
        assert!((s.true_velocities()[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn joint_limit_clamps_and_zeroes_velocity() {
        let mut s = array(joint());
        let cmd = ServoCommand::velocity(&[2.0]);
        for _ in 0..2000 {
            s.step(&cmd, 0.001);
            assert!(s.true_positions()[0] <= 1.5);
        }
        assert_eq!(s.true_positions()[0], 1.5);
        assert_eq!(s.true_velocities()[0], 0.0);
        assert_eq!(s.at_limit_mask(), 1);
        // Moving back out of the limit works.
        let back = ServoCommand::velocity(&[-1.0]);
        for _ in 0..200 {
            s.step(&back, 0.001);
        }
        assert!(s.true_positions()[0] < 1.4);
        assert_eq!(s.at_limit_mask(), 0);
    }

    #[test]
    fn position_mode_reaches_target_without_overshoot() {
        let mut s = array(joint());
        let cmd = ServoCommand::position(&[0.3]);
        let mut qmax: f64 = 0.0;
        for _ in 0..1000 {
            s.step(&cmd, 0.001);
            qmax = qmax.max(s.true_positions()[0]);
        }
        assert!((s.true_positions()[0] - 0.3).abs() < 1e-6, "{}", s.true_positions()[0]);
        assert!(qmax < 0.3 + 0.003, "overshoot {}", qmax - 0.3);
        // A target beyond the limit is approached as the limit itself.
        let cmd = ServoCommand::position(&[9.0]);
        for _ in 0..3000 {
            s.step(&cmd, 0.001);
            assert!(s.true_positions()[0] <= 1.5);
        }
        assert!((s.true_positions()[0] - 1.5).abs() < 1e-9, "{}", s.true_positions()[0]);
        assert_eq!(s.at_limit_mask(), 1);
    }

    #[test]
    fn encoder_quantization_step_is_1_209th_degree() {
        let mut s = array(joint());
        let quantum = (1.0f64 / 209.0).to_radians();
        let cmd = ServoCommand::velocity(&[0.01]); // 10 µrad per ms, about 1/8 quantum
        let mut last = s.encoder_positions()[0];
        let mut changes = 0;
        for _ in 0..2000 {
            s.step(&cmd, 0.001);
            let e = s.encoder_positions()[0];
            let q = s.true_positions()[0];
            assert!((e - q).abs() <= 0.5 * quantum + 1e-12);
            let k = e / quantum;
            assert!((k - k.round()).abs() < 1e-6);
            if e != last {
                assert!(((e - last) - quantum).abs() < 1e-12, "step {}", e - last);
                changes += 1;
                last = e;
            }
        }
        assert!(changes >= 20, "{changes}");
    }

    #[test]
    fn velocity_estimate_from_encoders_tracks_true_velocity() {
        let mut s = array(joint());
        let cmd = ServoCommand::velocity(&[0.3]);
        for _ in 0..200 {
            s.step(&cmd, 0.001);
        }
        let mut sum = 0.0;
        let mut max_err: f64 = 0.0;
        for _ in 0..1000 {
            s.step(&cmd, 0.001);
            sum += s.velocities()[0];
            max_err = max_err.max((s.velocities()[0] - 0.3).abs());
        }
        let mean = sum / 1000.0;
        assert!((mean - 0.3).abs() < 0.003, "mean {mean}");
        // Quantization noise: one count per ms is 0.084 rad/s raw; filtered much less.
        assert!(max_err < 0.05, "max error {max_err}");
        assert!(max_err > 0.0, "the estimate should show quantization noise");
    }

    #[test]
    fn rejects_bad_parameters_with_field_value_and_rule() {
        let mut j = joint();
        j.max_velocity = -1.0;
        let e = ServoArray::new(&[joint(), joint(), j], &ServoArrayParams::default(), &[0.0; 3]).unwrap_err();
        assert_eq!(e.to_string(), "joint[2].max_velocity = -1 rad/s: must be finite and > 0");
        let e = ServoArray::new(&[joint(); 8], &ServoArrayParams::default(), &[0.0; 8]).unwrap_err();
        assert!(matches!(e, ServoError::JointCount { n: 8 }));
        let e = ServoArray::new(&[joint()], &ServoArrayParams::default(), &[2.0]).unwrap_err();
        assert!(matches!(e, ServoError::Position { joint: 0, .. }), "{e}");
        let mut j = joint();
        j.max = j.min;
        assert!(ServoArray::new(&[j], &ServoArrayParams::default(), &[j.min]).is_err());
        let bad = ServoArrayParams { velocity_filter_s: f64::NAN, position_gain: 1.0 };
        assert!(ServoArray::new(&[joint()], &bad, &[0.0]).is_err());
    }

    #[test]
    fn garbage_dt_and_nan_command_do_not_move_or_panic() {
        let mut s = array(joint());
        s.step(&ServoCommand::velocity(&[1.0]), f64::NAN);
        s.step(&ServoCommand::velocity(&[1.0]), -1.0);
        assert_eq!(s.true_positions()[0], 0.0);
        s.step(&ServoCommand::velocity(&[f64::NAN]), 0.001);
        assert_eq!(s.true_positions()[0], 0.0);
        s.step(&ServoCommand::position(&[f64::INFINITY]), 0.001);
        assert_eq!(s.true_positions()[0], 0.0);
    }
}
