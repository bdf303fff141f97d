//! The clocks of the contract, and the absolute-time periodic clock that the
//! real-time loops own.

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
#[derive(Debug, Clone)]
pub struct PeriodicClock {
    period_ns: u64,
    next_ns: u64,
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
}

impl PeriodicClock {
    /// A clock whose first deadline is one period from now.
    pub fn new(period_ns: u64) -> Self {
        PeriodicClock { period_ns, next_ns: monotonic_ns() + period_ns }
    }

    /// Sleeps until the next deadline and advances it by one period. If the
    /// loop is already past one or more deadlines, they are counted as
    /// overruns and the clock re-phases to the next future deadline.
    pub fn wait(&mut self) -> Wakeup {
        let mut overruns = 0;
        let now = monotonic_ns();
        if now > self.next_ns + self.period_ns {
            let behind = (now - self.next_ns) / self.period_ns;
            overruns = behind;
            self.next_ns += behind * self.period_ns;
        }
        let deadline = self.next_ns;
        let ts = libc::timespec {
            tv_sec: (deadline / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline % 1_000_000_000) as libc::c_long,
        };
        loop {
            // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
            let rc = unsafe {
                libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, core::ptr::null_mut())
            };
            if rc != libc::EINTR {
                break;
            }
            if crate::process::termination_requested() {
                break;
            }
        }
        let woke = monotonic_ns();
        self.next_ns += self.period_ns;
        Wakeup { deadline_ns: deadline, latency_ns: woke.saturating_sub(deadline), overruns }
    }
}

/// The clock of a hardware's servo loop in realtime: one tick per period of
/// wall time, also when the loop ran late. Where [`PeriodicClock`] skips the
/// periods a late loop missed, this clock hands them out without sleeping,
/// one per [`next_tick`](Self::next_tick) (at most [`Self::MAX_CATCH_UP`]
/// after one wake-up), so the hardware's tick keeps counting milliseconds
/// (CONTRACT.md: `tick` +1 per `TICK_NS`) and its states come in a burst.
#[derive(Debug, Clone)]
pub struct TickClock {
    clock: PeriodicClock,
    behind: u64,
    dropped: u64,
}

impl TickClock {
    /// Most missed periods made up after one wake-up; the rest are dropped
    /// (counted in [`dropped`](Self::dropped)).
    pub const MAX_CATCH_UP: u64 = 100;

    /// A clock whose first tick is one period from now.
    pub fn new(period_ns: u64) -> Self {
        TickClock { clock: PeriodicClock::new(period_ns), behind: 0, dropped: 0 }
    }

    /// Returns at the next tick's time: at once while periods missed earlier
    /// are being made up, else after sleeping to the next deadline.
    pub fn next_tick(&mut self) {
        if self.behind > 0 {
            self.behind -= 1;
            return;
        }
        let missed = self.clock.wait().overruns;
        self.behind = missed.min(Self::MAX_CATCH_UP);
        self.dropped += missed - self.behind;
    }

    /// Missed periods still to be made up.
    pub fn behind(&self) -> u64 {
        self.behind
    }

    /// Periods missed and not made up (more than [`Self::MAX_CATCH_UP`] at once).
    pub fn dropped(&self) -> u64 {
        self.dropped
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
    fn tick_clock_makes_up_missed_periods() {
        let mut clock = TickClock::new(1_000_000);
        clock.next_tick();
        // The loop stalls for at least 30 periods (a preempted process):
        // the ticks it missed are handed out without sleeping.
        std::thread::sleep(std::time::Duration::from_millis(30));
        clock.next_tick();
        let behind = clock.behind();
        assert!(behind >= 28, "{behind} periods to make up after a 30 ms stall");
        clock.next_tick();
        assert_eq!(clock.behind(), behind - 1, "a made-up tick comes without a wait");
        assert_eq!(clock.dropped(), 0);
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
