//! The schedule of a fixed-period loop on absolute deadlines, without the
//! clock: given the time the loop is ready to wait, it says which deadline
//! to sleep to, whether the cycle is late and how many deadlines it skips.
//! [`PeriodicClock`](crate::time::PeriodicClock) sleeps to what it plans.

/// What [`DeadlineSchedule::plan`] decided for one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlannedCycle {
    /// The deadline to sleep to, ns (in the past for a late cycle: no sleep).
    pub deadline_ns: u64,
    /// The loop was ready only after its deadline had passed: this cycle
    /// starts late, without sleeping.
    pub late: bool,
    /// Deadlines skipped: those more than one period in the past when the
    /// loop was ready. They are never run back to back.
    pub overruns: u64,
}

/// Absolute deadlines `first + k × period`. A loop that falls behind skips
/// the deadlines it missed, so at most one cycle starts without a sleep and
/// the schedule never bunches up; the deadlines stay on the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeadlineSchedule {
    period_ns: u64,
    next_ns: u64,
}

impl DeadlineSchedule {
    /// A schedule whose first deadline is `first_ns`.
    pub fn new(period_ns: u64, first_ns: u64) -> Self {
        DeadlineSchedule { period_ns: period_ns.max(1), next_ns: first_ns }
    }

    /// A schedule on the grid of whole periods of the clock (`k × period`),
    /// its first deadline the first grid point after `now_ns`: loops of
    /// different threads or processes then share their deadlines.
    pub fn on_grid(period_ns: u64, now_ns: u64) -> Self {
        let period_ns = period_ns.max(1);
        DeadlineSchedule { period_ns, next_ns: (now_ns / period_ns + 1) * period_ns }
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The next deadline, ns.
    pub fn next_ns(&self) -> u64 {
        self.next_ns
    }

    /// Plans the cycle of a loop ready at `now_ns` and advances the schedule
    /// by one period past the planned deadline.
    pub fn plan(&mut self, now_ns: u64) -> PlannedCycle {
        let mut overruns = 0;
        if now_ns > self.next_ns + self.period_ns {
            let behind = (now_ns - self.next_ns) / self.period_ns;
            overruns = behind;
            self.next_ns += behind * self.period_ns;
        }
        let deadline_ns = self.next_ns;
        self.next_ns += self.period_ns;
        PlannedCycle { deadline_ns, late: now_ns > deadline_ns, overruns }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn on_time_cycles_sleep_to_successive_deadlines() {
        let mut s = DeadlineSchedule::new(P, 10 * P);
        for k in 0..5 {
            let c = s.plan(10 * P + k * P - 300_000);
            assert_eq!(c, PlannedCycle { deadline_ns: 10 * P + k * P, late: false, overruns: 0 });
        }
    }

    #[test]
    fn a_slightly_late_cycle_runs_at_once_without_skipping() {
        let mut s = DeadlineSchedule::new(P, 10 * P);
        let c = s.plan(10 * P + 400_000);
        assert_eq!(c, PlannedCycle { deadline_ns: 10 * P, late: true, overruns: 0 });
        assert_eq!(s.next_ns(), 11 * P);
    }

    #[test]
    fn missed_deadlines_are_skipped_not_bunched() {
        let mut s = DeadlineSchedule::new(P, 10 * P);
        // Ready 4.5 periods after the deadline: 4 are skipped, one runs now.
        let c = s.plan(14 * P + 500_000);
        assert_eq!(c, PlannedCycle { deadline_ns: 14 * P, late: true, overruns: 4 });
        // The next cycle sleeps again: it is on time, one period later.
        let d = s.plan(14 * P + 600_000);
        assert_eq!(d, PlannedCycle { deadline_ns: 15 * P, late: false, overruns: 0 });
    }

    #[test]
    fn the_grid_is_whole_periods_of_the_clock() {
        let s = DeadlineSchedule::on_grid(P, 7 * P + 123);
        assert_eq!(s.next_ns(), 8 * P);
        let s = DeadlineSchedule::on_grid(P, 7 * P);
        assert_eq!(s.next_ns(), 8 * P);
    }
}
