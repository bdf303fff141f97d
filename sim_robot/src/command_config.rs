//! The `[command]` section of `config/sim.toml`: how the simulated hardware
//! checks command ticks. The checking itself is the hardware interface's
//! (`poke_hardware::CommandValidator`).

use poke_hardware::TimingMode;
use serde::Deserialize;

/// The `[command]` section of `config/sim.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandConfig {
    /// Realtime mode: largest accepted command age, ticks.
    pub realtime_max_age_ticks: u64,
}

impl Default for CommandConfig {
    fn default() -> Self {
        CommandConfig { realtime_max_age_ticks: 5 }
    }
}

impl CommandConfig {
    /// The timing mode for a lockstep (`true`) or realtime (`false`) run.
    pub fn timing(&self, lockstep: bool) -> TimingMode {
        if lockstep {
            TimingMode::Lockstep
        } else {
            TimingMode::Realtime { max_age_ticks: self.realtime_max_age_ticks }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_needs_the_current_tick_and_realtime_allows_the_configured_age() {
        let c = CommandConfig { realtime_max_age_ticks: 7 };
        assert_eq!(c.timing(true), TimingMode::Lockstep);
        assert_eq!(c.timing(false), TimingMode::Realtime { max_age_ticks: 7 });
        assert_eq!(CommandConfig::default().realtime_max_age_ticks, 5);
    }
}
