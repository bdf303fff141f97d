//! Checking joint commands before they reach the servos.
//!
//! A [`JointCommand`] arrives from another process: any field may hold any
//! bit pattern. [`CommandValidator::check`] turns it into a [`ServoCommand`]
//! or a [`CommandRejection`]; it never panics and does not allocate.
//!
//! What happens to each problem:
//!
//! | problem | outcome |
//! |---|---|
//! | unknown `mode` code | **rejected** |
//! | `n_joints` differs from the robot | **rejected** |
//! | `tick` older than allowed (stale) | **rejected** |
//! | `tick` newer than the current tick (future) | **rejected** |
//! | a used value is NaN or infinite | **rejected** |
//! | position mode: a position outside the joint limits | **rejected** |
//! | velocity mode: a speed above the joint's `max_velocity` | **clamped** to ±`max_velocity`, counted, accepted |
//!
//! Values in slots at or beyond `n_joints` are ignored. Ticks: in lockstep
//! mode a command must answer exactly the current tick; in realtime mode it
//! may be up to the contract's `COMMAND_MAX_AGE_TICKS` old. In both modes a tick from the future is
//! rejected (no process can answer a state that was not published yet).

use crate::command_limits::CommandLimits;
use crate::command_rejection::CommandRejection;
use crate::rejection_counters::RejectionCounters;
use crate::servo_command::{ServoCommand, ServoMode, MAX_SERVO_JOINTS};
use crate::timing_mode::TimingMode;
use poke_contract::{CommandMode, JointCommand};

/// Checks [`JointCommand`]s against the robot's joint count and limits and the tick timing.
#[derive(Debug, Clone)]
pub struct CommandValidator {
    limits: CommandLimits,
    timing: TimingMode,
    counters: RejectionCounters,
    last_clamped_mask: u32,
}

impl CommandValidator {
    /// A validator for `limits` and `timing`.
    pub fn new(limits: CommandLimits, timing: TimingMode) -> Self {
        CommandValidator { limits, timing, counters: RejectionCounters::default(), last_clamped_mask: 0 }
    }

    /// Checks `cmd` at `current_tick`. On success the returned command has
    /// velocities clamped to the limits (see [`last_clamped_mask`](Self::last_clamped_mask))
    /// and unused slots zeroed. Counts the outcome.
    pub fn check(&mut self, cmd: &JointCommand, current_tick: u64) -> Result<ServoCommand, CommandRejection> {
        self.last_clamped_mask = 0;
        match self.check_inner(cmd, current_tick) {
            Ok(c) => {
                self.counters.accepted += 1;
                if self.last_clamped_mask != 0 {
                    self.counters.velocity_clamped += 1;
                }
                Ok(c)
            }
            Err(r) => {
                self.counters.count(&r);
                Err(r)
            }
        }
    }

    fn check_inner(&mut self, cmd: &JointCommand, current: u64) -> Result<ServoCommand, CommandRejection> {
        let mode = match CommandMode::from_code(cmd.mode) {
            Some(CommandMode::Velocity) => ServoMode::Velocity,
            Some(CommandMode::Position) => ServoMode::Position,
            None => return Err(CommandRejection::UnknownMode { code: cmd.mode }),
        };
        let n = self.limits.n_joints();
        if cmd.n_joints as usize != n {
            return Err(CommandRejection::JointCount { got: cmd.n_joints, expected: n });
        }
        if cmd.tick > current {
            return Err(CommandRejection::FutureTick { tick: cmd.tick, current });
        }
        let max_age = self.timing.max_age_ticks();
        if current - cmd.tick > max_age {
            return Err(CommandRejection::StaleTick { tick: cmd.tick, current, max_age });
        }
        let mut out = ServoCommand { mode, value: [0.0; MAX_SERVO_JOINTS] };
        for i in 0..n {
            let v = cmd.value[i];
            if !v.is_finite() {
                return Err(CommandRejection::NotFinite { joint: i, value: v });
            }
        }
        for i in 0..n {
            let v = cmd.value[i];
            match mode {
                ServoMode::Position => {
                    let j = self.limits.joint(i);
                    let (lo, hi) = (j.min, j.max);
                    if v < lo || v > hi {
                        return Err(CommandRejection::PositionLimit { joint: i, value: v, min: lo, max: hi });
                    }
                    out.value[i] = v;
                }
                ServoMode::Velocity => {
                    let vm = self.limits.joint(i).max_velocity;
                    if v.abs() > vm {
                        self.last_clamped_mask |= 1 << i;
                    }
                    out.value[i] = v.clamp(-vm, vm);
                }
            }
        }
        Ok(out)
    }

    /// Bit `i` set if joint `i`'s velocity was clamped in the last accepted
    /// command (0 after a rejection).
    pub fn last_clamped_mask(&self) -> u32 {
        self.last_clamped_mask
    }

    /// Outcome counters since start.
    pub fn counters(&self) -> &RejectionCounters {
        &self.counters
    }

    /// The timing mode.
    pub fn timing(&self) -> TimingMode {
        self.timing
    }

    /// The limits.
    pub fn limits(&self) -> &CommandLimits {
        &self.limits
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command_limits::JointLimits;
    use poke_numeric::SplitMix64;

    fn validator(timing: TimingMode) -> CommandValidator {
        let j = JointLimits { min: -1.0, max: 1.0, max_velocity: 2.0 };
        CommandValidator::new(CommandLimits::new(&[j; 5]).unwrap(), timing)
    }

    fn cmd(tick: u64, mode: u32, v: &[f64]) -> JointCommand {
        let mut c = JointCommand { tick, n_joints: 5, mode, ..Default::default() };
        c.value[..v.len()].copy_from_slice(v);
        c
    }

    #[test]
    fn accepts_a_good_velocity_command() {
        let mut val = validator(TimingMode::Lockstep);
        let out = val.check(&cmd(7, 0, &[0.1, -0.2, 0.3, 0.0, 1.9]), 7).unwrap();
        assert_eq!(out.mode, ServoMode::Velocity);
        assert_eq!(&out.value[..5], &[0.1, -0.2, 0.3, 0.0, 1.9]);
        assert_eq!(val.counters().accepted, 1);
        assert_eq!(val.counters().total_rejected(), 0);
    }

    #[test]
    fn clamps_velocity_above_limit_and_counts_it() {
        let mut val = validator(TimingMode::Lockstep);
        let out = val.check(&cmd(0, 0, &[0.0, 5.0, 0.0, -3.0, 0.0]), 0).unwrap();
        assert_eq!(out.value[1], 2.0);
        assert_eq!(out.value[3], -2.0);
        assert_eq!(val.last_clamped_mask(), 0b01010);
        assert_eq!(val.counters().velocity_clamped, 1);
        assert_eq!(val.counters().accepted, 1);
    }

    #[test]
    fn rejects_nan_and_inf_naming_the_joint() {
        let mut val = validator(TimingMode::Lockstep);
        let e = val.check(&cmd(0, 0, &[0.0, 0.0, 0.0, f64::NAN, 0.0]), 0).unwrap_err();
        assert!(matches!(e, CommandRejection::NotFinite { joint: 3, value } if value.is_nan()), "{e:?}");
        assert_eq!(e.to_string(), "value[3] = NaN: must be finite");
        let e = val.check(&cmd(0, 1, &[f64::INFINITY]), 0).unwrap_err();
        assert_eq!(e.to_string(), "value[0] = inf: must be finite");
        assert_eq!(val.counters().not_finite, 2);
    }

    #[test]
    fn rejects_position_outside_limits() {
        let mut val = validator(TimingMode::Lockstep);
        let e = val.check(&cmd(0, 1, &[0.0, 0.0, 1.2, 0.0, 0.0]), 0).unwrap_err();
        assert_eq!(e, CommandRejection::PositionLimit { joint: 2, value: 1.2, min: -1.0, max: 1.0 });
        assert_eq!(e.to_string(), "value[2] = 1.2 rad: must be in [-1, 1] rad (joint limits)");
        let ok = val.check(&cmd(0, 1, &[1.0, -1.0, 0.5, 0.0, 0.0]), 0).unwrap();
        assert_eq!(ok.mode, ServoMode::Position);
        assert_eq!(val.counters().position_limit, 1);
    }

    #[test]
    fn rejects_wrong_joint_count_and_unknown_mode() {
        let mut val = validator(TimingMode::Lockstep);
        let mut c = cmd(0, 0, &[]);
        c.n_joints = 4;
        let e = val.check(&c, 0).unwrap_err();
        assert_eq!(e.to_string(), "n_joints = 4: robot has 5 joints");
        let e = val.check(&cmd(0, 7, &[]), 0).unwrap_err();
        assert_eq!(e.to_string(), "mode = 7: must be 0 (velocity) or 1 (position)");
        assert_eq!(val.counters().joint_count, 1);
        assert_eq!(val.counters().unknown_mode, 1);
    }

    #[test]
    fn lockstep_rejects_stale_and_future_ticks() {
        let mut val = validator(TimingMode::Lockstep);
        let e = val.check(&cmd(9, 0, &[]), 10).unwrap_err();
        assert_eq!(e, CommandRejection::StaleTick { tick: 9, current: 10, max_age: 0 });
        assert!(e.to_string().contains("tick = 9: stale"), "{e}");
        let e = val.check(&cmd(11, 0, &[]), 10).unwrap_err();
        assert_eq!(e, CommandRejection::FutureTick { tick: 11, current: 10 });
        assert_eq!(val.counters().stale_tick, 1);
        assert_eq!(val.counters().future_tick, 1);
        assert_eq!(val.counters().total_rejected(), 2);
    }

    #[test]
    fn realtime_accepts_recent_and_rejects_old_ticks() {
        let mut val = validator(TimingMode::Realtime);
        assert!(val.check(&cmd(15, 0, &[]), 20).is_ok());
        let e = val.check(&cmd(14, 0, &[]), 20).unwrap_err();
        assert_eq!(e.to_string(), "tick = 14: stale: must be in 15..=20 (current tick 20, max age 5 ticks)");
        assert!(matches!(val.check(&cmd(21, 0, &[]), 20), Err(CommandRejection::FutureTick { .. })));
        // Huge differences do not overflow.
        assert!(matches!(val.check(&cmd(0, 0, &[]), u64::MAX), Err(CommandRejection::StaleTick { .. })));
        assert!(matches!(val.check(&cmd(u64::MAX, 0, &[]), 0), Err(CommandRejection::FutureTick { .. })));
    }

    #[test]
    fn unused_slots_are_ignored_and_zeroed() {
        let mut val = validator(TimingMode::Lockstep);
        let mut c = cmd(0, 0, &[0.1; 5]);
        c.value[5] = f64::NAN;
        c.value[6] = 1e300;
        let out = val.check(&c, 0).unwrap();
        assert_eq!(out.value[5], 0.0);
        assert_eq!(out.value[6], 0.0);
    }

    #[test]
    fn fuzz_random_bytes_never_panic_and_accepted_commands_are_safe() {
        let mut rng = SplitMix64::new(0x9E37_79B9_7F4A_7C15);
        for timing in [TimingMode::Lockstep, TimingMode::Realtime] {
            let mut val = validator(timing);
            let mut accepted = 0;
            for k in 0..200_000u64 {
                // Mix raw bit patterns with values near the valid ones so
                // every check is reached.
                let near = k % 2 == 0;
                let mut c = JointCommand::default();
                c.stamp.t_ns = rng.next_u64();
                c.stamp.seq = rng.next_u64();
                let current = if near { 1000 } else { rng.next_u64() };
                c.tick = if near { 1000 - (rng.next_u64() % 8) + (rng.next_u64() % 2) } else { rng.next_u64() };
                c.n_joints = if near { 4 + (rng.next_u64() % 3) as u32 } else { rng.next_u64() as u32 };
                c.mode = if near { (rng.next_u64() % 3) as u32 } else { rng.next_u64() as u32 };
                const SPECIAL: [f64; 7] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308, -0.0, 5e-324, -3.0];
                for v in c.value.iter_mut() {
                    *v = match (near, rng.next_u64() % 64) {
                        (true, 0) => SPECIAL[(rng.next_u64() % 7) as usize],
                        (true, 1..=7) => f64::from_bits(rng.next_u64()),
                        (true, _) => ((rng.next_u64() % 4001) as f64 - 2000.0) / 1000.0,
                        (false, _) => f64::from_bits(rng.next_u64()),
                    };
                }
                if let Ok(out) = val.check(&c, current) {
                    accepted += 1;
                    for i in 0..5 {
                        let v = out.value[i];
                        assert!(v.is_finite());
                        match out.mode {
                            ServoMode::Velocity => assert!(v.abs() <= 2.0),
                            ServoMode::Position => assert!((-1.0..=1.0).contains(&v)),
                        }
                    }
                    assert!(out.value[5..].iter().all(|&v| v == 0.0));
                }
            }
            let cn = val.counters();
            assert_eq!(cn.accepted + cn.total_rejected(), 200_000);
            assert_eq!(cn.accepted, accepted);
            // Every reason was exercised.
            assert!(cn.accepted > 0 && cn.velocity_clamped > 0 && cn.unknown_mode > 0 && cn.joint_count > 0);
            assert!(cn.stale_tick > 0 && cn.future_tick > 0 && cn.not_finite > 0 && cn.position_limit > 0, "{cn:?}");
        }
    }
}
