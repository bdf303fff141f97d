//! Shared harness of the system tests: real process binaries, real iceoryx2,
//! one domain per test so that tests run in parallel without seeing each other.
#![allow(dead_code)]

pub mod python;

use iceoryx2::node::Node;
use poke_contract::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Directory of the built binaries (next to `poke`).
pub fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_poke")).parent().unwrap().to_path_buf()
}

/// Path of a process binary.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(p.is_file(), "{} is not built; run the workspace's tests with `cargo test`", p.display());
    p
}

/// The checkout's data directory (robots/, objects/, config/).
pub fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A domain no other test (or test run) uses; see [`TestDomain`].
pub fn unique_domain(test: &str) -> TestDomain {
    let n = COUNTER.fetch_add(1, Ordering::SeqCst);
    let short: String = test.chars().filter(|c| c.is_ascii_alphanumeric()).take(20).collect();
    TestDomain(Domain::new(&format!("t{}_{}_{}", std::process::id(), n, short)).unwrap())
}

/// A test's domain. Dropped (declare it before the processes and ports of
/// the test, so it is dropped after them), it removes iceoryx2's global
/// segment of the domain if no node is left: processes a test starts
/// itself ([`Proc::start_in`]) do not go through the launcher, which does
/// that for the sets it runs, and each test run would leave one segment per
/// domain in /dev/shm.
pub struct TestDomain(pub Domain);

impl std::ops::Deref for TestDomain {
    type Target = Domain;
    fn deref(&self) -> &Domain {
        &self.0
    }
}

impl Drop for TestDomain {
    fn drop(&mut self) {
        // Processes stopped by a signal leave their nodes dead.
        let _ = poke_contract::services::release_domain(&self.0);
    }
}

/// Where a test's process logs go.
pub fn log_dir(domain: &Domain) -> PathBuf {
    let d = std::env::temp_dir().join("poke-tests").join(domain.name());
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A child process that is stopped (SIGTERM, then SIGKILL) and reaped on drop.
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub log: PathBuf,
}

impl Proc {
    /// Starts `name` with `args`; stderr and stdout go to a log file.
    pub fn start(domain: &Domain, name: &str, args: &[&str]) -> Proc {
        let log = log_dir(domain).join(format!("{name}.log"));
        let out = std::fs::File::create(&log).unwrap();
        let child = Command::new(bin(name))
            .args(args)
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Proc { name: name.into(), child, log }
    }

    /// Starts a process of the set in `domain` with `--domain` added.
    pub fn start_in(domain: &Domain, name: &str, args: &[&str]) -> Proc {
        let mut all = vec!["--domain", domain.name()];
        all.extend_from_slice(args);
        Proc::start(domain, name, &all)
    }

    /// The log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Sends `sig` to the process.
    pub fn signal(&self, sig: i32) {
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }

    /// Waits for the process to exit, up to `timeout`.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            if start.elapsed() > timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Stops the process (SIGTERM, SIGKILL after 5 s) and returns its status.
    pub fn stop(&mut self) -> std::process::ExitStatus {
        if let Ok(Some(s)) = self.child.try_wait() {
            return s;
        }
        self.signal(libc::SIGTERM);
        match self.wait_exit(Duration::from_secs(5)) {
            Some(s) => s,
            None => {
                let _ = self.child.kill();
                self.child.wait().unwrap()
            }
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The JSON document in `path` (panics if it is missing or not JSON).
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON ({e}): {text}", path.display()))
}

/// The number at `key` of a JSON object (panics naming the key if it is
/// missing or not a number).
pub fn json_number(doc: &serde_json::Value, key: &str) -> f64 {
    doc.get(key).and_then(serde_json::Value::as_f64).unwrap_or_else(|| panic!("no number {key} in {doc}"))
}

/// The test's own node in `domain`.
pub fn node(domain: &Domain) -> Node<Ipc> {
    create_node(domain, "test").unwrap()
}

/// Waits until every process kind in `kinds` has published a Ready heartbeat.
pub fn wait_ready(node: &Node<Ipc>, kinds: &[ProcessKind], procs: &mut [&mut Proc], timeout: Duration) {
    let sub = heartbeat(node).unwrap().subscriber_builder().create().unwrap();
    let mut ready = vec![false; kinds.len()];
    let start = Instant::now();
    while !ready.iter().all(|r| *r) {
        while let Ok(Some(s)) = sub.receive() {
            let hb = s.payload();
            for (i, k) in kinds.iter().enumerate() {
                if hb.process == k.code() && hb.state == ProcessState::Ready.code() {
                    ready[i] = true;
                }
            }
        }
        for p in procs.iter_mut() {
            if let Ok(Some(status)) = p.child.try_wait() {
                panic!("{} exited early ({status}); log:\n{}", p.name, p.log_text());
            }
        }
        if start.elapsed() > timeout {
            let logs: String = procs.iter().map(|p| format!("--- {}:\n{}\n", p.name, p.log_text())).collect();
            panic!("not ready within {timeout:?}: {kinds:?} ready = {ready:?}\n{logs}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[allow(unused_imports)] // not every test binary uses it
pub use poke_contract::leftovers;

/// Where the tests park the PA-10's pusher: high in the far corner, out of
/// the way of the object and of the camera's view of it.
pub const PARK_POINT: [f64; 3] = [0.18, -0.18, 0.14];

/// Sends the goal that moves the pusher to [`PARK_POINT`] at 0.15 m/s; returns its id.
pub fn send_park_goal(client: &mut poke_runtime::client::ControllerClient) -> u64 {
    send_point_goal(client, PARK_POINT, 0.15)
}

/// Sends a goal that moves the pusher to `point` at `speed` (m/s); returns its id.
pub fn send_point_goal(client: &mut poke_runtime::client::ControllerClient, point: [f64; 3], speed: f64) -> u64 {
    let mut goal = PusherGoal {
        goal_id: client.new_goal_id(),
        kind: GoalKind::Polyline.code(),
        n_points: 1,
        speed,
        ..PusherGoal::default()
    };
    goal.points[0] = point;
    client.send_goal(&goal, Duration::from_secs(10)).unwrap();
    goal.goal_id
}
pub mod hardware_conformance;
