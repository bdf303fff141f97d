//! System tests of the Python example bridge (`bridges/python/bridge.py`):
//! a hardware process written from CONTRACT.md alone, in a second language,
//! in place of sim_robot in realtime mode. The real rt_control runs against
//! it; the test checks the goals are reached, bad goals are rejected with
//! their codes, the bridge's JointState keeps the contract's tick rules, and
//! the bridge checks and counts bad commands and holds on its watchdog.
//!
//! The bridge's venv is created on first use (`common::python`). Each test
//! prints one JSON line with what it measured (rate, gaps); there are no
//! timed assertions beyond the contract's own rules.

mod common;

use common::python::{start_bridge, BRIDGE_PRIORITY};
use common::*;
use iceoryx2::port::subscriber::Subscriber;
use poke_contract::timing::{COMMAND_MAX_AGE_TICKS, COMMAND_WATCHDOG_TICKS, STALE_STATE_TICKS};
use poke_contract::*;
use poke_runtime::client::{ClientError, ControllerClient};
use std::time::{Duration, Instant};

/// The tests here each run a 1 kHz Python loop: one at a time on two cores.
static ALONE: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn alone() -> std::sync::MutexGuard<'static, ()> {
    ALONE.lock().unwrap_or_else(|e| e.into_inner())
}


/// What the test saw of the bridge's `JointState` stream.
#[derive(Default)]
struct StateLog {
    /// `tick − seq` of the first state: constant while the bridge runs (one
    /// state per tick, no restart).
    offset: Option<u64>,
    last: Option<JointState>,
    received: u64,
    /// States the test's subscriber lost (its queue overflowed).
    lost: u64,
    max_gap_ns: u64,
    gaps_over_2ms: u64,
    gaps_over_stale: u64,
    first_ns: u64,
}

impl StateLog {
    /// Checks each state against the contract's rules and the previous one.
    fn take(&mut self, s: &JointState, n_joints: u32) {
        assert_eq!(s.n_joints, n_joints, "JointState.n_joints: {s:?}");
        let offset = *self.offset.get_or_insert(s.tick.wrapping_sub(s.stamp.seq));
        assert_eq!(s.tick.wrapping_sub(s.stamp.seq), offset, "tick must advance by 1 per published state (seq): {s:?}");
        for i in 0..n_joints as usize {
            assert!(s.position[i].is_finite() && s.velocity[i].is_finite(), "{s:?}");
        }
        for i in n_joints as usize..MAX_JOINTS {
            assert_eq!((s.position[i], s.velocity[i]), (0.0, 0.0), "unused joint slot {i} must be 0: {s:?}");
        }
        if let Some(p) = &self.last {
            assert!(s.stamp.seq > p.stamp.seq, "seq went back: {p:?} then {s:?}");
            assert!(s.stamp.t_ns > p.stamp.t_ns, "stamps must increase: {} then {}", p.stamp.t_ns, s.stamp.t_ns);
            assert!(s.rejected_commands >= p.rejected_commands, "rejected_commands went back");
            let missing = s.stamp.seq - p.stamp.seq - 1;
            self.lost += missing;
            if missing == 0 {
                let gap = s.stamp.t_ns - p.stamp.t_ns;
                self.max_gap_ns = self.max_gap_ns.max(gap);
                self.gaps_over_2ms += (gap > 2 * TICK_NS) as u64;
                self.gaps_over_stale += (gap > STALE_STATE_TICKS * TICK_NS) as u64;
            }
        } else {
            // Realtime stamps are CLOCK_MONOTONIC, the test's own clock (any
            // other clock is off by far more than this).
            let now = poke_runtime::time::monotonic_ns();
            assert!(now.abs_diff(s.stamp.t_ns) < 5_000_000_000, "stamp {} is not CLOCK_MONOTONIC (now {now})", s.stamp.t_ns);
            self.first_ns = s.stamp.t_ns;
        }
        self.received += 1;
        self.last = Some(*s);
    }

    fn drain(&mut self, sub: &Subscriber<Ipc, JointState, ()>, n_joints: u32) {
        while let Ok(Some(s)) = sub.receive() {
            self.take(s.payload(), n_joints);
        }
    }

    /// Rate and gaps as JSON fields.
    fn json(&self) -> String {
        let last = self.last.expect("no joint state received");
        let span_s = (last.stamp.t_ns - self.first_ns) as f64 * 1e-9;
        let ticks = self.received + self.lost - 1;
        format!(
            "\"states\":{},\"lost_by_subscriber\":{},\"span_s\":{span_s:.3},\"rate_hz\":{:.1},\"max_gap_ms\":{:.3},\"gaps_over_2ms\":{},\"gaps_over_10ms\":{}",
            self.received,
            self.lost,
            ticks as f64 / span_s,
            self.max_gap_ns as f64 * 1e-6,
            self.gaps_over_2ms,
            self.gaps_over_stale
        )
    }
}

/// A polyline goal to one point at `speed`.
fn point_goal(client: &mut ControllerClient, point: [f64; 3], speed: f64) -> PusherGoal {
    let mut goal = PusherGoal { goal_id: client.new_goal_id(), kind: GoalKind::Polyline.code(), n_points: 1, speed, ..PusherGoal::default() };
    goal.points[0] = point;
    goal
}

/// The latest heartbeat of `kind` received so far.
fn latest_heartbeat(sub: &Subscriber<Ipc, Heartbeat, ()>, kind: ProcessKind, last: &mut Option<Heartbeat>) -> Option<Heartbeat> {
    while let Ok(Some(s)) = sub.receive() {
        if s.payload().process == kind.code() {
            *last = Some(*s.payload());
        }
    }
    *last
}

fn logs(procs: &[&Proc]) -> String {
    procs.iter().map(|p| format!("--- {}:\n{}\n", p.name, p.log_text())).collect()
}

/// The controller's tolerance: its `TRACKING` fault is raised above 5 mm of
/// position error (CONTRACT.md, `ControllerStatus.faults`).
const TRACKING_TOLERANCE_M: f64 = 5e-3;

#[test]
fn rt_control_reaches_its_goals_on_the_python_bridge() {
    let _alone = alone();
    let domain = unique_domain("pybridge_goals");
    let stats = log_dir(&domain).join("bridge_stats.json");
    let mut bridge = start_bridge(&domain, "pa10", &["--rt-priority", BRIDGE_PRIORITY, "--stats", stats.to_str().unwrap()]);
    let mut rt = Proc::start_in(&domain, "rt_control", &["--realtime", "--robot", "pa10", "--no-visual-servoing"]);
    let n = node(&domain);
    let states = joint_state(&n).unwrap().subscriber_builder().create().unwrap();
    let beats = heartbeat(&n).unwrap().subscriber_builder().create().unwrap();
    let started = Instant::now();
    wait_ready(&n, &[ProcessKind::Hardware, ProcessKind::RtControl], &mut [&mut bridge, &mut rt], Duration::from_secs(60));
    let ready_s = started.elapsed().as_secs_f64();
    let mut client = ControllerClient::new(&n).unwrap();
    let mut log = StateLog::default();

    // Goals across the tool's reachable box (robots/pa10.toml), at 0.1 m/s.
    let points = [[0.18, -0.18, 0.14], [0.0, 0.0, 0.05], [0.1, 0.15, 0.015], [-0.15, -0.2, 0.1], [0.0, 0.0, 0.05]];
    let mut final_errors = Vec::new();
    for p in points {
        let goal = point_goal(&mut client, p, 0.1);
        client.send_goal(&goal, Duration::from_secs(10)).unwrap_or_else(|e| panic!("goal to {p:?}: {e:?}\n{}", logs(&[&bridge, &rt])));
        let done = client
            .wait_goal(goal.goal_id, Duration::from_secs(60), |_| log.drain(&states, 7))
            .unwrap_or_else(|e| panic!("goal to {p:?}: {e:?}\n{}", logs(&[&bridge, &rt])));
        let error = (0..3).map(|i| (done.pusher_nominal[i] - p[i]).powi(2)).sum::<f64>().sqrt();
        assert!(
            error < TRACKING_TOLERANCE_M && done.position_error < TRACKING_TOLERANCE_M,
            "goal to {p:?} ended {error} m from it (status error {} m): {done:?}",
            done.position_error
        );
        final_errors.push(error);
    }
    log.drain(&states, 7);

    // Bad goals, each rejected with its code (CONTRACT.md, GoalReply).
    let ok = |c: &mut ControllerClient| point_goal(c, [0.0, 0.0, 0.05], 0.1);
    let bad: Vec<(&str, fn(&mut PusherGoal), GoalRejection)> = vec![
        ("unknown kind", |g| g.kind = 7, GoalRejection::UnknownKind),
        ("no points", |g| g.n_points = 0, GoalRejection::PointCount),
        ("33 points", |g| g.n_points = 33, GoalRejection::PointCount),
        ("NaN point", |g| g.points[0][1] = f64::NAN, GoalRejection::NotFinite),
        ("zero speed", |g| g.speed = 0.0, GoalRejection::Speed),
        ("speed above max_tip_speed", |g| g.speed = 0.5, GoalRejection::Speed),
        ("point outside the box", |g| g.points[0][0] = 0.6, GoalRejection::Unreachable),
        ("no such tool", |g| g.tool = 3, GoalRejection::Tool),
        ("axis not unit", |g| g.axis = [0.0, 0.0, 2.0], GoalRejection::Axis),
    ];
    for (what, spoil, reason) in &bad {
        let mut goal = ok(&mut client);
        spoil(&mut goal);
        match client.send_goal(&goal, Duration::from_secs(10)) {
            Err(ClientError::Rejected(reply)) => {
                assert_eq!((reply.goal_id, reply.accepted), (goal.goal_id, 0), "{what}: {reply:?}");
                assert_eq!(GoalRejection::from_code(reply.reason), Some(*reason), "{what}: {reply:?}");
            }
            other => panic!("{what}: expected a rejection ({reason:?}), got {other:?}"),
        }
        log.drain(&states, 7);
    }

    // The bridge's heartbeat: the hardware row of counters, on the state's clock.
    let mut hb = None;
    let deadline = Instant::now() + Duration::from_secs(5);
    let beat = loop {
        log.drain(&states, 7);
        if let Some(b) = latest_heartbeat(&beats, ProcessKind::Hardware, &mut hb).filter(|b| b.counters[1] > 0) {
            break b;
        }
        assert!(Instant::now() < deadline, "no hardware heartbeat with applied commands: {hb:?}");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!((beat.pid, beat.state, beat.n_counters), (bridge.child.id(), ProcessState::Ready.code(), 8), "{beat:?}");
    assert!(beat.robot_time_ns > 0 && beat.robot_time_ns <= beat.stamp.t_ns, "{beat:?}");
    assert!(beat.counters[0] > 0, "ticks counter {beat:?}");

    // A stalled bridge: the controller faults (stale state) and rejects
    // goals with `fault` until the hardware is back.
    bridge.signal(libc::SIGSTOP);
    let stopped = Instant::now();
    let fault = loop {
        let s = client.latest_status();
        if let Some(s) = s.filter(|s| s.mode == ControllerMode::Fault.code()) {
            break s;
        }
        assert!(stopped.elapsed() < Duration::from_secs(10), "no fault with the hardware stopped: {s:?}");
        std::thread::sleep(Duration::from_millis(2));
    };
    let to_fault_ms = stopped.elapsed().as_secs_f64() * 1e3;
    assert_ne!(fault.faults & controller_faults::STALE_STATE, 0, "{fault:?}");
    let goal = ok(&mut client);
    let reply = client.send_goal(&goal, Duration::from_secs(10));
    bridge.signal(libc::SIGCONT);
    match reply {
        Err(ClientError::Rejected(r)) => assert_eq!(GoalRejection::from_code(r.reason), Some(GoalRejection::Fault), "{r:?}"),
        other => panic!("a goal with the hardware stopped: expected the fault rejection, got {other:?}"),
    }
    // The stream goes on where it stopped (no restart); a goal works again.
    let resumed = Instant::now();
    loop {
        if client.latest_status().is_some_and(|s| s.mode != ControllerMode::Fault.code()) {
            break;
        }
        assert!(resumed.elapsed() < Duration::from_secs(10), "the controller stayed in fault after the hardware came back\n{}", logs(&[&bridge, &rt]));
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut after = StateLog::default();
    let goal = point_goal(&mut client, [0.05, 0.05, 0.05], 0.1);
    client.send_goal(&goal, Duration::from_secs(10)).unwrap();
    client.wait_goal(goal.goal_id, Duration::from_secs(60), |_| after.drain(&states, 7)).unwrap();
    assert_eq!(after.offset, log.offset, "the tick − seq offset changed: the bridge restarted its count");

    rt.stop();
    bridge.stop();
    let bridge_stats = std::fs::read_to_string(&stats).unwrap_or_else(|e| panic!("{}: {e}\n{}", stats.display(), bridge.log_text()));
    let errors_mm: Vec<String> = final_errors.iter().map(|e| format!("{:.3}", e * 1e3)).collect();
    println!(
        "{{\"test\":\"python_bridge_goals\",\"ready_s\":{ready_s:.2},\"final_error_mm\":[{}],\"stall_to_fault_ms\":{to_fault_ms:.1},{},\"bridge\":{}}}",
        errors_mm.join(","),
        log.json(),
        bridge_stats.trim()
    );
}

/// The test's side of the hardware ports: its own command publisher in
/// place of rt_control.
struct Commander {
    states: Subscriber<Ipc, JointState, ()>,
    commands: iceoryx2::port::publisher::Publisher<Ipc, JointCommand, ()>,
    beats: Subscriber<Ipc, Heartbeat, ()>,
    log: StateLog,
    beat: Option<Heartbeat>,
    seq: u64,
}

impl Commander {
    /// The newest state after at least one new one arrived.
    fn next_state(&mut self) -> JointState {
        let seen = self.log.received;
        let start = Instant::now();
        while self.log.received == seen {
            self.log.drain(&self.states, 7);
            assert!(start.elapsed() < Duration::from_secs(10), "no joint state");
            std::thread::sleep(Duration::from_micros(200));
        }
        self.log.last.unwrap()
    }

    /// Sends a command of `mode` with `value` answering tick `tick`.
    fn send(&mut self, tick: u64, n_joints: u32, mode: u32, value: [f64; 7]) {
        let cmd = JointCommand { stamp: Stamp { t_ns: poke_runtime::time::monotonic_ns(), seq: self.seq }, tick, n_joints, mode, value };
        self.seq += 1;
        self.commands.send_copy(cmd).unwrap();
    }

    /// Waits for a state that satisfies `done`.
    fn state_until(&mut self, what: &str, done: impl Fn(&JointState) -> bool) -> JointState {
        let start = Instant::now();
        loop {
            let s = self.next_state();
            if done(&s) {
                return s;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "{what}: not seen; last state {s:?}");
        }
    }

    /// The counters of the first hardware heartbeat that counts the ticks
    /// through the latest state received (so that it reports every command
    /// sent before that state).
    fn counters_now(&mut self) -> [u64; 8] {
        let tick = self.log.last.unwrap().tick;
        let start = Instant::now();
        loop {
            self.log.drain(&self.states, 7);
            if let Some(b) = latest_heartbeat(&self.beats, ProcessKind::Hardware, &mut self.beat).filter(|b| b.counters[0] >= tick) {
                assert_eq!(b.n_counters, 8, "{b:?}");
                return b.counters;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no heartbeat counting tick {tick}: {:?}", self.beat);
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

#[test]
fn the_python_bridge_checks_commands_and_holds_on_its_watchdog() {
    let _alone = alone();
    let domain = unique_domain("pybridge_commands");
    let mut bridge = start_bridge(&domain, "pa10", &["--rt-priority", BRIDGE_PRIORITY]);
    let n = node(&domain);
    let mut c = Commander {
        states: joint_state(&n).unwrap().subscriber_builder().create().unwrap(),
        commands: joint_command(&n).unwrap().publisher_builder().create().unwrap(),
        beats: heartbeat(&n).unwrap().subscriber_builder().create().unwrap(),
        log: StateLog::default(),
        beat: None,
        seq: 0,
    };
    wait_ready(&n, &[ProcessKind::Hardware], &mut [&mut bridge], Duration::from_secs(60));

    // Before any command the watchdog holds the joints.
    let s0 = c.next_state();
    assert_ne!(s0.flags & joint_flags::COMMAND_TIMEOUT, 0, "{s0:?}");
    assert!(s0.velocity.iter().all(|v| *v == 0.0), "{s0:?}");

    // A velocity command moves joint 0 the commanded way, and no faster.
    let v = 0.2;
    let mut moving = [0.0; 7];
    moving[0] = v;
    let mut first_applied = None;
    let mut last_sent = 0;
    while c.log.last.unwrap().tick < s0.tick + 300 {
        let k = c.log.last.unwrap().tick;
        if k != last_sent {
            c.send(k, 7, CommandMode::Velocity.code(), moving);
            last_sent = k;
        }
        let s = c.next_state();
        if first_applied.is_none() && s.velocity[0] > 0.0 {
            first_applied = Some(s);
            assert!((s.velocity[0] - v).abs() < 1e-9, "velocity {} for a command of {v}: {s:?}", s.velocity[0]);
            assert_eq!(s.flags & (joint_flags::COMMAND_TIMEOUT | joint_flags::COMMAND_REJECTED), 0, "{s:?}");
        }
    }
    let a = first_applied.expect("the velocity command was never applied");
    let b = c.log.last.unwrap();
    let moved = b.position[0] - a.position[0];
    let quantum = (1.0f64 / 209.0).to_radians();
    assert!(moved > 0.0, "joint 0 did not move the commanded way: {moved} rad");
    assert!(moved <= v * (b.tick - a.tick) as f64 * 1e-3 + quantum, "joint 0 moved {moved} rad in {} ticks at {v} rad/s", b.tick - a.tick);
    for i in 1..7 {
        assert!((b.position[i] - a.position[i]).abs() <= quantum, "joint {i} moved without a command");
    }

    // Without commands the watchdog stops the arm after COMMAND_WATCHDOG_TICKS.
    // The command was applied at a hardware tick within COMMAND_MAX_AGE_TICKS
    // of the tick it answers; the hold shows in the state after the tick
    // that is more than COMMAND_WATCHDOG_TICKS past that.
    let held = c.state_until("the watchdog's hold", |s| s.tick > last_sent + COMMAND_MAX_AGE_TICKS + COMMAND_WATCHDOG_TICKS + 1);
    assert_ne!(held.flags & joint_flags::COMMAND_TIMEOUT, 0, "{held:?}");
    assert!(held.velocity.iter().all(|v| *v == 0.0), "{held:?}");
    let base = c.counters_now();
    assert!(base[1] > 0 && base[5] >= 1, "commands applied and a command timeout counted: {base:?}");

    // Bad commands: each rejected (or clamped) and counted. Joint 0 of the
    // PA-10: -176..176 deg, 57 deg/s (robots/pa10.toml).
    let mut over_limit = [0.0; 7];
    over_limit[0] = 177.0f64.to_radians();
    let mut nan = [0.0; 7];
    nan[3] = f64::NAN;
    let cases: [(&str, i64, u32, u32, [f64; 7]); 5] = [
        ("NaN value", 0, 7, CommandMode::Velocity.code(), nan),
        ("position over the limit", 0, 7, CommandMode::Position.code(), over_limit),
        ("wrong joint count", 0, 5, CommandMode::Velocity.code(), [0.0; 7]),
        ("unknown mode", 0, 7, 9, [0.0; 7]),
        ("future tick", 1000, 7, CommandMode::Velocity.code(), [0.0; 7]),
    ];
    for (what, dtick, n_joints, mode, value) in cases {
        let before = c.log.last.unwrap();
        c.send(before.tick.saturating_add_signed(dtick), n_joints, mode, value);
        let s = c.state_until(what, |s| s.rejected_commands > before.rejected_commands);
        assert_eq!(s.rejected_commands, before.rejected_commands + 1, "{what}: {s:?}");
        assert_ne!(s.flags & joint_flags::COMMAND_REJECTED, 0, "{what}: {s:?}");
        assert!(s.velocity.iter().all(|v| *v == 0.0), "{what}: the joints must hold: {s:?}");
    }
    let k = c.counters_now();
    assert_eq!((k[2] - base[2], k[4] - base[4]), (5, 0), "5 rejected, none stale: {base:?} then {k:?}");

    // A stale tick (older than COMMAND_MAX_AGE_TICKS) is counted as stale.
    let before = c.log.last.unwrap();
    c.send(before.tick - COMMAND_MAX_AGE_TICKS - 1, 7, CommandMode::Velocity.code(), moving);
    let s = c.state_until("the stale command", |s| s.rejected_commands > before.rejected_commands);
    assert!(s.velocity.iter().all(|v| *v == 0.0), "a stale command must not move the arm: {s:?}");
    let k = c.counters_now();
    // A stale command counts as stale, not as rejected (CONTRACT.md, "Counting").
    assert_eq!((k[2] - base[2], k[4] - base[4]), (5, 1), "none more rejected, one stale: {base:?} then {k:?}");
    assert_eq!(s.rejected_commands, before.rejected_commands + 1, "JointState.rejected_commands counts stale ones too");

    // A velocity above the joint's limit is clamped, followed and flagged.
    let mut fast = [0.0; 7];
    fast[0] = -5.0;
    let k = c.log.last.unwrap().tick;
    c.send(k, 7, CommandMode::Velocity.code(), fast);
    let s = c.state_until("the clamped command", |s| s.velocity[0] < 0.0);
    assert!((s.velocity[0] + 57.0f64.to_radians()).abs() < 1e-9, "clamped to -57 deg/s: {s:?}");
    assert_ne!(s.flags & joint_flags::COMMAND_REJECTED, 0, "{s:?}");
    let k = c.counters_now();
    assert_eq!(k[3] - base[3], 1, "one clamped: {base:?} then {k:?}");

    bridge.stop();
    println!("{{\"test\":\"python_bridge_commands\",{}}}", c.log.json());
}
