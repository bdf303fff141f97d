//! The clocks of the contract, and the absolute-time periodic clock that the
//! real-time loops own.

pub use crate::deadline_schedule::{DeadlineSchedule, PlannedCycle};

/// Current `CLOCK_MONOTONIC` time in nanoseconds.
///
/// In realtime mode every [`Stamp`](poke_contract::Stamp) of the set is on this clock.
/// In lockstep mode robot time is simulated time (tick × 1 ms) instead.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into valid memory.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// CPU time this thread has used, ns (`CLOCK_THREAD_CPUTIME_ID`): the
/// cost of a computation without the waits for a CPU that wall time holds
/// on a loaded machine.
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into valid memory.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A fixed-period clock on `CLOCK_MONOTONIC` that sleeps to absolute
/// deadlines with `clock_nanosleep(TIMER_ABSTIME)`: the period does not drift
/// with the loop body's run time, and no allocation or lock is involved.
/// Its deadlines are a [`DeadlineSchedule`]: missed ones are skipped.
#[derive(Debug, Clone)]
pub struct PeriodicClock {
    schedule: DeadlineSchedule,
}

/// What one [`PeriodicClock::wait`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wakeup {
    /// The deadline the clock slept to, ns.
    pub deadline_ns: u64,
    /// How late the thread woke after the deadline, ns.
    pub latency_ns: u64,
    /// Whole periods skipped because the loop ran later than its next deadline.
    pub overruns: u64,
    /// The loop was ready only after the deadline: no sleep (a late cycle).
    pub late: bool,
}

impl PeriodicClock {
    /// A clock whose first deadline is one period from now.
    pub fn new(period_ns: u64) -> Self {
        PeriodicClock { schedule: DeadlineSchedule::new(period_ns, monotonic_ns() + period_ns) }
    }

    /// A clock on the grid of whole periods of `CLOCK_MONOTONIC`
    /// ([`DeadlineSchedule::on_grid`]): loops of different processes built
    /// this way sleep to the same deadlines.
    pub fn on_grid(period_ns: u64) -> Self {
        PeriodicClock { schedule: DeadlineSchedule::on_grid(period_ns, monotonic_ns()) }
    }

    /// The next deadline, ns.
    pub fn next_deadline_ns(&self) -> u64 {
        self.schedule.next_ns()
    }

    /// Sleeps until the next deadline and advances it by one period. If the
    /// loop is already past one or more deadlines, they are counted as
    /// overruns and the clock re-phases to the next future deadline.
    pub fn wait(&mut self) -> Wakeup {
        let planned = self.schedule.plan(monotonic_ns());
        sleep_until(planned.deadline_ns);
        let woke = monotonic_ns();
        Wakeup {
            deadline_ns: planned.deadline_ns,
            latency_ns: woke.saturating_sub(planned.deadline_ns),
            overruns: planned.overruns,
            late: planned.late,
        }
    }
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (absolute
/// `clock_nanosleep`, resumed after a signal unless termination was
/// requested); returns at once for a deadline in the past.
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, core::ptr::null_mut()) };
        if rc != libc::EINTR || crate::process::termination_requested() {
            break;
        }
    }
}

/// A fixed-bucket latency histogram (no allocation), for loop benchmarks.
/// Buckets are 1 µs wide up to 2 ms; later values land in the last bucket.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    buckets: [u64; 2001],
    count: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram { buckets: [0; 2001], count: 0, max_ns: 0, sum_ns: 0 }
    }
}

impl LatencyHistogram {
    /// Records one latency.
    pub fn record(&mut self, ns: u64) {
        let i = ((ns / 1000) as usize).min(2000);
        self.buckets[i] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns += ns as u128;
    }
    /// Number of recorded values.
    pub fn count(&self) -> u64 {
        self.count
    }
    /// Largest recorded value, ns.
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }
    /// Mean, ns (0 if empty).
    pub fn mean_ns(&self) -> f64 {
        if self.count == 0 { 0.0 } else { self.sum_ns as f64 / self.count as f64 }
    }
    /// The q-quantile (0..=1) in ns, at 1 µs resolution (upper bucket edge).
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let target = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut acc = 0;
        for (i, n) in self.buckets.iter().enumerate() {
            acc += n;
            if acc >= target {
                return if i == 2000 { self.max_ns } else { (i as u64 + 1) * 1000 };
            }
        }
        self.max_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_clock_keeps_absolute_deadlines() {
        let mut clock = PeriodicClock::new(1_000_000);
        let first = clock.wait();
        let mut last = first.deadline_ns;
        for _ in 1..20 {
            let w = clock.wait();
            // Deadlines stay on the absolute 1 ms grid, even after an overrun.
            assert_eq!((w.deadline_ns - first.deadline_ns) % 1_000_000, 0);
            assert!(w.deadline_ns > last);
            last = w.deadline_ns;
        }
    }

    #[test]
    fn histogram_quantiles() {
        let mut h = LatencyHistogram::default();
        for us in 1..=100u64 {
            h.record(us * 1000 - 500);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile_ns(0.5), 50_000);
        assert_eq!(h.quantile_ns(0.99), 99_000);
        assert_eq!(h.max_ns(), 99_500);
    }
}
