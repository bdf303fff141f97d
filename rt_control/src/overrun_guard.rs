//! The controller's overrun policy: every late cycle is counted, and
//! `limit` consecutive late cycles put the controller into a safe hold
//! (the `controller_faults::OVERRUN` fault: the goal or poke is aborted and
//! the joints are commanded to stand still). The hold is released after
//! [`OVERRUN_RELEASE_CYCLES`] consecutive cycles on time.

/// Consecutive on-time cycles that release the overrun hold (1 s).
pub const OVERRUN_RELEASE_CYCLES: u32 = 1000;

/// Counts late cycles and decides the overrun hold. Plain struct, no clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OverrunGuard {
    limit: u32,
    consecutive_late: u32,
    consecutive_on_time: u32,
    late_cycles: u64,
    holding: bool,
    holds: u64,
}

impl OverrunGuard {
    /// A guard that holds after `limit` (at least 1) consecutive late cycles.
    pub fn new(limit: u32) -> Self {
        OverrunGuard { limit: limit.max(1), consecutive_late: 0, consecutive_on_time: 0, late_cycles: 0, holding: false, holds: 0 }
    }

    /// Takes one cycle: `late` if it started after its deadline (or skipped
    /// deadlines). Returns true while the controller must hold.
    pub fn observe(&mut self, late: bool) -> bool {
        if late {
            self.late_cycles += 1;
            self.consecutive_late = self.consecutive_late.saturating_add(1);
            self.consecutive_on_time = 0;
            if !self.holding && self.consecutive_late >= self.limit {
                self.holding = true;
                self.holds += 1;
            }
        } else {
            self.consecutive_late = 0;
            self.consecutive_on_time = self.consecutive_on_time.saturating_add(1);
            if self.holding && self.consecutive_on_time >= OVERRUN_RELEASE_CYCLES {
                self.holding = false;
            }
        }
        self.holding
    }

    /// True while in the overrun hold.
    pub fn holding(&self) -> bool {
        self.holding
    }

    /// Late cycles so far.
    pub fn late_cycles(&self) -> u64 {
        self.late_cycles
    }

    /// Times the hold was entered.
    pub fn holds(&self) -> u64 {
        self.holds
    }

    /// The consecutive late cycles that start the hold.
    pub fn limit(&self) -> u32 {
        self.limit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn late_cycles_below_the_limit_only_count() {
        let mut g = OverrunGuard::new(3);
        for _ in 0..10 {
            assert!(!g.observe(true));
            assert!(!g.observe(true));
            assert!(!g.observe(false));
        }
        assert_eq!(g.late_cycles(), 20);
        assert_eq!(g.holds(), 0);
    }

    #[test]
    fn the_limit_holds_until_enough_cycles_are_on_time() {
        let mut g = OverrunGuard::new(3);
        assert!(!g.observe(true));
        assert!(!g.observe(true));
        assert!(g.observe(true));
        assert_eq!(g.holds(), 1);
        for _ in 1..OVERRUN_RELEASE_CYCLES {
            assert!(g.observe(false));
        }
        // A late cycle in between starts the release count again.
        assert!(g.observe(true));
        for _ in 1..OVERRUN_RELEASE_CYCLES {
            assert!(g.observe(false));
        }
        assert!(!g.observe(false));
        assert_eq!(g.holds(), 1);
        assert_eq!(g.late_cycles(), 4);
    }
}
