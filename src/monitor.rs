//! The launcher's view of the running set: heartbeats and controller status.

use poke_contract::*;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::node::Node;

/// Latest heartbeat of each process kind.
pub struct Monitor {
    heartbeats: Subscriber<Ipc, Heartbeat, ()>,
    latest: [Option<Heartbeat>; 4],
    /// When each kind's latest heartbeat arrived (wall clock).
    seen: [Option<std::time::Instant>; 4],
}

impl Monitor {
    /// Subscribes to the heartbeat topic.
    pub fn new(node: &Node<Ipc>) -> anyhow::Result<Self> {
        let heartbeats = heartbeat(node)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {HEARTBEAT}: {e:?}"))?;
        Ok(Monitor { heartbeats, latest: [None; 4], seen: [None; 4] })
    }

    /// Reads all pending heartbeats.
    pub fn poll(&mut self) {
        while let Ok(Some(s)) = self.heartbeats.receive() {
            let hb = *s.payload();
            if let Some(kind) = ProcessKind::from_code(hb.process) {
                self.latest[kind.code() as usize] = Some(hb);
                self.seen[kind.code() as usize] = Some(std::time::Instant::now());
            }
        }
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
        self.seen[kind.code() as usize].map(|t| t.elapsed())
    }

    /// A counter of `kind`'s heartbeat (0 if absent).
    pub fn counter(&self, kind: ProcessKind, i: usize) -> u64 {
        self.get(kind).map(|h| h.counters[i]).unwrap_or(0)
    }

}
