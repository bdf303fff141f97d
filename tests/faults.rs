//! Faults injected into a running `poke explore` (real processes, paced
//! lockstep): SIGKILL and SIGSTOP of each process of the set during a poke.
//! What must hold: the client exits non-zero naming the process and what
//! happened to it, the data set holds only complete rows, each once, and a
//! rerun continues it. The time from the fault to the report and to the exit
//! is measured by the ignored benchmark below, never asserted.

mod common;

use common::*;
use learner::PokeDataset;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const PROCESSES: [&str; 4] = ["sim_robot", "rt_control", "perception", "learner"];

/// One calibration for every run of this file (grid 5).
fn calibration() -> &'static PathBuf {
    static CAL: OnceLock<PathBuf> = OnceLock::new();
    CAL.get_or_init(|| {
        let domain = unique_domain("faults_cal");
        let path = log_dir(&domain).join("calibration_pa10.toml");
        let o = Command::new(bin("poke"))
            .args([
                "calibrate",
                "--robot",
                "pa10",
                "--grid",
                "5",
                "--out",
                &path.display().to_string(),
                "--domain",
                domain.name(),
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "calibration failed:\n{}", String::from_utf8_lossy(&o.stderr));
        path
    })
}

fn explore(domain: &poke_contract::Domain, out: &Path, pokes: usize) -> Child {
    Command::new(bin("poke"))
        .args(["explore", "--pokes", &pokes.to_string(), "--robot", "pa10", "--object", "square"])
        .args(["--calibration", &calibration().display().to_string()])
        .args(["--out", &out.display().to_string(), "--domain", domain.name()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The pid of `parent`'s child named `name`.
fn child_pid(parent: u32, name: &str) -> Option<i32> {
    let list = std::fs::read_to_string(format!("/proc/{parent}/task/{parent}/children")).ok()?;
    list.split_whitespace()
        .filter_map(|p| p.parse::<i32>().ok())
        .find(|p| std::fs::read_to_string(format!("/proc/{p}/comm")).is_ok_and(|c| c.trim() == name))
}

fn rows(csv: &Path) -> usize {
    PokeDataset::load(csv).map(|r| r.len()).unwrap_or(0)
}

/// What one fault did.
struct FaultRun {
    status: std::process::ExitStatus,
    stderr: String,
    /// From the signal to the error line on stderr / to the client's exit.
    to_report: Option<Duration>,
    to_exit: Duration,
}

/// Starts a campaign of 40 pokes in `out`, waits until it holds `after`
/// rows and the next poke is under way, sends `sig` to `name`.
fn inject(name: &str, sig: i32, out: &Path, after: usize) -> FaultRun {
    let domain = unique_domain(&format!("faults_{name}_{sig}"));
    let mut client = explore(&domain, out, 40);
    let csv = out.join("pokes_square.csv");
    let start = Instant::now();
    while rows(&csv) < after {
        assert!(client.try_wait().unwrap().is_none(), "poke explore ended before {after} pokes");
        assert!(start.elapsed() < Duration::from_secs(300), "no {after} pokes within 300 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Into the push of the next poke.
    std::thread::sleep(Duration::from_millis(400));
    let pid = child_pid(client.id(), name).unwrap_or_else(|| panic!("no {name} child"));
    // Read the client's stderr from a thread, noting when the error came.
    let mut err = client.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let mut buf = [0u8; 4096];
        while let Ok(n) = err.read(&mut buf) {
            if n == 0 {
                break;
            }
            text.push_str(&String::from_utf8_lossy(&buf[..n]));
            if text.contains("poke: error:") {
                let _ = tx.send(Instant::now());
            }
        }
        text
    });
    let t0 = Instant::now();
    unsafe { libc::kill(pid, sig) };
    let status = loop {
        if let Some(s) = client.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = client.kill();
            break client.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let to_exit = t0.elapsed();
    if sig == libc::SIGSTOP {
        unsafe { libc::kill(pid, libc::SIGCONT) };
    }
    let stderr = reader.join().unwrap();
    let to_report = rx.try_recv().ok().map(|t| t.saturating_duration_since(t0));
    assert!(leftovers(&domain).is_empty(), "{name}: leftovers {:?}", leftovers(&domain));
    FaultRun {
        status,
        stderr,
        to_report,
        to_exit,
    }
}

/// The data set holds complete rows, each poke once, and a rerun continues it.
fn check_data_set_and_rerun(out: &Path) {
    let csv = out.join("pokes_square.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let records = PokeDataset::load(&csv).unwrap();
    assert_eq!(text.lines().count(), records.len() + 1, "a partial row in {}", csv.display());
    let mut starts: Vec<u64> = records.iter().map(|r| r.t_start_ns).collect();
    starts.sort_unstable();
    starts.dedup();
    assert_eq!(starts.len(), records.len(), "a poke recorded twice");
    let n = records.len();
    let domain = unique_domain("faults_rerun");
    let o = explore(&domain, out, n + 1).wait_with_output().unwrap();
    assert!(o.status.success(), "the rerun failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let again = std::fs::read_to_string(&csv).unwrap();
    assert!(again.starts_with(&text), "the rerun changed the rows before it");
    assert_eq!(PokeDataset::load(&csv).unwrap().len(), n + 1);
}

/// Every fault of the file: each process, SIGKILL then SIGSTOP, with what
/// the client's error must say; `each` gets the fresh output directory.
fn each_fault(mut each: impl FnMut(&str, i32, &str, &Path)) {
    for name in PROCESSES {
        for (sig, how) in [(libc::SIGKILL, "killed by signal 9"), (libc::SIGSTOP, "is stopped (SIGSTOP)")] {
            let domain = unique_domain("faults_out");
            let out = log_dir(&domain).join(format!("{name}_{sig}"));
            let _ = std::fs::remove_dir_all(&out);
            each(name, sig, how, &out);
        }
    }
}

#[test]
fn a_killed_or_stopped_process_during_a_poke_is_named_and_the_data_set_survives() {
    each_fault(|name, sig, how, out| {
        let r = inject(name, sig, out, 2);
        assert!(!r.status.success(), "{name} {how}: poke explore exited with {}", r.status);
        let line = r.stderr.lines().find(|l| l.starts_with("poke: error:")).unwrap_or_default();
        assert!(
            line.contains(name) && line.contains(how),
            "{name} {how}: the error does not say so: {line:?}\n{}",
            r.stderr
        );
        check_data_set_and_rerun(out);
    });
}

#[test]
#[ignore = "benchmark: time from a fault to the report and to poke explore's exit"]
fn bench_fault_to_report_and_exit() {
    each_fault(|name, sig, _, out| {
        let what = if sig == libc::SIGKILL { "SIGKILL" } else { "SIGSTOP" };
        let r = inject(name, sig, out, 2);
        println!(
            "{}",
            serde_json::json!({
                "bench": "fault_to_report",
                "process": name,
                "signal": what,
                "exit_code": r.status.code(),
                "to_report_ms": r.to_report.map(|d| d.as_secs_f64() * 1e3),
                "to_exit_ms": r.to_exit.as_secs_f64() * 1e3,
            })
        );
    });
}
