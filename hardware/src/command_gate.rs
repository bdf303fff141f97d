//! What the joints follow at each tick: the newest command, checked, or a
//! hold when commands are bad or stop arriving.

use crate::command_rejection::CommandRejection;
use crate::command_validator::CommandValidator;
use crate::command_watchdog::CommandWatchdog;
use crate::rejection_counters::RejectionCounters;
use crate::servo_command::ServoCommand;
use poke_contract::{joint_flags, JointCommand};

/// What happened to one tick's command.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct CommandOutcome {
    /// A command was accepted (possibly clamped) and is now followed.
    pub applied: bool,
    /// A command was rejected; the joints hold.
    pub rejected: bool,
    /// The accepted command had at least one velocity clamped.
    pub clamped: bool,
    /// The watchdog expired while the joints were following a moving command:
    /// they hold from this tick on.
    pub timed_out: bool,
    /// Why the command was rejected (when `rejected`).
    pub rejection: Option<CommandRejection>,
}

impl CommandOutcome {
    /// Rejected for an old tick: the heartbeat counts it as stale, not as
    /// rejected (CONTRACT.md, "Counting").
    pub fn is_stale(&self) -> bool {
        matches!(self.rejection, Some(CommandRejection::StaleTick { .. }))
    }

    /// Rejected for any other reason: the heartbeat's "commands rejected".
    pub fn is_rejected_not_stale(&self) -> bool {
        self.rejected && !self.is_stale()
    }
}

/// Validation and the watchdog together: [`CommandGate::apply`] is called
/// once per tick with the newest command (or none) and decides the
/// [`ServoCommand`] the joints follow until the next tick.
///
/// - An accepted command is followed (velocities clamped to the limits) and
///   restarts the watchdog.
/// - A rejected command makes the joints hold at once.
/// - Without a command the last accepted one is followed until the watchdog
///   expires; then the joints hold.
///
/// [`flags`](Self::flags) gives the `JointState.flags` bits of the tick:
/// `COMMAND_REJECTED` (rejected or clamped), `COMMAND_TIMEOUT` (holding for
/// want of a valid command).
#[derive(Debug, Clone)]
pub struct CommandGate {
    validator: CommandValidator,
    watchdog: CommandWatchdog,
    active: ServoCommand,
    flags: u32,
}

impl CommandGate {
    /// A gate holding the joints until the first valid command.
    pub fn new(validator: CommandValidator, watchdog: CommandWatchdog) -> Self {
        CommandGate { validator, watchdog, active: ServoCommand::hold(), flags: 0 }
    }

    /// Checks and takes the command for `tick` (`None`: no command arrived).
    pub fn apply(&mut self, cmd: Option<&JointCommand>, tick: u64) -> CommandOutcome {
        let mut outcome = CommandOutcome::default();
        self.flags = 0;
        if let Some(cmd) = cmd {
            match self.validator.check(cmd, tick) {
                Ok(servo_cmd) => {
                    outcome.applied = true;
                    if self.validator.last_clamped_mask() != 0 {
                        outcome.clamped = true;
                        self.flags |= joint_flags::COMMAND_REJECTED;
                    }
                    self.active = servo_cmd;
                    self.watchdog.accepted(tick);
                }
                Err(rejection) => {
                    outcome.rejected = true;
                    outcome.rejection = Some(rejection);
                    self.flags |= joint_flags::COMMAND_REJECTED;
                    self.active = ServoCommand::hold();
                }
            }
        }
        // Without a valid command for too long, the servos hold (velocity 0).
        if self.watchdog.expired(tick) && !outcome.applied {
            if self.watchdog.last_valid_tick().is_some() && self.active != ServoCommand::hold() {
                outcome.timed_out = true;
            }
            self.active = ServoCommand::hold();
            self.flags |= joint_flags::COMMAND_TIMEOUT;
        }
        outcome
    }

    /// The command the joints follow now.
    pub fn active(&self) -> &ServoCommand {
        &self.active
    }

    /// The `JointState.flags` bits of the last [`apply`](Self::apply)
    /// (`COMMAND_REJECTED`, `COMMAND_TIMEOUT`).
    pub fn flags(&self) -> u32 {
        self.flags
    }

    /// Rejected commands since start (`JointState.rejected_commands`).
    pub fn rejected_total(&self) -> u64 {
        self.validator.counters().total_rejected()
    }

    /// Outcome counters of the validator, per kind.
    pub fn counters(&self) -> &RejectionCounters {
        self.validator.counters()
    }

    /// The validator.
    pub fn validator(&self) -> &CommandValidator {
        &self.validator
    }

    /// The watchdog.
    pub fn watchdog(&self) -> &CommandWatchdog {
        &self.watchdog
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command_limits::{CommandLimits, JointLimits};
    use crate::servo_command::ServoMode;
    use crate::timing_mode::TimingMode;

    fn gate(timing: TimingMode, timeout: u64) -> CommandGate {
        let j = JointLimits { min: -1.0, max: 1.0, max_velocity: 2.0 };
        CommandGate::new(CommandValidator::new(CommandLimits::new(&[j; 2]).unwrap(), timing), CommandWatchdog::new(timeout))
    }

    fn velocity(tick: u64, v: [f64; 2]) -> JointCommand {
        let mut c = JointCommand { tick, n_joints: 2, mode: 0, ..Default::default() };
        c.value[..2].copy_from_slice(&v);
        c
    }

    #[test]
    fn holds_before_the_first_command_without_a_timeout_event() {
        let mut g = gate(TimingMode::Lockstep, 3);
        let o = g.apply(None, 0);
        assert_eq!(o, CommandOutcome::default());
        assert_eq!(*g.active(), ServoCommand::hold());
        assert_eq!(g.flags(), joint_flags::COMMAND_TIMEOUT);
    }

    #[test]
    fn follows_the_last_command_until_the_watchdog_expires() {
        let mut g = gate(TimingMode::Realtime, 3);
        let o = g.apply(Some(&velocity(10, [0.5, -0.5])), 10);
        assert!(o.applied && !o.rejected && !o.clamped && !o.timed_out);
        assert_eq!(g.flags(), 0);
        for tick in 11..=13 {
            assert_eq!(g.apply(None, tick), CommandOutcome::default(), "tick {tick}");
            assert_eq!(g.active().value[..2], [0.5, -0.5]);
        }
        let o = g.apply(None, 14);
        assert!(o.timed_out, "the moving arm is stopped once");
        assert_eq!(*g.active(), ServoCommand::hold());
        assert_eq!(g.flags(), joint_flags::COMMAND_TIMEOUT);
        let o = g.apply(None, 15);
        assert!(!o.timed_out, "holding already: no second timeout");
        assert_eq!(g.flags(), joint_flags::COMMAND_TIMEOUT);
    }

    #[test]
    fn a_rejected_command_holds_at_once_and_is_counted() {
        let mut g = gate(TimingMode::Lockstep, 20);
        g.apply(Some(&velocity(0, [0.5, 0.5])), 0);
        let o = g.apply(Some(&velocity(1, [f64::NAN, 0.5])), 1);
        assert!(o.rejected && !o.applied && !o.timed_out);
        assert!(matches!(o.rejection, Some(CommandRejection::NotFinite { joint: 0, .. })));
        assert_eq!(*g.active(), ServoCommand::hold());
        assert_eq!(g.flags(), joint_flags::COMMAND_REJECTED);
        assert_eq!(g.rejected_total(), 1);
        assert_eq!(g.counters().not_finite, 1);
        // A stale command (lockstep: not this tick) is rejected too.
        let o = g.apply(Some(&velocity(1, [0.1, 0.1])), 2);
        assert!(matches!(o.rejection, Some(CommandRejection::StaleTick { tick: 1, current: 2, max_age: 0 })));
        assert_eq!(g.rejected_total(), 2);
    }

    #[test]
    fn a_clamped_command_is_followed_and_flagged() {
        let mut g = gate(TimingMode::Lockstep, 20);
        let o = g.apply(Some(&velocity(4, [3.0, -0.1])), 4);
        assert!(o.applied && o.clamped);
        assert_eq!(g.active().mode, ServoMode::Velocity);
        assert_eq!(g.active().value[..2], [2.0, -0.1]);
        assert_eq!(g.flags(), joint_flags::COMMAND_REJECTED);
        assert_eq!(g.counters().velocity_clamped, 1);
    }
}
