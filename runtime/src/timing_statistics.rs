//! Timing measures of a real-time loop, taken without disturbing it: the
//! loop pushes one [`TimingSample`] per cycle into a [`SampleQueue`]
//! (bounded, lock-free; a full queue counts the sample as dropped), and
//! another thread drains it into a [`TimingAggregator`] (fixed-bucket
//! histograms) and publishes the contract's `TimingStatistics` at 1 Hz with
//! a [`TimingPublisher`].

use crate::realtime_setup::AppliedScheduling;
use crate::time::{monotonic_ns, LatencyHistogram};
use crossbeam::queue::ArrayQueue;
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use poke_contract::messages::{ProcessKind, Stamp, TimingStatistics, MAX_TIMING_MEASURES};
use poke_contract::services::{Ipc, ServiceOpenError};
use std::sync::atomic::{AtomicU64, Ordering};

/// Samples a queue holds: 1 s of a 1 kHz loop.
pub const SAMPLE_QUEUE: usize = 1024;

/// One cycle's measures, ns, in the publisher's measure order
/// (`poke_contract::timing_measures`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimingSample {
    /// The measures; entries past the aggregator's `n_measures` are ignored.
    pub values_ns: [u64; MAX_TIMING_MEASURES],
    /// Which of `values_ns` were measured this cycle (bit i: measure i).
    pub valid: u8,
    /// The cycle started after its deadline.
    pub late: bool,
    /// Deadlines skipped before this cycle.
    pub overruns: u64,
}

/// The bounded lock-free queue from the loop to its aggregator.
pub struct SampleQueue {
    queue: ArrayQueue<TimingSample>,
    dropped: AtomicU64,
}

impl Default for SampleQueue {
    fn default() -> Self {
        SampleQueue { queue: ArrayQueue::new(SAMPLE_QUEUE), dropped: AtomicU64::new(0) }
    }
}

impl SampleQueue {
    /// Queues a sample (the loop's side): no allocation, no lock; a full
    /// queue drops it and counts it.
    pub fn push(&self, sample: TimingSample) {
        if self.queue.push(sample).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Takes the oldest sample (the aggregator's side).
    pub fn pop(&self) -> Option<TimingSample> {
        self.queue.pop()
    }

    /// Samples dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Histograms of a loop's measures and its cycle counts.
#[derive(Debug, Clone)]
pub struct TimingAggregator {
    n_measures: usize,
    histograms: Box<[LatencyHistogram; MAX_TIMING_MEASURES]>,
    cycles: u64,
    late_cycles: u64,
    overruns: u64,
}

impl TimingAggregator {
    /// An aggregator of `n_measures` (at most `MAX_TIMING_MEASURES`) measures.
    pub fn new(n_measures: usize) -> Self {
        TimingAggregator {
            n_measures: n_measures.min(MAX_TIMING_MEASURES),
            histograms: Box::default(),
            cycles: 0,
            late_cycles: 0,
            overruns: 0,
        }
    }

    /// Records one sample.
    pub fn record(&mut self, s: &TimingSample) {
        self.cycles += 1;
        self.late_cycles += s.late as u64;
        self.overruns += s.overruns;
        for i in 0..self.n_measures {
            if s.valid & (1 << i) != 0 {
                self.histograms[i].record(s.values_ns[i]);
            }
        }
    }

    /// Records every sample waiting in `queue`.
    pub fn drain(&mut self, queue: &SampleQueue) {
        while let Some(s) = queue.pop() {
            self.record(&s);
        }
    }

    /// The histogram of measure `i`.
    pub fn histogram(&self, i: usize) -> &LatencyHistogram {
        &self.histograms[i.min(MAX_TIMING_MEASURES - 1)]
    }

    /// Cycles recorded.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// Late cycles recorded.
    pub fn late_cycles(&self) -> u64 {
        self.late_cycles
    }

    /// The contract message of what was recorded (stamp and process left to
    /// the publisher).
    pub fn statistics(&self, scheduling: AppliedScheduling, dropped: u64) -> TimingStatistics {
        let mut m = TimingStatistics {
            n_measures: self.n_measures as u32,
            sched_policy: scheduling.fifo as u32,
            sched_priority: scheduling.priority as u32,
            cycles: self.cycles,
            late_cycles: self.late_cycles,
            overruns: self.overruns,
            dropped_samples: dropped,
            ..TimingStatistics::default()
        };
        for (i, h) in self.histograms.iter().enumerate().take(self.n_measures) {
            m.count[i] = h.count();
            m.p50_ns[i] = h.quantile_ns(0.5);
            m.p99_ns[i] = h.quantile_ns(0.99);
            m.p999_ns[i] = h.quantile_ns(0.999);
            m.max_ns[i] = h.max_ns();
        }
        m
    }
}

/// Publishes a process's `TimingStatistics` once per wall-clock second.
pub struct TimingPublisher {
    publisher: Publisher<Ipc, TimingStatistics, ()>,
    process: ProcessKind,
    seq: u64,
    last_ns: u64,
}

impl TimingPublisher {
    /// Publication period, ns (wall clock).
    pub const PERIOD_NS: u64 = 1_000_000_000;

    /// Creates the publisher of `process`.
    pub fn new(node: &Node<Ipc>, process: ProcessKind) -> Result<Self, ServiceOpenError> {
        let publisher = poke_contract::services::timing_statistics(node)?
            .publisher_builder()
            .create()
            .map_err(|e| ServiceOpenError { service: poke_contract::services::TIMING_STATISTICS, reason: format!("{e:?}") })?;
        Ok(TimingPublisher { publisher, process, seq: 0, last_ns: monotonic_ns() })
    }

    /// Publishes `make()`'s statistics if a period has passed since the last.
    pub fn tick(&mut self, make: impl FnOnce() -> TimingStatistics) {
        let now = monotonic_ns();
        if now.saturating_sub(self.last_ns) >= Self::PERIOD_NS {
            self.last_ns = now;
            self.send(make());
        }
    }

    /// Publishes `stats` now (e.g. the last one at the end of a run).
    pub fn send(&mut self, mut stats: TimingStatistics) {
        stats.stamp = Stamp { t_ns: monotonic_ns(), seq: self.seq };
        stats.process = self.process.code();
        self.seq += 1;
        let _ = self.publisher.send_copy(stats);
    }
}

/// Aggregates a loop's samples in a thread of its own and publishes them,
/// for a process whose other threads have no room for it (the hardware's).
pub struct TimingThread {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl TimingThread {
    /// Starts the thread (its own node `node_name`): every 10 ms it drains
    /// `queue` into an aggregator of `n_measures`, and publishes as `process`
    /// in `domain` once a second (and once more when stopped), with the
    /// loop's scheduling (a SCHED_FIFO priority, 0 if normal) read at each
    /// publication. A port it cannot create is reported as a warning.
    pub fn spawn(
        domain: &poke_contract::Domain,
        node_name: &str,
        process: ProcessKind,
        n_measures: usize,
        queue: std::sync::Arc<SampleQueue>,
        scheduling: std::sync::Arc<std::sync::atomic::AtomicU32>,
    ) -> Result<Self, ServiceOpenError> {
        let (domain, name) = (domain.clone(), node_name.to_string());
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name(node_name.to_string())
            .spawn(move || {
                let publisher = poke_contract::create_node(&domain, &name).and_then(|node| Ok((TimingPublisher::new(&node, process)?, node)));
                let (mut publisher, _node) = match publisher {
                    Ok(p) => p,
                    Err(e) => {
                        eprintln!("{name}: warning: no timing statistics: {e}");
                        return;
                    }
                };
                let mut aggregator = TimingAggregator::new(n_measures);
                let sched = || AppliedScheduling::from_priority(scheduling.load(Ordering::Relaxed));
                while !flag.load(Ordering::Relaxed) {
                    aggregator.drain(&queue);
                    publisher.tick(|| aggregator.statistics(sched(), queue.dropped()));
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                aggregator.drain(&queue);
                publisher.send(aggregator.statistics(sched(), queue.dropped()));
            })
            .map_err(|e| ServiceOpenError { service: poke_contract::services::TIMING_STATISTICS, reason: e.to_string() })?;
        Ok(TimingThread { stop, handle: Some(handle) })
    }

    /// Publishes the last statistics and ends the thread.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_aggregated_and_a_full_queue_counts_drops() {
        let q = SampleQueue::default();
        for k in 0..SAMPLE_QUEUE as u64 + 5 {
            let late = k % 100 == 0;
            q.push(TimingSample { values_ns: [k * 1000, 7000, 0, 0], valid: 0b11, late, overruns: late as u64 * 2 });
        }
        assert_eq!(q.dropped(), 5);
        let mut a = TimingAggregator::new(2);
        a.drain(&q);
        assert!(q.pop().is_none());
        let s = a.statistics(AppliedScheduling { fifo: true, priority: 40, memory_locked: true }, q.dropped());
        assert_eq!((s.cycles, s.late_cycles, s.overruns, s.dropped_samples), (1024, 11, 22, 5));
        assert_eq!((s.sched_policy, s.sched_priority, s.n_measures), (1, 40, 2));
        assert_eq!(s.count, [1024, 1024, 0, 0]);
        assert_eq!(s.p50_ns[1], 7000);
        assert_eq!(s.max_ns[0], 1023 * 1000);
        assert_eq!(s.p50_ns[0], 512_000);
        assert!(s.p99_ns[0] <= s.p999_ns[0] && s.p999_ns[0] <= s.max_ns[0]);
    }
}
