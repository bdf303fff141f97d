//! The hardware conformance suite: checks, written once, that any process
//! claiming to be the robot (sim_robot in realtime, a bridge to a real robot
//! in any language) behaves as CONTRACT.md says. Correctness only: rates
//! and times are checked within generous bands, never as latency limits.
//!
//! The hardware is started as `PROGRAM ARGS... --domain NAME --robot ROBOT`
//! (CONTRACT.md, "Writing a bridge to the real robot") in a fresh iceoryx2
//! domain per check. [`HardwareCommand::from_env`] reads the command line
//! from `POKE_HARDWARE_CMD` (whitespace-separated; default: sim_robot in
//! realtime without its camera) and the robot from `POKE_HARDWARE_ROBOT`
//! (default `pa10`). [`conformance_tests!`](crate::conformance_tests)
//! defines one `#[test]` per check for a command.
//!
//! The checks take a lock so that two hardware processes of this test
//! binary never run at once: each runs a 1 kHz loop, and on a small machine
//! two of them (and the checks' own command loops) would starve each other.

use super::*;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::port_factory::PortFactory as _;
use poke_contract::timing::{COMMAND_MAX_AGE_TICKS, COMMAND_WATCHDOG_TICKS};
use poke_description::RobotDescription;
use poke_runtime::time::monotonic_ns;

/// How a hardware process is started: its program and arguments (the suite
/// adds `--domain` and `--robot`), and the robot it is told to be.
#[derive(Debug, Clone)]
pub struct HardwareCommand {
    /// A short name for logs and messages.
    pub name: String,
    /// Program and arguments.
    pub argv: Vec<String>,
    /// `robots/NAME.toml` or a path.
    pub robot: String,
}

impl HardwareCommand {
    /// `POKE_HARDWARE_CMD` (default: `sim_robot --realtime --no-camera`) and
    /// `POKE_HARDWARE_ROBOT` (default `pa10`).
    pub fn from_env() -> Self {
        let robot = std::env::var("POKE_HARDWARE_ROBOT").unwrap_or_else(|_| "pa10".into());
        match std::env::var("POKE_HARDWARE_CMD") {
            Ok(cmd) if !cmd.trim().is_empty() => {
                let argv: Vec<String> = cmd.split_whitespace().map(str::to_string).collect();
                let name = Path::new(&argv[0]).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                HardwareCommand { name, argv, robot }
            }
            _ => HardwareCommand {
                name: "sim_robot".into(),
                argv: vec![bin("sim_robot").to_string_lossy().into_owned(), "--realtime".into(), "--no-camera".into()],
                robot,
            },
        }
    }

    /// A binary of this workspace (next to `poke`) with `args`, robot `pa10`.
    pub fn binary(name: &str, args: &[&str]) -> Self {
        let mut argv = vec![bin(name).to_string_lossy().into_owned()];
        argv.extend(args.iter().map(|a| a.to_string()));
        HardwareCommand { name: name.into(), argv, robot: "pa10".into() }
    }

    /// The robot description the hardware is told to be.
    pub fn description(&self) -> RobotDescription {
        let path = poke_runtime::process::data_file(&data_dir(), "robots", &self.robot);
        RobotDescription::load(&path).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Starts the hardware in `domain`; its output goes to a log file.
    pub fn start(&self, domain: &Domain, log_name: &str) -> Proc {
        let log = log_dir(domain).join(format!("{log_name}.log"));
        let out = std::fs::File::create(&log).unwrap();
        let child = Command::new(&self.argv[0])
            .args(&self.argv[1..])
            .args(["--domain", domain.name(), "--robot", &self.robot])
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start the hardware {:?}: {e}", self.argv));
        Proc { name: self.name.clone(), child, log }
    }
}

static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The lock the checks (and other realtime tests of the binary) hold.
pub fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// A state as the suite received it.
#[derive(Debug, Clone, Copy)]
pub struct Received {
    /// The sample.
    pub state: JointState,
    /// `CLOCK_MONOTONIC` when the suite took it, ns.
    pub at_ns: u64,
}

/// A running hardware process in its own domain, with the suite's ports.
/// Field order is drop order: ports, then the process, then the domain.
pub struct Rig {
    pub states: Subscriber<Ipc, JointState, ()>,
    pub commands: Publisher<Ipc, JointCommand, ()>,
    pub heartbeats: Subscriber<Ipc, Heartbeat, ()>,
    pub node: iceoryx2::node::Node<Ipc>,
    pub hw: Proc,
    pub spec: HardwareCommand,
    pub desc: RobotDescription,
    pub domain: TestDomain,
    pub latest_heartbeat: Option<Heartbeat>,
}

impl Rig {
    /// Starts the hardware in a fresh domain and waits (20 s at most) for
    /// its `ready` heartbeat and its first joint state.
    pub fn start(spec: &HardwareCommand, check: &str) -> Rig {
        let domain = unique_domain(check);
        let desc = spec.description();
        let mut hw = spec.start(&domain, &spec.name);
        let node = node(&domain);
        wait_ready(&node, &[ProcessKind::Hardware], &mut [&mut hw], Duration::from_secs(20));
        let states = joint_state(&node).unwrap().subscriber_builder().create().unwrap();
        let commands = joint_command(&node).unwrap().publisher_builder().create().unwrap();
        let heartbeats = heartbeat(&node).unwrap().subscriber_builder().create().unwrap();
        let mut rig = Rig { states, commands, heartbeats, node, hw, spec: spec.clone(), desc, domain, latest_heartbeat: None };
        rig.collect(Duration::from_secs(5), |got| !got.is_empty());
        rig
    }

    /// Number of joints of the robot.
    pub fn n(&self) -> usize {
        self.desc.joints.len()
    }

    /// Receives states until `done` says so or `timeout` passes (then it
    /// panics, naming the hardware). Polls every millisecond.
    pub fn collect(&mut self, timeout: Duration, mut done: impl FnMut(&[Received]) -> bool) -> Vec<Received> {
        let start = Instant::now();
        let mut got = Vec::new();
        loop {
            self.receive_into(&mut got);
            if done(&got) {
                return got;
            }
            self.assert_alive();
            assert!(start.elapsed() < timeout, "{}: no such joint states within {timeout:?} ({} received)", self.spec.name, got.len());
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Receives states for `duration`.
    pub fn collect_for(&mut self, duration: Duration) -> Vec<Received> {
        let start = Instant::now();
        self.collect(duration + Duration::from_secs(1), |_| start.elapsed() >= duration)
    }

    fn receive_into(&mut self, got: &mut Vec<Received>) {
        while let Ok(Some(s)) = self.states.receive() {
            got.push(Received { state: *s.payload(), at_ns: monotonic_ns() });
        }
        while let Ok(Some(h)) = self.heartbeats.receive() {
            if h.process == ProcessKind::Hardware.code() {
                self.latest_heartbeat = Some(*h.payload());
            }
        }
    }

    /// Panics with the log if the hardware exited.
    pub fn assert_alive(&mut self) {
        if let Ok(Some(status)) = self.hw.child.try_wait() {
            panic!("{} exited ({status}); log:\n{}", self.spec.name, self.hw.log_text());
        }
    }

    /// Every millisecond for `duration`: receives the states and sends
    /// `command(newest state)` if it gives one. Returns the states and the
    /// commands sent.
    pub fn drive(
        &mut self,
        duration: Duration,
        mut command: impl FnMut(&JointState) -> Option<JointCommand>,
    ) -> (Vec<Received>, Vec<JointCommand>) {
        let start = Instant::now();
        let mut got = Vec::new();
        let mut sent = Vec::new();
        let mut seq = 0;
        while start.elapsed() < duration {
            self.receive_into(&mut got);
            if let Some(last) = got.last() {
                if let Some(mut c) = command(&last.state) {
                    c.stamp = Stamp { t_ns: monotonic_ns(), seq };
                    seq += 1;
                    self.commands.send_copy(c).unwrap();
                    sent.push(c);
                }
            }
            self.assert_alive();
            std::thread::sleep(Duration::from_millis(1));
        }
        self.receive_into(&mut got);
        (got, sent)
    }

    /// A velocity command answering `state` (rad/s per joint).
    pub fn velocity(&self, state: &JointState, v: &[f64]) -> JointCommand {
        let mut c = JointCommand { tick: state.tick, n_joints: self.n() as u32, mode: CommandMode::Velocity.code(), ..JointCommand::default() };
        c.value[..v.len()].copy_from_slice(v);
        c
    }
}

fn type_name_of<T: ZeroCopySend>() -> &'static str {
    // SAFETY: reading a type's name has no precondition.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// The services of the hardware exist with the contract's type names and
/// payload sizes, and the hardware is attached to them.
pub fn services_exist_with_the_contracts_types(spec: &HardwareCommand) {
    let _one = exclusive();
    let rig = Rig::start(spec, "services");
    let prefix = format!("poke.v{}.", poke_contract::CONTRACT_VERSION);
    let topics = [
        (JOINT_STATE, *joint_state(&rig.node).unwrap().static_config(), type_name_of::<JointState>(), size_of::<JointState>()),
        (JOINT_COMMAND, *joint_command(&rig.node).unwrap().static_config(), type_name_of::<JointCommand>(), size_of::<JointCommand>()),
        (HEARTBEAT, *heartbeat(&rig.node).unwrap().static_config(), type_name_of::<Heartbeat>(), size_of::<Heartbeat>()),
    ];
    for (service, cfg, name, size) in topics {
        let d = cfg.message_type_details().payload;
        assert!(name.starts_with(&prefix), "the contract's name of {service}'s type is {name}");
        assert_eq!(
            (d.type_name().to_string(), d.size()),
            (name.to_string(), size),
            "{}: service {service}: payload type name and size must be the contract's",
            spec.name
        );
    }
    let state = joint_state(&rig.node).unwrap();
    assert_eq!(state.dynamic_config().number_of_publishers(), 1, "{}: no publisher of {JOINT_STATE}", spec.name);
    let command = joint_command(&rig.node).unwrap();
    assert!(command.dynamic_config().number_of_subscribers() >= 1, "{}: does not subscribe to {JOINT_COMMAND}", spec.name);
    let beat = heartbeat(&rig.node).unwrap();
    assert!(beat.dynamic_config().number_of_publishers() >= 1, "{}: no publisher of {HEARTBEAT}", spec.name);
    let ready = joint_state_ready(&rig.node).unwrap();
    assert!(ready.dynamic_config().number_of_notifiers() >= 1, "{}: does not notify {JOINT_STATE_READY}", spec.name);
}

/// Joint states arrive at about 1 kHz with the robot's joint count, stamps
/// on `CLOCK_MONOTONIC` that increase, `seq` +1 per sample.
pub fn joint_states_at_1_khz_with_monotonic_stamps(spec: &HardwareCommand) {
    let _one = exclusive();
    let mut rig = Rig::start(spec, "rate");
    let window = Duration::from_secs(2);
    let got = rig.collect_for(window);
    let rate = got.len() as f64 / window.as_secs_f64();
    assert!((500.0..=1500.0).contains(&rate), "{}: {rate:.0} joint states/s: the contract's rate is 1000/s", spec.name);
    for w in got.windows(2) {
        let (a, b) = (&w[0].state, &w[1].state);
        assert!(b.stamp.t_ns > a.stamp.t_ns, "{}: stamp went from {} to {} ns (ticks {} -> {})", spec.name, a.stamp.t_ns, b.stamp.t_ns, a.tick, b.tick);
        assert!(b.stamp.seq > a.stamp.seq, "{}: seq went from {} to {}", spec.name, a.stamp.seq, b.stamp.seq);
    }
    for r in &got {
        let s = &r.state;
        assert_eq!(s.n_joints as usize, rig.n(), "{}: n_joints", spec.name);
        // Realtime stamps are CLOCK_MONOTONIC of the reading: before the
        // suite received the sample, and not long before.
        assert!(s.stamp.t_ns <= r.at_ns, "{}: tick {} stamped {} ns, after it was received ({} ns)", spec.name, s.tick, s.stamp.t_ns, r.at_ns);
        assert!(r.at_ns - s.stamp.t_ns < 1_000_000_000, "{}: tick {} stamped {} ms before it arrived: not CLOCK_MONOTONIC", spec.name, s.tick, (r.at_ns - s.stamp.t_ns) / 1_000_000);
    }
    let seq_gaps = got.windows(2).filter(|w| w[1].state.stamp.seq != w[0].state.stamp.seq + 1).count();
    assert!(seq_gaps <= got.len() / 100, "{}: {seq_gaps} gaps in seq over {} samples", spec.name, got.len());
}

/// `tick` goes up by exactly 1 per published state and about once per
/// millisecond of wall time.
pub fn ticks_advance_once_per_ms(spec: &HardwareCommand) {
    let _one = exclusive();
    let mut rig = Rig::start(spec, "ticks");
    let got = rig.collect_for(Duration::from_secs(2));
    for w in got.windows(2) {
        let (a, b) = (&w[0].state, &w[1].state);
        assert!(b.tick > a.tick, "{}: tick went from {} to {} (never backwards, never repeated)", spec.name, a.tick, b.tick);
        assert_eq!(b.tick - a.tick, b.stamp.seq - a.stamp.seq, "{}: tick {} -> {} while seq {} -> {}: one tick per state", spec.name, a.tick, b.tick, a.stamp.seq, b.stamp.seq);
    }
    let (first, last) = (got.first().unwrap(), got.last().unwrap());
    let ticks = (last.state.tick - first.state.tick) as f64;
    let wall_ms = (last.at_ns - first.at_ns) as f64 / 1e6;
    let stamp_ms = (last.state.stamp.t_ns - first.state.stamp.t_ns) as f64 / 1e6;
    for (what, ms) in [("wall time", wall_ms), ("stamps", stamp_ms)] {
        let ratio = ticks / ms;
        assert!((0.7..=1.3).contains(&ratio), "{}: {ticks} ticks in {ms:.0} ms of {what}: {ratio:.2} per ms, must be about 1", spec.name);
    }
}

/// A commanded velocity moves each joint the right way (the others stay),
/// and no joint leaves its limits.
pub fn commanded_velocity_moves_each_joint_the_right_way(spec: &HardwareCommand) {
    let _one = exclusive();
    let mut rig = Rig::start(spec, "velocity");
    let n = rig.n();
    let duration = Duration::from_millis(400);
    for i in 0..n {
        let j = rig.desc.joints[i].clone();
        let q0 = rig.collect(Duration::from_secs(2), |g| !g.is_empty()).last().unwrap().state.position[i];
        // Toward the farther limit, at a third of the joint's speed limit.
        let sign = if j.max - q0 > q0 - j.min { 1.0 } else { -1.0 };
        let speed = j.max_velocity / 3.0;
        let mut v = [0.0; MAX_JOINTS];
        v[i] = sign * speed;
        let (got, _) = {
            let v = v;
            let n_joints = n;
            rig.drive(duration, move |s| {
                let mut c = JointCommand { tick: s.tick, n_joints: n_joints as u32, ..JointCommand::default() };
                c.value = v;
                Some(c)
            })
        };
        // Stop it.
        rig.drive(Duration::from_millis(100), |s| Some(JointCommand { tick: s.tick, n_joints: n as u32, ..JointCommand::default() }));
        let (start, end) = (&got.first().unwrap().state, &got.last().unwrap().state);
        let moved = end.position[i] - start.position[i];
        let expected = sign * speed * (end.tick - start.tick) as f64 * 1e-3;
        assert!(
            // At least 10 %: on a loaded machine the suite's own commands
            // arrive late and some are rejected as stale (the joint holds).
            moved * sign > (0.1 * expected.abs()).max(2e-3) && moved * sign < 1.5 * expected.abs(),
            "{}: joint {i} ({}) moved {moved:.4} rad in {} ticks at {:.3} rad/s: expected about {expected:.4} rad",
            spec.name,
            j.name,
            end.tick - start.tick,
            v[i]
        );
        for k in (0..n).filter(|&k| k != i) {
            let other = end.position[k] - start.position[k];
            assert!(other.abs() < 0.05 * expected.abs() + 1e-3, "{}: joint {k} moved {other:.4} rad while only joint {i} was commanded", spec.name);
        }
        for r in &got {
            for (k, jk) in rig.desc.joints.iter().enumerate() {
                let q = r.state.position[k];
                assert!(q >= jk.min - 1e-9 && q <= jk.max + 1e-9, "{}: tick {}: joint {k} at {q} rad, outside [{}, {}]", spec.name, r.state.tick, jk.min, jk.max);
            }
        }
    }
    // Above the speed limit: clamped (and flagged), never faster.
    let vmax: Vec<f64> = rig.desc.joints.iter().map(|j| j.max_velocity).collect();
    let (got, _) = rig.drive(Duration::from_millis(300), |s| {
        let mut c = JointCommand { tick: s.tick, n_joints: n as u32, ..JointCommand::default() };
        c.value[0] = 3.0 * vmax[0];
        Some(c)
    });
    assert!(got.iter().any(|r| r.state.flags & joint_flags::COMMAND_REJECTED != 0), "{}: a clamped command must set COMMAND_REJECTED", spec.name);
    let (a, b) = (&got.first().unwrap().state, &got.last().unwrap().state);
    let speed = (b.position[0] - a.position[0]).abs() / ((b.tick - a.tick) as f64 * 1e-3);
    assert!(speed <= 1.05 * vmax[0], "{}: joint 0 moved at {speed:.3} rad/s, above its limit {:.3}", spec.name, vmax[0]);
}

/// When commands stop, the hardware holds and sets `COMMAND_TIMEOUT` within
/// `COMMAND_WATCHDOG_TICKS` of the last command it could apply: the state
/// showing it has a tick of at most k + `COMMAND_MAX_AGE_TICKS` +
/// `COMMAND_WATCHDOG_TICKS` + 2 (+ 2 ticks of slack), k the tick the last
/// command answered (it may be applied until it is too old; the watchdog
/// expires the tick after; the next state shows it).
pub fn watchdog_holds_when_commands_stop(spec: &HardwareCommand) {
    let _one = exclusive();
    let mut rig = Rig::start(spec, "watchdog");
    let speed = rig.desc.joints[0].max_velocity / 3.0;
    let n = rig.n() as u32;
    let mk = move |s: &JointState| {
        let mut c = JointCommand { tick: s.tick, n_joints: n, ..JointCommand::default() };
        c.value[0] = speed;
        Some(c)
    };
    let (moving, sent) = rig.drive(Duration::from_millis(300), mk);
    let last = moving.last().unwrap().state;
    assert_eq!(last.flags & joint_flags::COMMAND_TIMEOUT, 0, "{}: COMMAND_TIMEOUT while commands arrive (flags {:#x})", spec.name, last.flags);
    let last_sent = sent.last().unwrap().tick;
    let after = rig.collect_for(Duration::from_millis(300));
    let slack = 2;
    let limit = last_sent + COMMAND_MAX_AGE_TICKS + COMMAND_WATCHDOG_TICKS + 2 + slack;
    let first_timeout = after
        .iter()
        .find(|r| r.state.flags & joint_flags::COMMAND_TIMEOUT != 0)
        .unwrap_or_else(|| panic!("{}: no COMMAND_TIMEOUT within 300 ms after the last command", spec.name));
    assert!(
        first_timeout.state.tick <= limit,
        "{}: COMMAND_TIMEOUT first at tick {}, the last command answered tick {last_sent}: must be by tick {limit} ({COMMAND_MAX_AGE_TICKS} + {COMMAND_WATCHDOG_TICKS} + 2 + {slack} slack)",
        spec.name,
        first_timeout.state.tick
    );
    // Holding: from then on the flag stays and the joint comes to rest.
    let held: Vec<&Received> = after.iter().filter(|r| r.state.tick >= first_timeout.state.tick).collect();
    assert!(held.iter().all(|r| r.state.flags & joint_flags::COMMAND_TIMEOUT != 0), "{}: COMMAND_TIMEOUT must stay until a valid command", spec.name);
    let tail = &held[held.len() * 2 / 3..];
    let drift = (tail.last().unwrap().state.position[0] - tail[0].state.position[0]).abs();
    let window_s = (tail.last().unwrap().state.tick - tail[0].state.tick) as f64 * 1e-3;
    assert!(drift < 0.05 * speed * window_s + 1e-3, "{}: joint 0 moved {drift:.4} rad in the last {window_s:.3} s of the hold", spec.name);
    // The heartbeat's "command timeouts" counter (index 5).
    rig.collect_for(Duration::from_millis(300));
    if let Some(h) = rig.latest_heartbeat.filter(|h| h.n_counters >= 6) {
        assert!(h.counters[5] >= 1, "{}: heartbeat counters {:?}: command timeouts (index 5) must count the hold", spec.name, &h.counters[..h.n_counters as usize]);
    }
}

/// Bad commands are rejected with a named reason: each one is counted in
/// `rejected_commands`, sets `COMMAND_REJECTED`, and the hardware's log
/// names the reason (a word of it: `finite`, `n_joints`, `limit`, `stale`,
/// `future`, `mode`).
pub fn bad_commands_are_rejected_named_and_counted(spec: &HardwareCommand) {
    let _one = exclusive();
    let mut rig = Rig::start(spec, "badcmd");
    let n = rig.n();
    let j0 = rig.desc.joints[0].clone();
    type Spoil = fn(&mut JointCommand, f64);
    let cases: [(&str, &str, Spoil); 6] = [
        ("NaN velocity", "finite", |c, _| c.value[1] = f64::NAN),
        ("wrong joint count", "n_joints", |c, _| c.n_joints -= 1),
        ("position over the limit", "limit", |c, max| {
            c.mode = CommandMode::Position.code();
            c.value[0] = max + 0.1;
        }),
        ("stale tick", "stale", |c, _| c.tick = c.tick.saturating_sub(50)),
        ("future tick", "future", |c, _| c.tick += 50),
        ("unknown mode", "mode", |c, _| c.mode = 7),
    ];
    for (what, word, spoil) in cases {
        // On a loaded machine the bad command may arrive too late and be
        // rejected as stale instead: up to 5 tries for the named reason.
        let mut named = false;
        for _ in 0..5 {
            // Valid zero-velocity commands, then a quiet moment: a known count.
            rig.drive(Duration::from_millis(100), |s| Some(JointCommand { tick: s.tick, n_joints: n as u32, ..JointCommand::default() }));
            let before = rig.collect_for(Duration::from_millis(30)).last().map(|r| r.state.rejected_commands);
            let before = before.unwrap_or_else(|| panic!("{}: no joint state for 30 ms", spec.name));
            // Only what the hardware logs after this bad command counts (a
            // ready line saying "realtime mode" must not name a reason).
            let logged_before = rig.hw.log_text().len();
            let mut once = true;
            let (got, _) = rig.drive(Duration::from_millis(150), |s| {
                if !std::mem::take(&mut once) {
                    return None;
                }
                let mut c = JointCommand { tick: s.tick, n_joints: n as u32, ..JointCommand::default() };
                spoil(&mut c, j0.max);
                Some(c)
            });
            let counted = got.iter().find(|r| r.state.rejected_commands == before + 1);
            let counted = counted.unwrap_or_else(|| {
                panic!("{}: {what}: rejected_commands stayed {before} (last {:?})", spec.name, got.last().map(|r| r.state.rejected_commands))
            });
            assert_ne!(counted.state.flags & joint_flags::COMMAND_REJECTED, 0, "{}: {what}: COMMAND_REJECTED not set (flags {:#x})", spec.name, counted.state.flags);
            assert!(got.iter().all(|r| r.state.rejected_commands <= before + 1), "{}: {what}: one bad command counted more than once", spec.name);
            // The log is written off the real-time path: give it a moment.
            std::thread::sleep(Duration::from_millis(50));
            if rig.hw.log_text().get(logged_before..).unwrap_or("").to_lowercase().contains(word) {
                named = true;
                break;
            }
        }
        assert!(named, "{}: {what}: the log names no reason with {word:?}; log:\n{}", spec.name, rig.hw.log_text());
    }
}

/// A restarted hardware (killed, started again) starts again near tick 0,
/// and a subscriber of before the restart gets its new states.
pub fn a_restart_starts_again_at_tick_0(spec: &HardwareCommand) {
    let _one = exclusive();
    let mut rig = Rig::start(spec, "restart");
    let before = rig.collect(Duration::from_secs(5), |g| g.last().is_some_and(|r| r.state.tick >= 500));
    let old_tick = before.last().unwrap().state.tick;
    rig.hw.signal(libc::SIGKILL);
    let killed_ns = monotonic_ns();
    rig.hw.wait_exit(Duration::from_secs(5)).expect("the killed hardware is reaped");
    rig.hw = rig.spec.start(&rig.domain, &format!("{}-restarted", rig.spec.name));
    let start = Instant::now();
    let mut fresh = Vec::new();
    while fresh.len() < 300 {
        rig.receive_into(&mut fresh);
        fresh.retain(|r: &Received| r.state.stamp.t_ns > killed_ns);
        rig.assert_alive();
        assert!(start.elapsed() < Duration::from_secs(20), "{}: no state of the restarted hardware within 20 s ({} seen)", spec.name, fresh.len());
        std::thread::sleep(Duration::from_millis(1));
    }
    let first = fresh[0].state;
    assert!(first.tick < old_tick.max(2_000), "{}: the first state after the restart has tick {}: must start again at 0", spec.name, first.tick);
    assert!(first.stamp.seq <= first.tick + 1, "{}: seq {} after the restart: must start again at 0", spec.name, first.stamp.seq);
    for w in fresh.windows(2) {
        assert!(w[1].state.tick > w[0].state.tick, "{}: after the restart tick went {} -> {}", spec.name, w[0].state.tick, w[1].state.tick);
    }
}

/// Defines one `#[test]` per check of the suite, in a module `$module`,
/// for the hardware `$spec` (a [`HardwareCommand`] expression).
#[macro_export]
macro_rules! conformance_tests {
    ($module:ident, $spec:expr) => {
        mod $module {
            use super::common::hardware_conformance as suite;
            fn spec() -> suite::HardwareCommand {
                $spec
            }
            #[test]
            fn services_exist_with_the_contracts_types() {
                suite::services_exist_with_the_contracts_types(&spec());
            }
            #[test]
            fn joint_states_at_1_khz_with_monotonic_stamps() {
                suite::joint_states_at_1_khz_with_monotonic_stamps(&spec());
            }
            #[test]
            fn ticks_advance_once_per_ms() {
                suite::ticks_advance_once_per_ms(&spec());
            }
            #[test]
            fn commanded_velocity_moves_each_joint_the_right_way() {
                suite::commanded_velocity_moves_each_joint_the_right_way(&spec());
            }
            #[test]
            fn watchdog_holds_when_commands_stop() {
                suite::watchdog_holds_when_commands_stop(&spec());
            }
            #[test]
            fn bad_commands_are_rejected_named_and_counted() {
                suite::bad_commands_are_rejected_named_and_counted(&spec());
            }
            #[test]
            fn a_restart_starts_again_at_tick_0() {
                suite::a_restart_starts_again_at_tick_0(&spec());
            }
        }
    };
}
