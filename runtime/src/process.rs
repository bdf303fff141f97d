//! What every process of the set does the same way: termination signals,
//! the data directory and the heartbeat (the command lines are clap's).

use poke_contract::messages::{Heartbeat, ProcessKind, ProcessState, Stamp};
use poke_contract::services::{Ipc, ServiceOpenError};
use crate::time::monotonic_ns;
use core::sync::atomic::{AtomicBool, Ordering};
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use std::path::{Path, PathBuf};

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_sig: libc::c_int) {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// Installs SIGINT and SIGTERM handlers that only set a flag (see
/// [`termination_requested`]). Blocking system calls are interrupted (no
/// `SA_RESTART`), so loops notice the request promptly.
pub fn install_termination_handler() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let mut action: libc::sigaction = core::mem::zeroed();
        action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
        libc::sigemptyset(&mut action.sa_mask);
        action.sa_flags = 0;
        libc::sigaction(libc::SIGINT, &action, core::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &action, core::ptr::null_mut());
    }
}

/// True once SIGINT or SIGTERM was received (or [`request_termination`] called).
pub fn termination_requested() -> bool {
    TERMINATE.load(Ordering::Relaxed)
}

/// Asks this process's loops to stop, as a signal would.
pub fn request_termination() {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// The directory that holds `robots/`, `objects/`, `config/` and `tasks/`.
///
/// `--data DIR` wins, then the `POKE_DATA` environment variable, then the
/// source checkout this binary was built from, then the current directory.
pub fn data_root(explicit: Option<String>) -> PathBuf {
    if let Some(d) = explicit {
        return PathBuf::from(d);
    }
    if let Ok(d) = std::env::var("POKE_DATA") {
        return PathBuf::from(d);
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(Path::to_path_buf);
    if let Some(b) = built {
        if b.join("robots").is_dir() {
            return b;
        }
    }
    PathBuf::from(".")
}

/// Publishes this process's [`Heartbeat`] at 10 Hz of wall-clock time.
pub struct HeartbeatPublisher {
    publisher: Publisher<Ipc, Heartbeat, ()>,
    beat: Heartbeat,
    last_ns: u64,
    /// Heartbeats sent: the next one's `seq` (the first is 0, CONTRACT.md).
    sent: u64,
}

impl HeartbeatPublisher {
    /// Period of the heartbeat, ns of wall-clock time.
    pub const PERIOD_NS: u64 = poke_contract::timing::HEARTBEAT_PERIOD_NS;

    /// Creates the heartbeat publisher of a process (state `Starting`).
    pub fn new(node: &Node<Ipc>, process: ProcessKind) -> Result<Self, ServiceOpenError> {
        let service = poke_contract::services::heartbeat(node)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| ServiceOpenError { service: poke_contract::HEARTBEAT, reason: format!("{e:?}") })?;
        let beat = Heartbeat {
            process: process.code(),
            pid: std::process::id(),
            state: ProcessState::Starting.code(),
            ..Heartbeat::default()
        };
        Ok(HeartbeatPublisher { publisher, beat, last_ns: 0, sent: 0 })
    }

    /// Sets the state and detail text; publishes at once if the state changed.
    pub fn set_state(&mut self, state: ProcessState, detail: &str) {
        let changed = self.beat.state != state.code();
        self.beat.state = state.code();
        self.beat.set_detail(detail);
        if changed {
            self.send();
        }
    }

    /// Sets the counters (at most 8) and the robot time reached.
    pub fn set_counters(&mut self, robot_time_ns: u64, counters: &[u64]) {
        let n = counters.len().min(8);
        self.beat.counters[..n].copy_from_slice(&counters[..n]);
        self.beat.n_counters = n as u32;
        self.beat.robot_time_ns = robot_time_ns;
    }

    /// Publishes if a heartbeat period has passed since the last one.
    pub fn tick(&mut self) {
        if monotonic_ns().saturating_sub(self.last_ns) >= Self::PERIOD_NS {
            self.send();
        }
    }

    /// Publishes now.
    pub fn send(&mut self) {
        let now = monotonic_ns();
        self.beat.stamp = Stamp { t_ns: now, seq: self.sent };
        self.sent += 1;
        self.last_ns = now;
        let _ = self.publisher.send_copy(self.beat);
    }
}

/// A data file given by name or path: `NAME` means `DATA/DIR/NAME.toml`;
/// a value ending in `.toml` or containing `/` is a path.
pub fn data_file(data: &Path, dir: &str, value: &str) -> PathBuf {
    if value.ends_with(".toml") || value.contains('/') {
        PathBuf::from(value)
    } else {
        data.join(dir).join(format!("{value}.toml"))
    }
}
