//! Starting the process set, watching it, and stopping it cleanly.

use crate::monitor::Monitor;
use crate::supervisor::{forward_stderr, leftovers, ProcessSet};
use anyhow::{anyhow, Context as _};
use iceoryx2::node::Node;
use poke_contract::*;
use poke_executive::SetError;
use poke_runtime::process;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The recorder's binary, started next to the set by `--record`.
pub const RECORDER: &str = "poke_recorder";

/// A recording of the set's topics to an MCAP file by [`RECORDER`]
/// (`--record FILE.mcap --record-camera-hz HZ`).
#[derive(Debug, Clone)]
pub struct Recording {
    /// The MCAP file.
    pub out: PathBuf,
    /// Camera frames per second of robot time kept (0: none).
    pub camera_hz: f64,
}

impl Recording {
    /// The recording of `--record FILE`, if given.
    pub fn from_flags(out: Option<PathBuf>, camera_hz: f64) -> Option<Recording> {
        out.map(|out| Recording { out, camera_hz })
    }

    /// The same recording in `STEM_<suffix>.mcap` beside `FILE` (a set
    /// started on the way, e.g. the calibration before an exploration).
    pub fn with_suffix(&self, suffix: &str) -> Recording {
        let stem = self.out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let ext = self.out.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_else(|| "mcap".into());
        Recording { out: self.out.with_file_name(format!("{stem}_{suffix}.{ext}")), camera_hz: self.camera_hz }
    }
}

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
    /// Extra arguments for rt_control (e.g. `--clock free`).
    pub rt_args: Vec<String>,
    /// Extra arguments for perception (e.g. `--calibration FILE`).
    pub perception_args: Vec<String>,
    /// Extra arguments for the learner (e.g. `--observe FILE.csv`).
    pub learner_args: Vec<String>,
    /// Lockstep: the simulator starts parked at tick 0 and the client paces
    /// it with step permits for the whole run (`poke explore`, `poke task`),
    /// so that the run is the same on a busy machine as on an idle one.
    pub paced: bool,
    /// Record the topics once the set is ready ([`RECORDER`]).
    pub record: Option<Recording>,
    /// A hardware command started in sim_robot's place (`poke run
    /// --hardware CMD`): split at whitespace, `{domain}` replaced by the
    /// domain's name. The set then runs in realtime.
    pub hardware: Option<String>,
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
            rt_args: Vec::new(),
            perception_args: Vec::new(),
            learner_args: Vec::new(),
            paced: false,
            record: None,
            hardware: None,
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
    /// The set runs in realtime (hardware, or sim_robot in realtime): no
    /// step permits, no simulator services.
    pub realtime: bool,
    /// The set was already running (`--attach DOMAIN`): not started, not
    /// stopped here; its liveness comes from its heartbeats.
    pub attached: bool,
}

/// How long `--attach DOMAIN` waits for the set's heartbeats.
pub const ATTACH_TIMEOUT: Duration = Duration::from_secs(3);

/// The name under which a hardware command (`--hardware CMD`) is supervised.
pub const HARDWARE: &str = "hardware";

/// Wall time without a heartbeat after which a process of an attached set
/// counts as gone, s (heartbeats come every 0.1 s).
pub const ATTACHED_SILENCE_S: f64 = 5.0;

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
    pub fn start(opts: &SetOptions, ready_timeout: Duration) -> anyhow::Result<Self> {
        let (cleaned, failed) = cleanup_dead_nodes(&opts.domain);
        if cleaned + failed > 0 {
            eprintln!(
                "poke: domain {}: removed the resources of {cleaned} dead node(s) of an earlier run{}",
                opts.domain,
                if failed > 0 { format!(", {failed} could not be removed") } else { String::new() }
            );
        }
        // Refused before anything starts: a second set would fail later,
        // in three children at once, on the first set's services.
        let running = poke_contract::services::running_set_nodes(&opts.domain);
        if !running.is_empty() {
            let who: Vec<String> = running.iter().map(|(name, pid)| format!("{name} (pid {pid})")).collect();
            anyhow::bail!(
                "domain {} is in use by a running set: {}; stop it, attach to it (--attach {}), or choose another --domain",
                opts.domain,
                who.join(", "),
                opts.domain
            );
        }
        let node = create_node(&opts.domain, "poke")?;
        let monitor = Monitor::new(&node)?;
        let mut procs = ProcessSet::default();
        let mut common = vec!["--domain".to_string(), opts.domain.name().to_string()];
        // A hardware command runs the set in realtime.
        let lockstep = opts.lockstep && opts.hardware.is_none();
        common.push(if lockstep { "--lockstep".into() } else { "--realtime".into() });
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
        let paced = opts.paced && lockstep;
        if paced {
            sim.push("--park".into());
        }
        sim.extend(opts.sim_args.iter().cloned());
        let mut rt = common.clone();
        rt.extend(robot.iter().cloned());
        if let Some(p) = &opts.latency_report {
            rt.extend(["--latency-report".to_string(), p.display().to_string()]);
        }
        rt.extend(opts.rt_args.iter().cloned());
        let spawn = |procs: &mut ProcessSet, name: &'static str, args: &[String]| procs.spawn(name, args).map(drop);
        let result = (|| {
            match &opts.hardware {
                Some(cmd) => {
                    let cmd = cmd.replace("{domain}", opts.domain.name());
                    let mut words = cmd.split_whitespace().map(str::to_string);
                    let program = words.next().unwrap_or_default();
                    procs.spawn_command(HARDWARE, &program, &words.collect::<Vec<_>>())?;
                    kinds.push((ProcessKind::Hardware, HARDWARE));
                }
                None => {
                    spawn(&mut procs, "sim_robot", &sim)?;
                    kinds.push((ProcessKind::Hardware, "sim_robot"));
                }
            }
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
            Ok::<(), crate::supervisor::SpawnError>(())
        })();
        let mut set = RunningSet { procs, node, monitor, domain: opts.domain.clone(), kinds, paced, realtime: !lockstep, attached: false };
        if let Err(e) = result {
            set.shutdown();
            return Err(e.into());
        }
        let start = Instant::now();
        loop {
            if let Err(e) = set.check() {
                set.shutdown();
                return Err(e.into());
            }
            set.monitor.poll();
            let waiting: Vec<&str> = set
                .kinds
                .iter()
                // A hardware command may publish its heartbeat from another
                // process than the one started (a wrapper): any pid.
                .filter(|(k, name)| !set.monitor.is_ready(*k, if *name == HARDWARE { None } else { set.procs.pid(name) }))
                .map(|(_, n)| *n)
                .collect();
            if waiting.is_empty() {
                if let Some(r) = &opts.record {
                    if let Err(e) = set.start_recorder(r, ready_timeout) {
                        set.shutdown();
                        return Err(e);
                    }
                }
                return Ok(set);
            }
            if start.elapsed() > ready_timeout {
                let msg = format!(
                    "not ready within {:.0} s: {}",
                    ready_timeout.as_secs_f64(),
                    waiting.join(", ")
                );
                set.shutdown();
                return Err(anyhow!(msg));
            }
            if process::termination_requested() {
                set.shutdown();
                return Err(anyhow!("interrupted while starting"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Starts the recorder on the ready set and waits until it records
    /// (its [`poke_tools::recorder::READY_LINE`] on stderr).
    fn start_recorder(&mut self, r: &Recording, timeout: Duration) -> anyhow::Result<()> {
        if let Some(dir) = r.out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let args = poke_tools::RecordArgs {
            out: r.out.clone(),
            camera_hz: r.camera_hz,
            ground_truth: false,
            domain: self.domain.clone(),
        };
        let stderr = self.procs.spawn_piped(RECORDER, &args.to_argv())?;
        let ready = forward_stderr(RECORDER, stderr, poke_tools::recorder::READY_LINE);
        let start = Instant::now();
        loop {
            self.check()?;
            if ready.recv_timeout(Duration::from_millis(20)).is_ok() {
                return Ok(());
            }
            if start.elapsed() > timeout {
                anyhow::bail!("{RECORDER} not recording within {:.0} s ({})", timeout.as_secs_f64(), r.out.display());
            }
            if process::termination_requested() {
                anyhow::bail!("interrupted while starting");
            }
        }
    }

    /// Attaches to the set already running in `domain` (`--attach DOMAIN`):
    /// waits up to `timeout` for a Ready heartbeat of each of `need`, and
    /// refuses, saying what is missing, if one does not come, or if the
    /// hardware is a simulator in lockstep (attached executives run in
    /// realtime).
    pub fn attach(domain: &Domain, need: &[(ProcessKind, &'static str)], timeout: Duration) -> anyhow::Result<Self> {
        let node = create_node(domain, "poke")?;
        let mut monitor = Monitor::new(&node)?;
        let start = Instant::now();
        loop {
            monitor.poll();
            let missing: Vec<String> = need
                .iter()
                .filter(|(k, _)| !monitor.is_ready(*k, None))
                .map(|(k, name)| match monitor.get(*k) {
                    None => format!("{name} (no heartbeat)"),
                    Some(h) => format!(
                        "{name} (state {:?}: {})",
                        ProcessState::from_code(h.state).map_or("?".to_string(), |s| format!("{s:?}")),
                        h.detail()
                    ),
                })
                .collect();
            if missing.is_empty() {
                break;
            }
            if start.elapsed() > timeout {
                let none = need.iter().all(|(k, _)| monitor.get(*k).is_none());
                if none {
                    anyhow::bail!(
                        "--attach {domain}: no running set there (no heartbeat within {:.0} s); start one with `poke run --hardware CMD --domain {domain} --idle`",
                        timeout.as_secs_f64()
                    );
                }
                anyhow::bail!("--attach {domain}: not ready within {:.0} s: {}", timeout.as_secs_f64(), missing.join(", "));
            }
            if process::termination_requested() {
                anyhow::bail!("interrupted while attaching");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if let Some(h) = monitor.get(ProcessKind::Hardware) {
            if h.detail().contains("lockstep") {
                anyhow::bail!(
                    "--attach {domain}: the hardware is a simulator in lockstep ({}); attached executives run in realtime: start the set with `poke run --realtime` or `--hardware CMD`",
                    h.detail()
                );
            }
        }
        Ok(RunningSet {
            procs: ProcessSet::default(),
            node,
            monitor,
            domain: domain.clone(),
            kinds: need.to_vec(),
            paced: false,
            realtime: true,
            attached: true,
        })
    }

    /// Starts the set of `opts`, or attaches to the one running in
    /// `attach` (needing the processes `need` there).
    pub fn start_or_attach(
        opts: &SetOptions,
        attach: Option<&Domain>,
        need: &[(ProcessKind, &'static str)],
        ready_timeout: Duration,
    ) -> anyhow::Result<Self> {
        match attach {
            Some(d) => Self::attach(d, need, ATTACH_TIMEOUT),
            None => Self::start(opts, ready_timeout),
        }
    }

    /// Fails, naming the process, as soon as one of the set has exited or
    /// has sent no heartbeat for [`crate::monitor::HEARTBEAT_TIMEOUT`]
    /// (attached: as soon as one has not sent a heartbeat for
    /// [`ATTACHED_SILENCE_S`]; its processes are not this client's children).
    pub fn check(&mut self) -> Result<(), SetError> {
        if self.attached {
            self.monitor.poll();
            for (k, name) in &self.kinds {
                let silent = self.monitor.since(*k).map_or(f64::INFINITY, |d| d.as_secs_f64());
                if silent > ATTACHED_SILENCE_S {
                    return Err(SetError::Exited(format!(
                        "{name} of the set in domain {}: no heartbeat for {silent:.1} s",
                        self.domain
                    )));
                }
            }
        }
        match self.procs.poll_exits() {
            None => crate::monitor::check_heartbeats(&mut self.monitor, &self.procs, &self.kinds),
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
                Err(SetError::Exited(format!("{name} {how}{detail}")))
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
        // The recorder first: it closes its file while the set still runs,
        // and its node is gone before the leftovers are listed.
        self.procs.stop(RECORDER, Duration::from_secs(10));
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
