//! What every process of the set does the same way: command-line arguments,
//! termination signals, the data directory and the heartbeat.

use poke_contract::messages::{Heartbeat, ProcessKind, ProcessState, Stamp};
use poke_contract::services::{Ipc, ServiceOpenError};
use crate::time::monotonic_ns;
use core::fmt;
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

/// A command-line argument error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArgError {
    /// An option that the program does not know.
    Unknown(String),
    /// An option that needs a value was last.
    MissingValue(String),
    /// An option's value does not parse or is out of range.
    Invalid {
        /// The option.
        option: String,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
}

impl fmt::Display for ArgError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ArgError::Unknown(o) => write!(f, "unknown option {o:?} (see --help)"),
            ArgError::MissingValue(o) => write!(f, "option {o} needs a value"),
            ArgError::Invalid { option, value, allowed } => {
                write!(f, "{option} {value:?}: allowed {allowed}")
            }
        }
    }
}

impl std::error::Error for ArgError {}

/// A minimal `--key value` / `--flag` parser with precise errors.
#[derive(Debug, Clone)]
pub struct Args {
    pairs: Vec<(String, Option<String>)>,
    used: Vec<bool>,
}

impl Args {
    /// Parses `args` (without the program name). `flags` lists the options
    /// that take no value; every other `--option` takes one.
    pub fn parse<I: IntoIterator<Item = String>>(args: I, flags: &[&str]) -> Result<Self, ArgError> {
        let mut pairs = Vec::new();
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            if !a.starts_with("--") {
                return Err(ArgError::Unknown(a));
            }
            if let Some((k, v)) = a.split_once('=') {
                pairs.push((k.to_string(), Some(v.to_string())));
            } else if flags.contains(&a.as_str()) {
                pairs.push((a, None));
            } else {
                let v = it.next().ok_or_else(|| ArgError::MissingValue(a.clone()))?;
                pairs.push((a, Some(v)));
            }
        }
        let used = vec![false; pairs.len()];
        Ok(Args { pairs, used })
    }

    /// True if `--flag` was given.
    pub fn flag(&mut self, name: &str) -> bool {
        let mut found = false;
        for (i, (k, _)) in self.pairs.iter().enumerate() {
            if k == name {
                self.used[i] = true;
                found = true;
            }
        }
        found
    }

    /// The value of `--name`, if given (the last one wins).
    pub fn value(&mut self, name: &str) -> Option<String> {
        let mut v = None;
        for (i, (k, val)) in self.pairs.iter().enumerate() {
            if k == name {
                self.used[i] = true;
                v = val.clone();
            }
        }
        v
    }

    /// The value of `--name` parsed as `T`, checked by `ok`; `default` if absent.
    pub fn parsed<T: core::str::FromStr + Copy>(
        &mut self,
        name: &str,
        default: T,
        allowed: &str,
        ok: impl Fn(T) -> bool,
    ) -> Result<T, ArgError> {
        match self.value(name) {
            None => Ok(default),
            Some(s) => match s.parse::<T>() {
                Ok(v) if ok(v) => Ok(v),
                _ => Err(ArgError::Invalid { option: name.into(), value: s, allowed: allowed.into() }),
            },
        }
    }

    /// The validated `--domain` (default `default`).
    pub fn domain(&mut self) -> Result<poke_contract::Domain, ArgError> {
        match self.value("--domain") {
            None => Ok(poke_contract::Domain::default_domain()),
            Some(s) => poke_contract::Domain::new(&s).map_err(|e| ArgError::Invalid {
                option: "--domain".into(),
                value: s,
                allowed: format!("1..={} characters of A-Z a-z 0-9 _ - ({e})", poke_contract::Domain::MAX_LEN),
            }),
        }
    }

    /// Fails on the first option no accessor asked for.
    pub fn finish(&self) -> Result<(), ArgError> {
        match self.pairs.iter().zip(&self.used).find(|(_, u)| !**u) {
            Some(((k, _), _)) => Err(ArgError::Unknown(k.clone())),
            None => Ok(()),
        }
    }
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
        Ok(HeartbeatPublisher { publisher, beat, last_ns: 0 })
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
        self.beat.stamp = Stamp { t_ns: now, seq: self.beat.stamp.seq + 1 };
        self.last_ns = now;
        let _ = self.publisher.send_copy(self.beat);
    }
}

/// The `main` of every process of the set: `--help` prints `usage`; a
/// `parse` error exits 2, a `run` error exits 1, each as `NAME: error: …`.
pub fn process_main<C>(
    name: &str,
    usage: &str,
    parse: impl FnOnce(Vec<String>) -> Result<C, String>,
    run: impl FnOnce(C) -> Result<(), String>,
) -> std::process::ExitCode {
    install_termination_handler();
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if argv.iter().any(|a| a == "--help" || a == "-h") {
        print!("{usage}");
        return std::process::ExitCode::SUCCESS;
    }
    let config = match parse(argv) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    match run(config) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            std::process::ExitCode::from(1)
        }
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
