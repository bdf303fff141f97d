//! Starting the process set, watching it, and stopping it cleanly.

use crate::monitor::Monitor;
use crate::supervisor::{leftovers, ProcessSet};
use iceoryx2::node::Node;
use poke_contract::*;
use poke_runtime::process;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Which processes to start and how.
#[derive(Debug, Clone)]
pub struct SetOptions {
    /// The iceoryx2 domain of this instance.
    pub domain: Domain,
    /// Lockstep (simulated time) or realtime.
    pub lockstep: bool,
    /// Robot name (robots/NAME.toml) or path.
    pub robot: String,
    /// Object name (objects/NAME.toml) or path.
    pub object: String,
    /// Data directory override.
    pub data: Option<String>,
    /// Render camera frames.
    pub camera: bool,
    /// Extra arguments for sim_robot.
    pub sim_args: Vec<String>,
    /// Start the perception and learner processes too.
    pub full_set: bool,
    /// rt_control's latency report file (realtime mode).
    pub latency_report: Option<PathBuf>,
    /// Extra arguments for perception (e.g. `--calibration FILE`).
    pub perception_args: Vec<String>,
    /// Extra arguments for the learner (e.g. `--observe FILE.csv`).
    pub learner_args: Vec<String>,
    /// Lockstep: the simulator starts parked at tick 0 and the client paces
    /// it with step permits for the whole run (`poke explore`, `poke task`),
    /// so that the run is the same on a busy machine as on an idle one.
    pub paced: bool,
}

impl SetOptions {
    /// The default set: Hoap-3 and the square object, lockstep, all four processes.
    pub fn new(domain: Domain) -> Self {
        SetOptions {
            domain,
            lockstep: true,
            robot: "hoap3".into(),
            object: "square".into(),
            data: None,
            camera: true,
            sim_args: Vec::new(),
            full_set: true,
            latency_report: None,
            perception_args: Vec::new(),
            learner_args: Vec::new(),
            paced: false,
        }
    }

    /// Whether the simulated arm matches its model (`--no-kinematic-error`
    /// among `sim_args`).
    pub fn accurate_arm(&self) -> bool {
        self.sim_args.iter().any(|a| a == "--no-kinematic-error")
    }
}

/// A running process set.
pub struct RunningSet {
    pub procs: ProcessSet,
    pub node: Node<Ipc>,
    pub monitor: Monitor,
    pub domain: Domain,
    pub kinds: Vec<(ProcessKind, &'static str)>,
    /// The simulator waits for the client's step permits ([`SetOptions::paced`]).
    pub paced: bool,
}

/// How a set ended.
pub struct ShutdownReport {
    /// How each process ended.
    pub exits: Vec<(&'static str, String)>,
    /// Dead nodes whose resources were removed after the stop.
    pub cleaned_nodes: usize,
    /// Files of the domain still present afterwards.
    pub leftovers: Vec<PathBuf>,
}

impl RunningSet {
    /// Cleans up after an earlier crash, starts the processes, and waits until
    /// each one reports Ready (or exits, which is an error naming it).
    pub fn start(opts: &SetOptions, ready_timeout: Duration) -> Result<Self, String> {
        let (cleaned, failed) = cleanup_dead_nodes(&opts.domain);
        if cleaned + failed > 0 {
            eprintln!(
                "poke: domain {}: removed the resources of {cleaned} dead node(s) of an earlier run{}",
                opts.domain,
                if failed > 0 { format!(", {failed} could not be removed") } else { String::new() }
            );
        }
        let node = create_node(&opts.domain, "poke").map_err(|e| e.to_string())?;
        let monitor = Monitor::new(&node)?;
        let mut procs = ProcessSet::default();
        let mut common = vec!["--domain".to_string(), opts.domain.name().to_string()];
        common.push(if opts.lockstep { "--lockstep".into() } else { "--realtime".into() });
        if let Some(d) = &opts.data {
            common.push("--data".into());
            common.push(d.clone());
        }
        let robot = ["--robot".to_string(), opts.robot.clone()];
        let mut kinds = Vec::new();

        let mut sim = common.clone();
        sim.extend(robot.iter().cloned());
        sim.extend(["--object".to_string(), opts.object.clone()]);
        if !opts.camera {
            sim.push("--no-camera".into());
        }
        let paced = opts.paced && opts.lockstep;
        if paced {
            sim.push("--park".into());
        }
        sim.extend(opts.sim_args.iter().cloned());
        let mut rt = common.clone();
        rt.extend(robot.iter().cloned());
        if let Some(p) = &opts.latency_report {
            rt.extend(["--latency-report".to_string(), p.display().to_string()]);
        }
        let spawn = |procs: &mut ProcessSet, name: &'static str, args: &[String]| {
            procs.spawn(name, args).map_err(|e| e.to_string())
        };
        let result = (|| {
            spawn(&mut procs, "sim_robot", &sim)?;
            kinds.push((ProcessKind::Hardware, "sim_robot"));
            spawn(&mut procs, "rt_control", &rt)?;
            kinds.push((ProcessKind::RtControl, "rt_control"));
            if opts.full_set {
                let mut per = common.clone();
                per.extend(robot.iter().cloned());
                per.extend(["--object".to_string(), opts.object.clone()]);
                per.extend(opts.perception_args.iter().cloned());
                spawn(&mut procs, "perception", &per)?;
                kinds.push((ProcessKind::Perception, "perception"));
                let mut learn = common.clone();
                learn.extend(["--object".to_string(), opts.object.clone()]);
                learn.extend(opts.learner_args.iter().cloned());
                spawn(&mut procs, "learner", &learn)?;
                kinds.push((ProcessKind::Learner, "learner"));
            }
            Ok::<(), String>(())
        })();
        let mut set = RunningSet { procs, node, monitor, domain: opts.domain.clone(), kinds, paced };
        if let Err(e) = result {
            set.shutdown();
            return Err(e);
        }
        let start = Instant::now();
        loop {
            if let Err(e) = set.check() {
                set.shutdown();
                return Err(e);
            }
            set.monitor.poll();
            let waiting: Vec<&str> = set
                .kinds
                .iter()
                .filter(|(k, name)| !set.monitor.is_ready(*k, set.procs.pid(name)))
                .map(|(_, n)| *n)
                .collect();
            if waiting.is_empty() {
                return Ok(set);
            }
            if start.elapsed() > ready_timeout {
                let msg = format!(
                    "not ready within {:.0} s: {}",
                    ready_timeout.as_secs_f64(),
                    waiting.join(", ")
                );
                set.shutdown();
                return Err(msg);
            }
            if process::termination_requested() {
                set.shutdown();
                return Err("interrupted while starting".into());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Fails, naming the process, as soon as one of the set has exited.
    pub fn check(&mut self) -> Result<(), String> {
        match self.procs.poll_exits() {
            None => Ok(()),
            Some((name, how)) => {
                let detail = self
                    .kinds
                    .iter()
                    .find(|(_, n)| *n == name)
                    .and_then(|(k, _)| self.monitor.get(*k))
                    .map(|h| h.detail())
                    .filter(|d| !d.is_empty())
                    .map(|d| format!(" (last heartbeat: {d})"))
                    .unwrap_or_default();
                Err(format!("{name} {how}{detail}"))
            }
        }
    }

    /// Runs an executive on the set ([`catch_panic`]): its panic is
    /// returned as an error, with the set still there to be stopped.
    pub fn run_executive<T>(&mut self, what: &str, work: impl FnOnce(&mut RunningSet) -> anyhow::Result<T>) -> anyhow::Result<T> {
        catch_panic(what, || work(self))
    }

    /// Stops all processes, reaps them, removes what dead nodes left, and
    /// lists any files of the domain that are still there.
    pub fn shutdown(&mut self) -> ShutdownReport {
        let exits = self.procs.stop_all(Duration::from_secs(5));
        let (cleaned_nodes, _) = cleanup_dead_nodes(&self.domain);
        ShutdownReport { exits, cleaned_nodes, leftovers: Vec::new() }
    }
}

/// Runs `work` (an executive), catching a panic in it: a panic becomes an
/// error naming `what` and the panic's message, so that the caller still
/// stops the set cleanly and exits non-zero.
pub fn catch_panic<T>(what: &str, work: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            Err(anyhow::anyhow!("{what} panicked: {msg}"))
        }
    }
}

/// Drops the launcher's own node, then lists the domain's leftovers.
pub fn finish(set: RunningSet, mut report: ShutdownReport) -> ShutdownReport {
    let domain = set.domain.clone();
    drop(set);
    report.cleaned_nodes += release_domain(&domain);
    report.leftovers = leftovers(&domain);
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panicking_executive_becomes_an_error_naming_it() {
        let r: anyhow::Result<()> = catch_panic("the task loop", || panic!("planner exploded"));
        let e = r.unwrap_err().to_string();
        assert_eq!(e, "the task loop panicked: planner exploded");
        let r: anyhow::Result<u8> = catch_panic("x", || Ok(3));
        assert_eq!(r.unwrap(), 3);
        let r: anyhow::Result<u8> = catch_panic("x", || Err(anyhow::anyhow!("plain failure")));
        assert_eq!(r.unwrap_err().to_string(), "plain failure");
    }
}
