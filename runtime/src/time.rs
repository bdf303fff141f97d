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
    /// are being made up (`None`), else after sleeping to the next deadline
    /// (what that wake-up saw).
    pub fn next_tick(&mut self) -> Option<Wakeup> {
        if self.behind > 0 {
            self.behind -= 1;
            return None;
        }
        let wake = self.clock.wait();
        let missed = wake.overruns;
        self.behind = missed.min(Self::MAX_CATCH_UP);
        self.dropped += missed - self.behind;
        Some(wake)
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

/// Linear buckets of 1 µs below this many µs.
const LINEAR_US: u64 = 1024;
/// Sub-buckets per power of two above [`LINEAR_US`] (1.6 % resolution).
const SUB_BUCKETS: u64 = 64;
/// Powers of two covered above [`LINEAR_US`]: up to 2^26 µs (67 s).
const OCTAVES: u64 = 16;
/// Buckets in all; the last one also takes everything beyond the range.
const BUCKETS: usize = (LINEAR_US + OCTAVES * SUB_BUCKETS) as usize;

/// A fixed-bucket latency histogram (no allocation), for loop measures.
/// Buckets are 1 µs wide up to 1.024 ms, then 64 per power of two (about
/// 1.6 % of the value) up to 67 s, so the tail's quantiles are resolved
/// instead of collapsing onto the maximum.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    buckets: [u64; BUCKETS],
    count: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram { buckets: [0; BUCKETS], count: 0, max_ns: 0, sum_ns: 0 }
    }
}

/// The bucket of `us` microseconds.
fn bucket_of(us: u64) -> usize {
    if us < LINEAR_US {
        return us as usize;
    }
    let octave = 63 - us.leading_zeros() as u64; // >= 10
    let sub = (us >> (octave - 6)) & (SUB_BUCKETS - 1);
    let i = LINEAR_US + (octave - 10) * SUB_BUCKETS + sub;
    (i as usize).min(BUCKETS - 1)
}

/// The upper edge of bucket `i`, ns.
fn upper_edge_ns(i: usize) -> u64 {
    let i = i as u64;
    if i < LINEAR_US {
        return (i + 1) * 1000;
    }
    let octave = (i - LINEAR_US) / SUB_BUCKETS + 10;
    let sub = (i - LINEAR_US) % SUB_BUCKETS;
    ((SUB_BUCKETS + sub + 1) << (octave - 6)) * 1000
}

impl LatencyHistogram {
    /// Records one latency.
    pub fn record(&mut self, ns: u64) {
        self.buckets[bucket_of(ns / 1000)] += 1;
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
    /// The q-quantile (0..=1) in ns: the upper edge of its bucket (1 µs
    /// resolution up to 1 ms, 1.6 % above), never above the maximum.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let target = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut acc = 0;
        for (i, n) in self.buckets.iter().enumerate() {
            acc += n;
            if acc >= target {
                return upper_edge_ns(i).min(self.max_ns);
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

    #[test]
    fn the_tail_is_resolved_not_collapsed_onto_the_maximum() {
        let mut h = LatencyHistogram::default();
        // 9980 fast cycles, 19 at 3 ms, one at 40 ms: p99.9 is 3 ms, not 40.
        for _ in 0..9980 {
            h.record(20_000);
        }
        for _ in 0..19 {
            h.record(3_000_000);
        }
        h.record(40_000_000);
        let p999 = h.quantile_ns(0.999);
        assert!((3_000_000..=3_050_000).contains(&p999), "p99.9 {p999}");
        assert_eq!(h.quantile_ns(1.0), 40_000_000);
        assert_eq!(h.quantile_ns(0.5), 21_000);
    }

    #[test]
    fn buckets_are_contiguous_and_their_edges_grow() {
        let mut last = 0;
        for i in 0..BUCKETS {
            let edge = upper_edge_ns(i);
            assert!(edge > last, "bucket {i}");
            // The value just below the edge lands in the bucket.
            assert_eq!(bucket_of(edge / 1000 - 1), i, "bucket {i}");
            last = edge;
        }
    }
}
