//! The command watchdog: notices when valid commands stop arriving.

/// Says when no valid command was accepted for more than a stated number of
/// ticks; the joints must then hold (velocity 0). Before the first valid
/// command the watchdog counts as expired.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandWatchdog {
    timeout_ticks: u64,
    last_valid_tick: Option<u64>,
}

impl CommandWatchdog {
    /// A watchdog that expires more than `timeout_ticks` ticks after the
    /// last valid command. The hardware uses [`contract`](Self::contract).
    pub fn new(timeout_ticks: u64) -> Self {
        CommandWatchdog { timeout_ticks, last_valid_tick: None }
    }

    /// The contract's watchdog: it expires more than `COMMAND_WATCHDOG_TICKS`
    /// ticks after the last valid command. Every implementation of the
    /// hardware holds after the same time.
    pub fn contract() -> Self {
        Self::new(poke_contract::timing::COMMAND_WATCHDOG_TICKS)
    }

    /// Records a valid command accepted at `tick`.
    pub fn accepted(&mut self, tick: u64) {
        self.last_valid_tick = Some(tick);
    }

    /// True if no valid command was accepted yet, or the last one is more
    /// than `timeout_ticks` before `tick`. Ticks are expected to go forward;
    /// a tick before the last valid one counts as 0 ticks since it.
    pub fn expired(&self, tick: u64) -> bool {
        match self.last_valid_tick {
            Some(t) => tick.saturating_sub(t) > self.timeout_ticks,
            None => true,
        }
    }

    /// The tick of the last valid command, if any.
    pub fn last_valid_tick(&self) -> Option<u64> {
        self.last_valid_tick
    }

    /// Ticks without a valid command the watchdog tolerates.
    pub fn timeout_ticks(&self) -> u64 {
        self.timeout_ticks
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expires_after_the_timeout_and_before_the_first_command() {
        let mut w = CommandWatchdog::new(20);
        assert!(w.expired(0), "no command yet");
        w.accepted(100);
        assert_eq!(w.last_valid_tick(), Some(100));
        assert!(!w.expired(100));
        assert!(!w.expired(120), "20 ticks since the last command is still within the timeout");
        assert!(w.expired(121));
        assert!(!w.expired(50), "a tick before the last command does not overflow");
        w.accepted(121);
        assert!(!w.expired(121));
    }

    #[test]
    fn a_zero_timeout_needs_a_command_every_tick() {
        let mut w = CommandWatchdog::new(0);
        w.accepted(7);
        assert!(!w.expired(7));
        assert!(w.expired(8));
        assert_eq!(w.timeout_ticks(), 0);
    }

    #[test]
    fn the_contracts_watchdog_tolerates_20_ticks() {
        let mut w = CommandWatchdog::contract();
        assert_eq!(w.timeout_ticks(), 20);
        w.accepted(0);
        assert!(!w.expired(20) && w.expired(21));
    }
}
