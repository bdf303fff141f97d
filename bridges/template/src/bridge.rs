//! The bridge's work in one tick, without IPC: read the robot, check the
//! newest command, write the robot.

use crate::robot_api::{JointReading, RobotApi, RobotApiError};
use poke_contract::{joint_flags, JointCommand, JointState, MAX_JOINTS};
use poke_hardware::{
    CommandGate, CommandLimits, CommandOutcome, CommandValidator, CommandWatchdog, ServoCommand, ServoMode, TimingMode,
};

/// `AT_LIMIT` is set when a joint is this close to a limit, rad (0.1°, CONTRACT.md).
pub const AT_LIMIT_TOLERANCE: f64 = 0.1 * core::f64::consts::PI / 180.0;

/// Position-mode commands are followed as velocity `gain × (target − q)`,
/// 1/s, within the joint's velocity limit: the robot API takes velocities.
pub const POSITION_GAIN: f64 = 20.0;

/// The bridge could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BridgeError {
    /// The robot API drives another number of joints than the description.
    #[error("robot API joint count = {api}: the robot description has {description} joints")]
    JointCount {
        /// Joints of the robot API.
        api: usize,
        /// Joints of the description.
        description: usize,
    },
}

/// The heartbeat counters of a hardware process, in CONTRACT.md's order.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeCounters {
    /// States read and published.
    pub ticks: u64,
    /// Commands accepted (clamped ones too).
    pub commands_applied: u64,
    /// Commands rejected, every reason.
    pub commands_rejected: u64,
    /// Accepted commands with a velocity clamped.
    pub commands_clamped: u64,
    /// Rejected as stale (older than `COMMAND_MAX_AGE_TICKS`).
    pub commands_stale: u64,
    /// Times the watchdog stopped a moving arm.
    pub command_timeouts: u64,
    /// Robot API calls that failed.
    pub api_errors: u64,
}

impl BridgeCounters {
    /// The heartbeat's counters: ticks, commands applied, rejected, clamped,
    /// stale, timeouts, object resets (none on hardware), camera frames
    /// (none here).
    pub fn as_array(&self) -> [u64; 8] {
        [
            self.ticks,
            self.commands_applied,
            self.commands_rejected,
            self.commands_clamped,
            self.commands_stale,
            self.command_timeouts,
            0,
            0,
        ]
    }
}

/// A hardware bridge's logic for any [`RobotApi`]: the command checks and
/// the watchdog of the contract (`poke_hardware`'s [`CommandGate`], realtime
/// timing), and the `JointState` of each reading with its flags. Per tick
/// the binary calls [`command`](Self::command) with the newest command for
/// the tick it published last, then [`read`](Self::read) for the next one.
/// Fixed-size storage only; nothing allocates, locks or logs.
pub struct Bridge<R: RobotApi> {
    robot: R,
    limits: CommandLimits,
    gate: CommandGate,
    last: JointReading,
    counters: BridgeCounters,
    last_error: Option<RobotApiError>,
}

impl<R: RobotApi> Bridge<R> {
    /// A bridge for `robot` with the description's joint `limits`; the
    /// joints hold until the first valid command.
    pub fn new(robot: R, limits: CommandLimits) -> Result<Self, BridgeError> {
        if robot.n_joints() != limits.n_joints() {
            return Err(BridgeError::JointCount { api: robot.n_joints(), description: limits.n_joints() });
        }
        let gate = CommandGate::new(CommandValidator::new(limits, TimingMode::Realtime), CommandWatchdog::contract());
        Ok(Bridge { robot, limits, gate, last: JointReading::default(), counters: BridgeCounters::default(), last_error: None })
    }

    /// Checks the newest command (`None`: none arrived) against `tick`, the
    /// tick of the latest published state, and writes the velocities the
    /// joints follow now: the command's, or zeros on a rejection and when
    /// the watchdog runs out.
    pub fn command(&mut self, cmd: Option<&JointCommand>, tick: u64) -> CommandOutcome {
        let outcome = self.gate.apply(cmd, tick);
        self.counters.commands_applied += outcome.applied as u64;
        // Counted apart (CONTRACT.md, "Counting"): an old tick is stale,
        // every other reason rejected.
        self.counters.commands_rejected += outcome.is_rejected_not_stale() as u64;
        self.counters.commands_clamped += outcome.clamped as u64;
        self.counters.command_timeouts += outcome.timed_out as u64;
        self.counters.commands_stale = self.gate.counters().stale_tick;
        let velocity = self.velocities(self.gate.active());
        if let Err(e) = self.robot.write_velocities(&velocity[..self.limits.n_joints()]) {
            self.api_error(e);
        }
        outcome
    }

    /// Reads the encoders: the state to publish as the next tick (stamp and
    /// tick are set by the publisher). On an API error nothing is published
    /// for the tick: the controller sees a gap.
    pub fn read(&mut self) -> Result<JointState, RobotApiError> {
        let reading = self.robot.read_joints().inspect_err(|e| self.api_error(e.clone()))?;
        self.last = reading;
        self.counters.ticks += 1;
        let n = self.limits.n_joints();
        let mut s = JointState { n_joints: n as u32, rejected_commands: self.gate.rejected_total(), ..JointState::default() };
        s.position[..n].copy_from_slice(&reading.position[..n]);
        s.velocity[..n].copy_from_slice(&reading.velocity[..n]);
        s.flags = self.gate.flags();
        let at_limit = (0..n).any(|i| {
            let j = self.limits.joint(i);
            let q = reading.position[i];
            q <= j.min + AT_LIMIT_TOLERANCE || q >= j.max - AT_LIMIT_TOLERANCE
        });
        if at_limit {
            s.flags |= joint_flags::AT_LIMIT;
        }
        Ok(s)
    }

    /// The velocities for `cmd`: as they are in velocity mode; in position
    /// mode toward the target at [`POSITION_GAIN`], within the limits.
    fn velocities(&self, cmd: &ServoCommand) -> [f64; MAX_JOINTS] {
        let mut v = [0.0; MAX_JOINTS];
        for (i, vi) in v.iter_mut().enumerate().take(self.limits.n_joints()) {
            *vi = match cmd.mode {
                ServoMode::Velocity => cmd.value[i],
                ServoMode::Position => {
                    let vm = self.limits.joint(i).max_velocity;
                    (POSITION_GAIN * (cmd.value[i] - self.last.position[i])).clamp(-vm, vm)
                }
            };
        }
        v
    }

    fn api_error(&mut self, e: RobotApiError) {
        self.counters.api_errors += 1;
        self.last_error = Some(e);
    }

    /// The counters so far.
    pub fn counters(&self) -> BridgeCounters {
        self.counters
    }

    /// The last robot API error, if any.
    pub fn last_error(&self) -> Option<&RobotApiError> {
        self.last_error.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loopback_robot::LoopbackRobot;
    use poke_hardware::JointLimits;

    fn bridge() -> Bridge<LoopbackRobot> {
        let limits = CommandLimits::new(&[JointLimits { min: -1.0, max: 1.0, max_velocity: 2.0 }; 2]).unwrap();
        Bridge::new(LoopbackRobot::new(limits, &[0.0, 0.0], 1e-3), limits).unwrap()
    }

    fn velocity(tick: u64, v: [f64; 2]) -> JointCommand {
        let mut c = JointCommand { tick, n_joints: 2, mode: 0, ..JointCommand::default() };
        c.value[..2].copy_from_slice(&v);
        c
    }

    #[test]
    fn follows_valid_commands_and_holds_on_bad_ones() {
        let mut b = bridge();
        let mut tick = 0;
        b.read().unwrap();
        for _ in 0..100 {
            b.command(Some(&velocity(tick, [1.0, -1.0])), tick);
            tick += 1;
            b.read().unwrap();
        }
        let s = b.read().unwrap();
        assert!((s.position[0] - 0.101).abs() < 1e-9 && (s.position[1] + 0.101).abs() < 1e-9, "{s:?}");
        let o = b.command(Some(&velocity(tick, [f64::NAN, 0.0])), tick);
        assert!(o.rejected);
        let a = b.read().unwrap();
        let c = b.read().unwrap();
        assert_eq!(a.position, c.position, "a rejection holds");
        assert_ne!(c.flags & joint_flags::COMMAND_REJECTED, 0);
        assert_eq!((c.rejected_commands, b.counters().commands_rejected), (1, 1));
        let err = BridgeError::JointCount { api: 3, description: 2 };
        assert_eq!(err.to_string(), "robot API joint count = 3: the robot description has 2 joints");
    }

    #[test]
    fn the_watchdog_holds_after_the_contracts_ticks() {
        let mut b = bridge();
        b.command(Some(&velocity(0, [1.0, 0.0])), 0);
        for tick in 1..=20 {
            assert!(!b.command(None, tick).timed_out);
        }
        assert!(b.command(None, 21).timed_out);
        assert_ne!(b.read().unwrap().flags & joint_flags::COMMAND_TIMEOUT, 0);
        assert_eq!(b.counters().command_timeouts, 1);
    }

    #[test]
    fn position_commands_move_toward_the_target() {
        let mut b = bridge();
        let mut c = velocity(0, [0.5, -0.5]);
        c.mode = 1;
        let mut tick = 0;
        b.read().unwrap();
        for _ in 0..2000 {
            c.tick = tick;
            b.command(Some(&c), tick);
            tick += 1;
            b.read().unwrap();
        }
        let s = b.read().unwrap();
        assert!((s.position[0] - 0.5).abs() < 1e-6 && (s.position[1] + 0.5).abs() < 1e-6, "{s:?}");
    }
}
