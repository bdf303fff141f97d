//! How command ticks are checked.

/// How command ticks are checked against the current hardware tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimingMode {
    /// The command must answer the current tick exactly (simulated time).
    Lockstep,
    /// The command may answer a tick up to `max_age_ticks` older than the current one.
    Realtime {
        /// Largest accepted `current_tick - command.tick`.
        max_age_ticks: u64,
    },
}

impl TimingMode {
    /// The largest accepted command age, ticks (0 in lockstep).
    pub fn max_age_ticks(&self) -> u64 {
        match *self {
            TimingMode::Lockstep => 0,
            TimingMode::Realtime { max_age_ticks } => max_age_ticks,
        }
    }
}
