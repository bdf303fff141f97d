//! Counts of the outcomes of command checks.

use crate::command_rejection::CommandRejection;

/// Counts of rejected, clamped and accepted commands since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectionCounters {
    /// Accepted commands (including clamped ones).
    pub accepted: u64,
    /// Accepted commands with at least one velocity clamped.
    pub velocity_clamped: u64,
    /// Rejected: unknown mode code.
    pub unknown_mode: u64,
    /// Rejected: wrong joint count.
    pub joint_count: u64,
    /// Rejected: stale tick.
    pub stale_tick: u64,
    /// Rejected: future tick.
    pub future_tick: u64,
    /// Rejected: NaN or infinite value.
    pub not_finite: u64,
    /// Rejected: position outside the joint limits.
    pub position_limit: u64,
}

impl RejectionCounters {
    /// Total rejected commands (clamped ones are accepted, not counted here).
    pub fn total_rejected(&self) -> u64 {
        self.unknown_mode + self.joint_count + self.stale_tick + self.future_tick + self.not_finite + self.position_limit
    }

    /// Counts one rejection under its kind.
    pub fn count(&mut self, r: &CommandRejection) {
        match r {
            CommandRejection::UnknownMode { .. } => self.unknown_mode += 1,
            CommandRejection::JointCount { .. } => self.joint_count += 1,
            CommandRejection::StaleTick { .. } => self.stale_tick += 1,
            CommandRejection::FutureTick { .. } => self.future_tick += 1,
            CommandRejection::NotFinite { .. } => self.not_finite += 1,
            CommandRejection::PositionLimit { .. } => self.position_limit += 1,
        }
    }
}
