//! System tests of the `poke` launcher: supervision, shutdown, cleanup.
//!
//! The lockstep-speed benchmark is ignored in the default run; every
//! benchmark of the workspace runs with
//! `cargo test --release --workspace -- --ignored --nocapture`.

mod common;

use common::*;
use poke_contract::*;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `poke run` in `domain`, stdout piped, stderr to a log file.
fn poke_run(domain: &Domain, extra: &[&str]) -> (std::process::Child, std::path::PathBuf) {
    let log = log_dir(domain).join("poke.stderr");
    let child = Command::new(bin("poke"))
        .args(["run", "--domain", domain.name()])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    (child, log)
}

/// Reads stdout lines until one contains `needle`; returns all lines read.
fn read_until(child: &mut std::process::Child, needle: &str, timeout: Duration) -> (Vec<String>, BufReader<std::process::ChildStdout>) {
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let mut reader = BufReader::new(stdout);
    let needle = needle.to_string();
    let handle = std::thread::spawn(move || {
        let mut lines = Vec::new();
        loop {
            let mut line = String::new();
            if reader.read_line(&mut line).unwrap_or(0) == 0 {
                break;
            }
            let found = line.contains(&needle);
            lines.push(line);
            if found {
                break;
            }
        }
        let _ = tx.send(());
        (lines, reader)
    });
    let _ = rx.recv_timeout(timeout);
    let (lines, reader) = handle.join().unwrap();
    (lines, reader)
}

fn rest(mut reader: BufReader<std::process::ChildStdout>) -> String {
    let mut s = String::new();
    let _ = std::io::Read::read_to_string(&mut reader, &mut s);
    s
}

fn wait_exit(child: &mut std::process::Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    None
}

/// The pid a process kind reports in its heartbeat.
fn pid_of(domain: &Domain, kind: ProcessKind) -> u32 {
    let n = node(domain);
    let sub = heartbeat(&n).unwrap().subscriber_builder().create().unwrap();
    let start = Instant::now();
    loop {
        while let Ok(Some(s)) = sub.receive() {
            if s.payload().process == kind.code() {
                return s.payload().pid;
            }
        }
        assert!(start.elapsed() < Duration::from_secs(10), "no heartbeat from {kind:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn launcher_says_which_process_died_and_stops_the_rest() {
    let domain = unique_domain("died");
    let (mut poke, log) = poke_run(&domain, &["--duration", "0", "--no-camera"]);
    let (lines, reader) = read_until(&mut poke, "processes ready", Duration::from_secs(60));
    assert!(lines.iter().any(|l| l.contains("processes ready")), "not ready: {lines:?}\n{}", std::fs::read_to_string(&log).unwrap());
    let pid = pid_of(&domain, ProcessKind::RtControl);
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let status = wait_exit(&mut poke, Duration::from_secs(15)).expect("poke did not exit after rt_control died");
    let stderr = std::fs::read_to_string(&log).unwrap();
    let stdout = rest(reader);
    assert_eq!(status.code(), Some(1), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(
        stderr.contains("rt_control killed by signal 9"),
        "the launcher did not name the dead process:\n{stderr}"
    );
    // The others were stopped, and nothing of the domain is left.
    assert!(stdout.contains("sim_robot"), "{stdout}");
    assert!(leftovers(&domain).is_empty(), "leftovers: {:?}", leftovers(&domain));
}

#[test]
fn launcher_stops_cleanly_on_sigterm() {
    let domain = unique_domain("sigterm");
    let (mut poke, log) = poke_run(&domain, &["--duration", "0", "--no-camera"]);
    let (lines, reader) = read_until(&mut poke, "processes ready", Duration::from_secs(60));
    assert!(lines.iter().any(|l| l.contains("processes ready")), "not ready: {lines:?}\n{}", std::fs::read_to_string(&log).unwrap());
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(poke.id() as i32, libc::SIGTERM) };
    let status = wait_exit(&mut poke, Duration::from_secs(20)).expect("poke did not stop on SIGTERM");
    let stdout = rest(reader);
    assert!(status.success(), "exit {status:?}\n{stdout}\n{}", std::fs::read_to_string(&log).unwrap());
    assert!(stdout.contains("no shared-memory leftovers"), "{stdout}");
    for name in ["sim_robot", "rt_control", "perception", "learner"] {
        assert!(stdout.contains(&format!("poke: {name} exited with status 0")), "{name} did not stop cleanly:\n{stdout}");
    }
    assert!(leftovers(&domain).is_empty(), "leftovers: {:?}", leftovers(&domain));
}

/// The pids of `parent`'s live children (from /proc).
fn children_of(parent: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { continue };
        // "pid (comm) state ppid ...": comm may hold spaces, so split after ')'.
        let fields: Vec<&str> = stat.rsplit_once(')').map_or("", |(_, r)| r).split_whitespace().collect();
        if fields.get(1).and_then(|p| p.parse::<u32>().ok()) == Some(parent) && fields.first() != Some(&"Z") {
            out.push(pid);
        }
    }
    out
}

/// Whether `pid` still runs (not gone, not a zombie).
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| s.rsplit_once(')').is_some_and(|(_, r)| !r.trim_start().starts_with('Z')))
}

/// Regression: a launcher killed outright (or by SIGPIPE when the reader of
/// its output went away) left its processes running as orphans; a lockstep
/// simulator then waited for ever. They now get SIGTERM when it dies.
#[test]
fn a_killed_launcher_takes_its_processes_with_it() {
    let domain = unique_domain("orphans");
    let (mut poke, log) = poke_run(&domain, &["--duration", "0", "--no-camera"]);
    let (lines, _reader) = read_until(&mut poke, "processes ready", Duration::from_secs(60));
    assert!(lines.iter().any(|l| l.contains("processes ready")), "not ready: {lines:?}\n{}", std::fs::read_to_string(&log).unwrap());
    let children = children_of(poke.id());
    assert_eq!(children.len(), 4, "the set's four processes: {children:?}");
    unsafe { libc::kill(poke.id() as i32, libc::SIGKILL) };
    let _ = poke.wait();
    let start = Instant::now();
    while children.iter().any(|&c| alive(c)) {
        assert!(start.elapsed() < Duration::from_secs(20), "still running after the launcher died: {:?}", children.iter().filter(|&&c| alive(c)).collect::<Vec<_>>());
        std::thread::sleep(Duration::from_millis(20));
    }
    // What the killed launcher's own node leaves is not asserted here: with
    // the four processes stopping at once, each of which removes dead nodes
    // as its own node goes, iceoryx2 0.10 left that node half removed in
    // one run of three, and the next start could not remove the rest
    // (`launcher_cleans_up_after_a_crashed_run` covers a killed process).
    let _ = leftovers(&domain).iter().map(|f| std::fs::remove_file(f)).count();
}

#[test]
fn launcher_cleans_up_after_a_crashed_run() {
    let domain = unique_domain("crashed");
    {
        // No node of the test's own in this domain: iceoryx2 removes dead
        // nodes when any node of the domain is created or dropped, which
        // would clean up before the launcher can.
        let mut sim = Proc::start_in(&domain, "sim_robot", &["--lockstep", "--no-camera"]);
        let start = Instant::now();
        while !sim.log_text().contains("sim_robot: ready") {
            assert!(start.elapsed() < Duration::from_secs(30), "sim_robot not ready:\n{}", sim.log_text());
            std::thread::sleep(Duration::from_millis(10));
        }
        sim.signal(libc::SIGKILL);
        sim.wait_exit(Duration::from_secs(5)).unwrap();
    }
    assert!(!leftovers(&domain).is_empty(), "a killed sim_robot left nothing behind: the test cannot see cleanup");
    let (mut poke, log) = poke_run(&domain, &["--duration", "0.5", "--no-camera"]);
    let status = wait_exit(&mut poke, Duration::from_secs(60)).expect("poke run did not finish");
    let stderr = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "{stderr}");
    assert!(stderr.contains("dead node"), "no cleanup reported:\n{stderr}");
    assert!(leftovers(&domain).is_empty(), "leftovers: {:?}", leftovers(&domain));
}

/// `poke run --json` in `domain` for `duration` s of robot time: waits for
/// it to finish, prints its summary line and returns the summary.
fn run_with_summary(domain: &Domain, duration: &str, extra: &[&str]) -> serde_json::Value {
    let json = log_dir(domain).join("run.json");
    let mut args = vec!["--duration", duration, "--json", json.to_str().unwrap()];
    args.extend_from_slice(extra);
    let (mut poke, log) = poke_run(domain, &args);
    let status = wait_exit(&mut poke, Duration::from_secs(300)).expect("poke run did not finish");
    let stderr = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "{stderr}");
    let summary = read_json(&json);
    println!("{summary}");
    summary
}

/// A lockstep run of `robot_s` seconds: it lasted that long, completed a
/// path segment, and the hardware rejected no command.
fn check_lockstep_summary(summary: &serde_json::Value, robot_s: f64) {
    assert_eq!(summary["mode"], "lockstep", "{summary}");
    assert!(json_number(summary, "robot_s") >= robot_s, "{summary}");
    assert!(json_number(summary, "goals_done") >= 1.0, "the pusher did not complete a path segment: {summary}");
    assert_eq!(json_number(summary, "commands_rejected"), 0.0, "{summary}");
}

/// The full set (camera included) in lockstep: the run lasts exactly its
/// robot time, the pusher completes path segments, the hardware rejects no
/// command, and the summary says so.
#[test]
fn a_lockstep_run_of_the_full_set_writes_its_summary() {
    let domain = unique_domain("summary");
    check_lockstep_summary(&run_with_summary(&domain, "4", &["--speed", "0.08"]), 4.0);
}

/// Benchmark: lockstep speed of the full process set (simulated seconds per
/// wall second) over 10 s of robot time; prints the run's JSON summary.
/// Runs with `cargo test --release --workspace -- --ignored --nocapture`.
#[test]
#[ignore = "benchmark: lockstep speed of the full set, 10 s of robot time"]
fn bench_lockstep_speed_of_the_full_set() {
    let domain = unique_domain("bench");
    check_lockstep_summary(&run_with_summary(&domain, "10", &[]), 10.0);
}

#[test]
fn a_second_set_in_a_domain_in_use_is_refused_naming_the_running_set() {
    let domain = unique_domain("inuse");
    let (mut first, log) = poke_run(&domain, &["--duration", "0", "--no-camera"]);
    let (lines, reader) = read_until(&mut first, "processes ready", Duration::from_secs(60));
    assert!(lines.iter().any(|l| l.contains("processes ready")), "not ready: {lines:?}\n{}", std::fs::read_to_string(&log).unwrap());
    let rt_pid = pid_of(&domain, ProcessKind::RtControl);

    let second = Command::new(bin("poke"))
        .args(["run", "--domain", domain.name(), "--duration", "1", "--no-camera"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "the second set was not refused:\n{stderr}");
    assert!(stderr.contains("in use by a running set"), "{stderr}");
    assert!(stderr.contains(&format!("rt_control (pid {rt_pid})")), "the running set's controller is not named:\n{stderr}");
    // Nothing of the second set started: the first runs on, and stops cleanly.
    assert!(!String::from_utf8_lossy(&second.stdout).contains("processes ready"));
    assert_eq!(first.try_wait().unwrap(), None, "the first set stopped");
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    let status = wait_exit(&mut first, Duration::from_secs(20)).expect("the first set did not stop on SIGTERM");
    let stdout = rest(reader);
    assert!(status.success(), "exit {status:?}\n{stdout}\n{}", std::fs::read_to_string(&log).unwrap());
    assert!(leftovers(&domain).is_empty(), "leftovers: {:?}", leftovers(&domain));
}
