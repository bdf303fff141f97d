//! Why a joint command was rejected.

use core::fmt;

/// Why a command was rejected. Display names the field, the value and the allowed range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandRejection {
    /// `mode` is not a known [`CommandMode`](poke_contract::CommandMode) code.
    #[error("mode = {code}: must be 0 (velocity) or 1 (position)")]
    UnknownMode {
        /// The code received.
        code: u32,
    },
    /// `n_joints` differs from the robot's joint count.
    #[error("n_joints = {got}: robot has {expected} joints")]
    JointCount {
        /// Value received.
        got: u32,
        /// The robot's joint count.
        expected: usize,
    },
    /// The command answers a tick that is too old.
    #[error(fmt = stale_tick)]
    StaleTick {
        /// The command's tick.
        tick: u64,
        /// The current tick.
        current: u64,
        /// The largest accepted age (0 in lockstep).
        max_age: u64,
    },
    /// The command answers a tick that has not happened yet.
    #[error("tick = {tick}: in the future: must be <= the current tick {current}")]
    FutureTick {
        /// The command's tick.
        tick: u64,
        /// The current tick.
        current: u64,
    },
    /// A used value is NaN or infinite.
    #[error("value[{joint}] = {value}: must be finite")]
    NotFinite {
        /// Joint index.
        joint: usize,
        /// The value.
        value: f64,
    },
    /// Position mode: a position outside the joint limits.
    #[error("value[{joint}] = {value} rad: must be in [{min}, {max}] rad (joint limits)")]
    PositionLimit {
        /// Joint index.
        joint: usize,
        /// The position, rad.
        value: f64,
        /// Lower limit, rad.
        min: f64,
        /// Upper limit, rad.
        max: f64,
    },
}

fn stale_tick(tick: &u64, current: &u64, max_age: &u64, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    if *max_age == 0 {
        write!(f, "tick = {tick}: stale: must equal the current tick {current} (lockstep)")
    } else {
        write!(
            f,
            "tick = {tick}: stale: must be in {}..={current} (current tick {current}, max age {max_age} ticks)",
            current.saturating_sub(*max_age)
        )
    }
}
