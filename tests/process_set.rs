//! System tests of the process set: the real sim_robot, rt_control and
//! launcher binaries, talking over iceoryx2, each test in its own domain.

mod common;

use common::*;
use nalgebra::Vector3;
use poke_runtime::client::{ClientError, ControllerClient, StepGate};
use poke_contract::*;
use poke_description::RobotDescription;
use poke_kinematics::{JointVector, KinematicChain};
use std::time::Duration;

fn hoap3() -> RobotDescription {
    RobotDescription::load(&data_dir().join("robots/hoap3.toml")).unwrap()
}

fn line_goal(client: &mut ControllerClient, points: &[Vector3<f64>], speed: f64) -> PusherGoal {
    let mut goal = PusherGoal {
        goal_id: client.new_goal_id(),
        kind: GoalKind::Polyline.code(),
        n_points: points.len() as u32,
        speed,
        ..PusherGoal::default()
    };
    for (i, p) in points.iter().enumerate() {
        goal.points[i] = [p.x, p.y, p.z];
    }
    goal
}

/// A 10 cm line on the table, at pushing height, through the middle of tool 0's reachable box.
fn test_line(desc: &RobotDescription) -> (Vector3<f64>, Vector3<f64>) {
    let t = &desc.tools[0];
    let c = (Vector3::from(t.reach_min) + Vector3::from(t.reach_max)) * 0.5;
    let z = desc.control.pushing_height;
    (Vector3::new(c.x, c.y - 0.05, z), Vector3::new(c.x, c.y + 0.05, z))
}

/// The realtime test runs alone: the other tests here run lockstep
/// processes as fast as the CPUs allow, and on two cores a 1 kHz realtime
/// controller sharing them with three of them missed its state deadline and
/// faulted (CI, `a_realtime_push_is_cut_too`). Each test holds this lock for
/// its whole run (declared first, so it is dropped after its processes):
/// shared by the lockstep tests, exclusively by the realtime one.
static CPUS: std::sync::RwLock<()> = std::sync::RwLock::new(());

fn cpus_shared() -> std::sync::RwLockReadGuard<'static, ()> {
    CPUS.read().unwrap_or_else(|e| e.into_inner())
}

fn cpus_alone() -> std::sync::RwLockWriteGuard<'static, ()> {
    CPUS.write().unwrap_or_else(|e| e.into_inner())
}

fn start_pair(domain: &Domain, robot: &str) -> (Proc, Proc) {
    start_pair_with(domain, robot, &[])
}

fn start_pair_with(domain: &Domain, robot: &str, sim_extra: &[&str]) -> (Proc, Proc) {
    start_pair_in_mode(domain, "--lockstep", robot, sim_extra)
}

/// The hardware and the controller in `mode` (`--lockstep` or `--realtime`).
fn start_pair_in_mode(domain: &Domain, mode: &str, robot: &str, sim_extra: &[&str]) -> (Proc, Proc) {
    let mut args = vec![mode, "--robot", robot, "--no-camera"];
    args.extend_from_slice(sim_extra);
    let mut sim = Proc::start_in(domain, "sim_robot", &args);
    let mut rt = Proc::start_in(domain, "rt_control", &[mode, "--robot", robot]);
    let n = node(domain);
    wait_ready(&n, &[ProcessKind::Hardware, ProcessKind::RtControl], &mut [&mut sim, &mut rt], Duration::from_secs(30));
    (sim, rt)
}

#[test]
fn pusher_follows_a_10cm_line_at_5cm_per_s_in_lockstep() {
    let _cpus = cpus_shared();
    let domain = unique_domain("line");
    let desc = hoap3();
    let chain = KinematicChain::nominal(&desc, 0).unwrap();
    let (_sim, _rt) = start_pair(&domain, "hoap3");
    let n = node(&domain);
    let mut client = ControllerClient::new(&n).unwrap();
    let states = joint_state(&n).unwrap().subscriber_builder().create().unwrap();
    let (a, b) = test_line(&desc);

    // Move to the start of the line, then along it.
    let to_start = line_goal(&mut client, &[a], 0.05);
    client.send_goal(&to_start, Duration::from_secs(10)).unwrap();
    client.wait_goal(to_start.goal_id, Duration::from_secs(60), |_| {}).unwrap();

    let line = line_goal(&mut client, &[b], 0.05);
    client.send_goal(&line, Duration::from_secs(10)).unwrap();
    let mut errors = Vec::new();
    let mut axis_errors_deg = Vec::new();
    let mut max_off_line = 0.0f64;
    let mut line_start: Option<Vector3<f64>> = None;
    let mut first_tick = None;
    let mut last_tick = 0;
    let done = client
        .wait_goal(line.goal_id, Duration::from_secs(120), |s| {
            if s.goal_id == line.goal_id && s.goal_state == GoalState::Active.code() {
                let target = Vector3::from(s.pusher_target);
                let nominal = Vector3::from(s.pusher_nominal);
                errors.push((target - nominal).norm());
                // The commanded target itself moves on a straight line to b
                // (from where the pusher was when the goal started, within
                // a fraction of a mm of a).
                let s0 = *line_start.get_or_insert(target);
                let d = (b - s0).normalize();
                let off = (target - s0) - d * (target - s0).dot(&d);
                max_off_line = max_off_line.max(off.norm());
                first_tick.get_or_insert(s.tick);
                last_tick = s.tick;
            }
            // Independently of the controller: the cylinder axis from the
            // measured joint state and the nominal kinematics.
            while let Ok(Some(js)) = states.receive() {
                let mut q = JointVector::zeros();
                for i in 0..js.n_joints as usize {
                    q[i] = js.position[i];
                }
                let axis = chain.tip(&q).axis;
                axis_errors_deg.push(axis.angle(&Vector3::z()).to_degrees());
            }
        })
        .unwrap();
    let final_nominal = Vector3::from(done.pusher_nominal);
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let max = errors.iter().cloned().fold(0.0, f64::max);
    let max_axis = axis_errors_deg.iter().cloned().fold(0.0, f64::max);
    let duration_s = (last_tick - first_tick.unwrap()) as f64 * 1e-3;
    println!(
        "{{\"test\":\"line_tracking\",\"samples\":{},\"rms_error_mm\":{:.4},\"max_error_mm\":{:.4},\"max_axis_error_deg\":{:.3},\"axis_samples\":{},\"duration_s\":{:.3},\"final_error_mm\":{:.4}}}",
        errors.len(),
        rms * 1e3,
        max * 1e3,
        max_axis,
        axis_errors_deg.len(),
        duration_s,
        (final_nominal - b).norm() * 1e3
    );
    // 10 cm at 5 cm/s is 2 s, plus the acceleration phases.
    assert!(errors.len() > 150, "only {} status samples during the line", errors.len());
    assert!((1.9..2.6).contains(&duration_s), "the line took {duration_s} s of robot time");
    assert!(max_off_line < 1e-6, "the target left the line by {max_off_line} m");
    assert!((line_start.unwrap() - a).norm() < 1e-3, "the line started {:?} away from its start", line_start.unwrap() - a);
    assert!(rms < 0.5e-3, "RMS tracking error {rms} m >= 0.5 mm");
    assert!(axis_errors_deg.len() > 50, "only {} joint states seen", axis_errors_deg.len());
    assert!(max_axis < 2.0, "cylinder axis left vertical by {max_axis} deg");
    assert!((final_nominal - b).norm() < 0.5e-3, "final position {final_nominal:?} vs end {b:?}");
}

/// Runs a fixed goal from a parked tick 0 and returns the joint state at tick 3000.
fn reproducible_run(domain: &Domain) -> JointState {
    let desc = hoap3();
    let n = node(domain);
    let mut gate = StepGate::new(&n).unwrap();
    // The simulator starts parked at tick 0: nothing runs before the test says so.
    let (_sim, _rt) = start_pair_with(domain, "hoap3", &["--park"]);
    let mut client = ControllerClient::new(&n).unwrap();
    gate.run_until(100, Duration::from_secs(30)).unwrap();
    let (a, _) = test_line(&desc);
    let mut goal = line_goal(&mut client, &[a], 0.05);
    goal.goal_id = 7; // same id in both runs
    client.send_goal(&goal, Duration::from_secs(10)).unwrap();
    gate.run_until(3000, Duration::from_secs(60)).unwrap()
}

#[test]
fn lockstep_runs_are_bitwise_reproducible() {
    let _cpus = cpus_shared();
    let first = reproducible_run(&unique_domain("repro_a"));
    let second = reproducible_run(&unique_domain("repro_b"));
    assert_eq!(first.tick, 3000);
    assert_eq!(second.tick, 3000);
    assert_eq!(first.position, second.position, "joint positions differ between identical lockstep runs");
    assert_eq!(first.velocity, second.velocity);
    // The goal did move the arm: this is not two idle runs.
    let desc = hoap3();
    let ready: Vec<f64> = desc.control.ready.clone();
    let moved: f64 = (0..desc.joints.len()).map(|i| (first.position[i] - ready[i]).abs()).sum();
    assert!(moved > 0.01, "the arm did not move ({moved} rad in total)");
}

#[test]
fn hardware_rejects_bad_commands_and_keeps_running() {
    let _cpus = cpus_shared();
    let domain = unique_domain("badcmd");
    let mut sim = Proc::start_in(&domain, "sim_robot", &["--lockstep", "--robot", "hoap3", "--no-camera"]);
    let n = node(&domain);
    wait_ready(&n, &[ProcessKind::Hardware], &mut [&mut sim], Duration::from_secs(30));
    // The test is the controller here.
    let commands = joint_command(&n).unwrap().publisher_builder().create().unwrap();
    let command_ready = joint_command_ready(&n).unwrap().notifier_builder().create().unwrap();
    let states = joint_state(&n).unwrap().subscriber_builder().create().unwrap();
    let beats = heartbeat(&n).unwrap().subscriber_builder().create().unwrap();
    // Waits for the first state with a tick above `after`.
    let wait_tick = |after: Option<u64>| {
        let start = std::time::Instant::now();
        loop {
            while let Ok(Some(s)) = states.receive() {
                if after.is_none_or(|t| s.payload().tick > t) {
                    return *s.payload();
                }
            }
            assert!(start.elapsed() < Duration::from_secs(10), "the simulator stopped advancing");
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    let send = |cmd: JointCommand| {
        commands.send_copy(cmd).unwrap();
        command_ready.notify().unwrap();
    };
    let first = wait_tick(None);
    let mut tick = first.tick;
    let base = JointCommand { n_joints: 5, mode: CommandMode::Velocity.code(), ..Default::default() };
    let mut nan = base;
    nan.value[2] = f64::NAN;
    let mut inf = base;
    inf.value[0] = f64::INFINITY;
    let wrong_count = JointCommand { n_joints: 4, ..base };
    let bad_mode = JointCommand { mode: 77, ..base };
    // Each bad command answers the current tick: it is rejected, the servos
    // hold, and the simulator advances.
    for cmd in [nan, inf, wrong_count, bad_mode] {
        send(JointCommand { tick, ..cmd });
        let s = wait_tick(Some(tick));
        assert_eq!(s.position, first.position, "a rejected command moved the arm");
        tick = s.tick;
    }
    // A command for a future tick is rejected too; the simulator keeps waiting.
    send(JointCommand { tick: tick + 1000, ..base });
    // Valid commands still move the arm afterwards.
    let mut good = base;
    good.value[0] = 0.3;
    let mut last = first;
    for _ in 0..200 {
        send(JointCommand { tick, ..good });
        last = wait_tick(Some(tick));
        tick = last.tick;
    }
    assert!(
        (last.position[0] - first.position[0]).abs() > 0.02,
        "valid commands did not move joint 0: {} -> {}",
        first.position[0],
        last.position[0]
    );
    std::thread::sleep(Duration::from_millis(300));
    let mut rejected = 0;
    while let Ok(Some(b)) = beats.receive() {
        if b.payload().process == ProcessKind::Hardware.code() {
            rejected = b.payload().counters[2];
        }
    }
    assert!(sim.child.try_wait().unwrap().is_none(), "sim_robot died:\n{}", sim.log_text());
    assert!(rejected >= 5, "expected >= 5 rejected commands, heartbeat says {rejected}\n{}", sim.log_text());
    let log = sim.log_text();
    assert!(log.contains("finite"), "no reason logged for the NaN command:\n{log}");
    assert!(log.contains("n_joints"), "no reason logged for the wrong joint count:\n{log}");
}

#[test]
fn controller_rejects_bad_goals_naming_the_reason() {
    let _cpus = cpus_shared();
    let domain = unique_domain("badgoal");
    let desc = hoap3();
    let (_sim, _rt) = start_pair(&domain, "hoap3");
    let n = node(&domain);
    let mut client = ControllerClient::new(&n).unwrap();
    let (a, _) = test_line(&desc);
    let cases: Vec<(PusherGoal, GoalRejection)> = vec![
        (line_goal(&mut client, &[Vector3::new(f64::NAN, 0.0, 0.0)], 0.05), GoalRejection::NotFinite),
        (line_goal(&mut client, &[Vector3::new(5.0, 5.0, 0.02)], 0.05), GoalRejection::Unreachable),
        (line_goal(&mut client, &[a], -1.0), GoalRejection::Speed),
        (line_goal(&mut client, &[a], 100.0), GoalRejection::Speed),
        (PusherGoal { n_points: 0, ..line_goal(&mut client, &[a], 0.05) }, GoalRejection::PointCount),
        (PusherGoal { kind: 99, ..line_goal(&mut client, &[a], 0.05) }, GoalRejection::UnknownKind),
        (PusherGoal { tool: 9, ..line_goal(&mut client, &[a], 0.05) }, GoalRejection::Tool),
        (PusherGoal { axis: [0.0, 0.0, 3.0], ..line_goal(&mut client, &[a], 0.05) }, GoalRejection::Axis),
    ];
    for (goal, expected) in cases {
        match client.send_goal(&goal, Duration::from_secs(10)) {
            Err(ClientError::Rejected(reply)) => {
                assert_eq!(GoalRejection::from_code(reply.reason), Some(expected), "goal {goal:?}")
            }
            other => panic!("expected rejection {expected:?}, got {other:?}"),
        }
    }
    // A good goal is still accepted afterwards.
    let good = line_goal(&mut client, &[a], 0.05);
    client.send_goal(&good, Duration::from_secs(10)).unwrap();
}

#[test]
fn domains_are_isolated() {
    let _cpus = cpus_shared();
    let da = unique_domain("iso_a");
    let db = unique_domain("iso_b");
    let mut sim_a = Proc::start_in(&da, "sim_robot", &["--lockstep", "--robot", "hoap3", "--no-camera"]);
    let mut sim_b = Proc::start_in(&db, "sim_robot", &["--lockstep", "--robot", "pa10", "--no-camera"]);
    let na = node(&da);
    let nb = node(&db);
    wait_ready(&na, &[ProcessKind::Hardware], &mut [&mut sim_a], Duration::from_secs(30));
    wait_ready(&nb, &[ProcessKind::Hardware], &mut [&mut sim_b], Duration::from_secs(30));
    let sa = joint_state(&na).unwrap().subscriber_builder().create().unwrap();
    let sb = joint_state(&nb).unwrap().subscriber_builder().create().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let mut seen_a = Vec::new();
    let mut seen_b = Vec::new();
    for _ in 0..50 {
        while let Ok(Some(s)) = sa.receive() {
            seen_a.push(s.payload().n_joints);
        }
        while let Ok(Some(s)) = sb.receive() {
            seen_b.push(s.payload().n_joints);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(!seen_a.is_empty() && !seen_b.is_empty(), "a: {seen_a:?} b: {seen_b:?}");
    assert!(seen_a.iter().all(|&n| n == 5), "domain a saw another robot: {seen_a:?}");
    assert!(seen_b.iter().all(|&n| n == 7), "domain b saw another robot: {seen_b:?}");
}

/// Sends a poke and collects its status until Done or Aborted.
fn poke_and_wait(n: &iceoryx2::node::Node<Ipc>, req: PokeRequest) -> Vec<PokeStatus> {
    poke_and_wait_cut(n, req, || false)
}

/// A poke from `start` along +x: 5 cm at 5 cm/s (a 1 s push) at height `z`,
/// approaching 7 cm above the table.
fn push_along_x(poke_id: u64, start: [f64; 2], z: f64) -> PokeRequest {
    PokeRequest {
        poke_id,
        start,
        direction: [1.0, 0.0],
        push_length: 0.05,
        speed: 0.05,
        push_height: z,
        approach_height: 0.07,
        ..Default::default()
    }
}

/// During the push phase, a `PokeCut` is sent once `cut_now` says so.
fn poke_and_wait_cut(n: &iceoryx2::node::Node<Ipc>, req: PokeRequest, mut cut_now: impl FnMut() -> bool) -> Vec<PokeStatus> {
    let client = poke(n).unwrap().client_builder().create().unwrap();
    let status = poke_status(n).unwrap().subscriber_builder().create().unwrap();
    let cutter = poke_cut(n).unwrap().publisher_builder().create().unwrap();
    let pending = client.send_copy(req).unwrap();
    let start = std::time::Instant::now();
    let reply = loop {
        if let Some(r) = pending.receive().unwrap() {
            break *r.payload();
        }
        assert!(start.elapsed() < Duration::from_secs(10), "no poke reply");
        std::thread::sleep(Duration::from_millis(1));
    };
    assert_eq!(reply.accepted, 1, "poke rejected: {reply:?}");
    let mut seen: Vec<PokeStatus> = Vec::new();
    let mut cut = false;
    loop {
        while let Ok(Some(s)) = status.receive() {
            if s.payload().poke_id == req.poke_id {
                seen.push(*s.payload());
            }
        }
        if !cut && seen.last().is_some_and(|s| s.phase == PokePhase::Push.code()) && cut_now() {
            cut = cutter.send_copy(PokeCut { poke_id: req.poke_id }).unwrap() > 0;
        }
        if seen.iter().any(|s| s.phase == PokePhase::Done.code() || s.phase == PokePhase::Aborted.code()) {
            return seen;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "poke did not finish: {seen:?}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// In realtime mode rt_control's I/O thread takes the cut (in lockstep its
/// loop does, tested above): a push cut 0.2 s of wall time after it began
/// ends well before its planned length.
#[test]
fn a_realtime_push_is_cut_too() {
    let _cpus = cpus_alone();
    let domain = unique_domain("rt_cut");
    let desc = RobotDescription::load(&data_dir().join("robots/pa10.toml")).unwrap();
    let (_sim, _rt) = start_pair_in_mode(&domain, "--realtime", "pa10", &["--no-kinematic-error"]);
    let n = node(&domain);
    let z = desc.control.pushing_height;
    // In free air beside the object: 5 cm at 5 cm/s is a 1 s push.
    let req = push_along_x(7, [0.0, -0.2], z);
    let mut pushing_since = None;
    let st = poke_and_wait_cut(&n, req, || pushing_since.get_or_insert_with(std::time::Instant::now).elapsed() > Duration::from_millis(200));
    let done = st.last().unwrap();
    assert_eq!(done.phase, PokePhase::Done.code(), "{st:?}");
    let push_s = (done.push_end_ns - done.push_start_ns) as f64 * 1e-9;
    println!("{{\"test\":\"realtime_poke_cut\",\"push_s\":{push_s:.3},\"planned_push_s\":1.0}}");
    assert!(push_s < 0.7, "the push was not cut: {push_s} s of a 1 s push");
}

fn latest_truth(sub: &iceoryx2::port::subscriber::Subscriber<Ipc, GroundTruth, ()>) -> GroundTruth {
    let mut last = None;
    let start = std::time::Instant::now();
    while last.is_none() || start.elapsed() < Duration::from_millis(50) {
        while let Ok(Some(s)) = sub.receive() {
            last = Some(*s.payload());
        }
        std::thread::sleep(Duration::from_millis(2));
        assert!(start.elapsed() < Duration::from_secs(10));
    }
    last.unwrap()
}

#[test]
fn a_poke_runs_every_phase_and_moves_the_object_only_when_pushed_into_it() {
    let _cpus = cpus_shared();
    let domain = unique_domain("poke");
    let desc = RobotDescription::load(&data_dir().join("robots/pa10.toml")).unwrap();
    // This test aims with the simulator's truth, so the true arm must be the
    // nominal one (the PA-10's deliberate model error is ~27 mm at the tip).
    let (_sim, _rt) = start_pair_with(&domain, "pa10", &["--no-kinematic-error"]);
    let n = node(&domain);
    // Evaluation only: the test judges the poke by the simulator's truth.
    let truth = ground_truth(&n).unwrap().subscriber_builder().create().unwrap();
    let before = latest_truth(&truth);
    let [x, y, _] = before.object_pose;
    let z = desc.control.pushing_height;
    // Push +x through the centre of the 9 cm square: start 2 cm before its -x face.
    let into = push_along_x(1, [x - 0.045 - 0.005 - 0.02, y], z);
    let into_status = poke_and_wait(&n, into);
    let phases: Vec<u32> = into_status.iter().map(|s| s.phase).collect();
    let expected: Vec<u32> =
        [PokePhase::Approach, PokePhase::Descend, PokePhase::Push, PokePhase::Retract, PokePhase::Done]
            .iter()
            .map(|p| p.code())
            .collect();
    assert_eq!(phases, expected);
    std::thread::sleep(Duration::from_millis(300));
    let after = latest_truth(&truth);
    let dx = after.object_pose[0] - x;
    let dy = after.object_pose[1] - y;
    let dth = (after.object_pose[2] - before.object_pose[2]).to_degrees();
    println!("{{\"test\":\"poke_into\",\"dx_mm\":{:.2},\"dy_mm\":{:.2},\"dheading_deg\":{:.2}}}", dx * 1e3, dy * 1e3, dth);
    // About 3 cm of push after contact (less the kinematic error of the PA-10's "true" arm).
    assert!(dx > 0.015 && dx < 0.04, "object moved {dx} m along the push");
    assert!(dy.abs() < 0.01, "object drifted {dy} m sideways");

    // A poke pointing away from the object, starting just outside its -x face: no motion.
    let x2 = after.object_pose[0];
    let away = PokeRequest {
        poke_id: 2,
        start: [x2 - 0.045 - 0.008, after.object_pose[1]],
        direction: [-1.0, 0.0],
        ..into
    };
    poke_and_wait(&n, away);
    std::thread::sleep(Duration::from_millis(300));
    let last = latest_truth(&truth);
    let moved = ((last.object_pose[0] - x2).powi(2) + (last.object_pose[1] - after.object_pose[1]).powi(2)).sqrt();
    println!("{{\"test\":\"poke_away\",\"moved_mm\":{:.3}}}", moved * 1e3);
    assert!(moved < 0.001, "a poke pointing away moved the object {moved} m");

    // The first poke again, its push cut once the object has moved 5 mm:
    // every phase still runs, the push is shorter and the object moves less.
    let [x3, y3, _] = last.object_pose;
    let cut = PokeRequest { poke_id: 3, start: [x3 - 0.045 - 0.005 - 0.02, y3], ..into };
    let mut at_cut = 0.0;
    let cut_status = poke_and_wait_cut(&n, cut, || {
        let mut g = None;
        while let Ok(Some(s)) = truth.receive() {
            g = Some(*s.payload());
        }
        at_cut = g.map_or(at_cut, |g| g.object_pose[0] - x3);
        at_cut > 0.005
    });
    assert_eq!(cut_status.iter().map(|s| s.phase).collect::<Vec<_>>(), expected);
    std::thread::sleep(Duration::from_millis(300));
    let end = latest_truth(&truth);
    let moved_cut = (end.object_pose[0] - x3).hypot(end.object_pose[1] - y3);
    assert!(moved_cut >= 0.005, "the push touched the object before the cut: {moved_cut} m");
    let push_s = |st: &[PokeStatus]| {
        let done = st.last().unwrap();
        (done.push_end_ns - done.push_start_ns) as f64 * 1e-9
    };
    let (full_s, cut_s) = (push_s(&into_status), push_s(&cut_status));
    println!("{{\"test\":\"poke_cut\",\"push_s\":{cut_s:.3},\"uncut_push_s\":{full_s:.3},\"moved_mm\":{:.2},\"uncut_moved_mm\":{:.2}}}", moved_cut * 1e3, dx * 1e3);
    assert!(cut_s < 0.8 * full_s, "cut push {cut_s} s, uncut {full_s} s");
    assert!(moved_cut < 0.5 * dx, "the cut poke moved the object {moved_cut} m, the uncut one {dx} m");
    // It retracted from where it was cut, not from the push's end.
    let retract = cut_status.iter().find(|s| s.phase == PokePhase::Retract.code()).unwrap();
    let end_x = cut.start[0] + cut.push_length;
    assert!(retract.pusher[0] < end_x - 0.01, "retracting at x = {} m, the push ends at {end_x} m", retract.pusher[0]);
}
