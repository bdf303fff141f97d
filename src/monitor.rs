//! The launcher's view of the running set: heartbeats and controller status.

use poke_contract::*;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::node::Node;
use std::time::{Duration, Instant};

/// How long a process of the set may go without a heartbeat while the
/// client watches ([`timing::HEARTBEAT_TIMEOUT_NS`]).
pub const HEARTBEAT_TIMEOUT: Duration = Duration::from_nanos(timing::HEARTBEAT_TIMEOUT_NS);

/// Latest heartbeat and timing statistics of each process kind, and when
/// each heartbeat arrived.
pub struct Monitor {
    heartbeats: Subscriber<Ipc, Heartbeat, ()>,
    latest: [Option<Heartbeat>; 4],
    /// Wall time each kind's newest heartbeat was received.
    received: [Option<Instant>; 4],
    /// The last [`Monitor::poll`].
    last_poll: Option<Instant>,
    /// Since when the client has polled without a gap of half the heartbeat
    /// limit: silence is counted from here at the earliest, so that a client
    /// busy elsewhere (training) does not blame the processes for it.
    watching_since: Instant,
    timing_sub: Subscriber<Ipc, TimingStatistics, ()>,
    timing: [Option<TimingStatistics>; 4],
}

impl Monitor {
    /// Subscribes to the heartbeat topic.
    pub fn new(node: &Node<Ipc>) -> anyhow::Result<Self> {
        let heartbeats = heartbeat(node)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {HEARTBEAT}: {e:?}"))?;
        let timing_sub = timing_statistics(node)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {TIMING_STATISTICS}: {e:?}"))?;
        Ok(Monitor {
            heartbeats,
            latest: [None; 4],
            received: [None; 4],
            last_poll: None,
            watching_since: Instant::now(),
            timing_sub,
            timing: [None; 4],
        })
    }

    /// Reads all pending heartbeats.
    pub fn poll(&mut self) {
        let now = Instant::now();
        if self.last_poll.is_none_or(|t| now - t > HEARTBEAT_TIMEOUT / 2) {
            self.watching_since = now;
        }
        self.last_poll = Some(now);
        while let Ok(Some(s)) = self.heartbeats.receive() {
            let hb = *s.payload();
            if let Some(kind) = ProcessKind::from_code(hb.process) {
                self.latest[kind.code() as usize] = Some(hb);
                self.received[kind.code() as usize] = Some(now);
            }
        }
        while let Ok(Some(s)) = self.timing_sub.receive() {
            let t = *s.payload();
            if let Some(kind) = ProcessKind::from_code(t.process) {
                self.timing[kind.code() as usize] = Some(t);
            }
        }
    }

    /// Latest timing statistics of `kind` (realtime mode).
    pub fn timing(&self, kind: ProcessKind) -> Option<&TimingStatistics> {
        self.timing[kind.code() as usize].as_ref()
    }

    /// How long the process `pid` of `kind` has been silent while the client
    /// watched; `None` before it has sent a heartbeat past `Starting` (a
    /// process busy loading its files is not judged).
    pub fn silent_for(&self, kind: ProcessKind, pid: u32) -> Option<Duration> {
        let k = kind.code() as usize;
        self.latest[k].as_ref().filter(|h| h.pid == pid && h.state != ProcessState::Starting.code())?;
        let since = self.received[k]?.max(self.watching_since);
        Some(since.elapsed())
    }

    /// Latest heartbeat of `kind`.
    pub fn get(&self, kind: ProcessKind) -> Option<&Heartbeat> {
        self.latest[kind.code() as usize].as_ref()
    }

    /// True if `kind` reported Ready (from the process with `pid`, if given).
    pub fn is_ready(&self, kind: ProcessKind, pid: Option<u32>) -> bool {
        self.get(kind).is_some_and(|h| {
            h.state == ProcessState::Ready.code() && pid.is_none_or(|p| p == h.pid)
        })
    }

    /// Wall time since `kind`'s latest heartbeat arrived (`None`: never).
    pub fn since(&self, kind: ProcessKind) -> Option<std::time::Duration> {
        self.received[kind.code() as usize].map(|t| t.elapsed())
    }

    /// A counter of `kind`'s heartbeat (0 if absent).
    pub fn counter(&self, kind: ProcessKind, i: usize) -> u64 {
        self.get(kind).map(|h| h.counters[i]).unwrap_or(0)
    }

}

/// Polls the heartbeats; fails naming the first process of `kinds` that has
/// been silent for longer than [`HEARTBEAT_TIMEOUT`], whether it is stopped
/// (SIGSTOP) or just not answering, and its last heartbeat's text.
pub fn check_heartbeats(
    monitor: &mut Monitor,
    procs: &crate::supervisor::ProcessSet,
    kinds: &[(ProcessKind, &'static str)],
) -> Result<(), poke_executive::SetError> {
    monitor.poll();
    for (kind, name) in kinds {
        let Some(pid) = procs.pid(name) else { continue };
        let Some(silent) = monitor.silent_for(*kind, pid).filter(|d| *d > HEARTBEAT_TIMEOUT) else { continue };
        let how = if crate::supervisor::is_stopped(pid) { "is stopped (SIGSTOP)" } else { "does not respond" };
        let detail = monitor.get(*kind).map(|h| h.detail()).filter(|d| !d.is_empty());
        return Err(poke_executive::SetError::Unresponsive(format!(
            "{name} (pid {pid}) {how}: no heartbeat for {:.2} s (limit {:.1} s){}",
            silent.as_secs_f64(),
            HEARTBEAT_TIMEOUT.as_secs_f64(),
            detail.map(|d| format!("; last heartbeat: {d}")).unwrap_or_default()
        )));
    }
    Ok(())
}
