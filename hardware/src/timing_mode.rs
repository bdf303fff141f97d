//! How command ticks are checked.

use poke_contract::timing::COMMAND_MAX_AGE_TICKS;

/// How command ticks are checked against the current hardware tick. The
/// ages are the contract's rule (`COMMAND_MAX_AGE_TICKS`), not a setting:
/// every implementation of the hardware accepts the same commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimingMode {
    /// The command must answer the current tick exactly (simulated time).
    Lockstep,
    /// The command may answer a tick up to the contract's
    /// `COMMAND_MAX_AGE_TICKS` older than the current one.
    Realtime,
}

impl TimingMode {
    /// Lockstep (`true`) or realtime (`false`).
    pub fn new(lockstep: bool) -> Self {
        if lockstep {
            TimingMode::Lockstep
        } else {
            TimingMode::Realtime
        }
    }

    /// The largest accepted command age, ticks (0 in lockstep,
    /// `COMMAND_MAX_AGE_TICKS` in realtime).
    pub fn max_age_ticks(&self) -> u64 {
        match *self {
            TimingMode::Lockstep => 0,
            TimingMode::Realtime => COMMAND_MAX_AGE_TICKS,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realtime_allows_the_contracts_command_age_and_lockstep_none() {
        assert_eq!(TimingMode::new(true), TimingMode::Lockstep);
        assert_eq!(TimingMode::new(false), TimingMode::Realtime);
        assert_eq!(TimingMode::Lockstep.max_age_ticks(), 0);
        assert_eq!(TimingMode::Realtime.max_age_ticks(), 5);
    }
}
