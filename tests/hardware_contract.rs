//! The hardware conformance suite (`common/hardware_conformance.rs`) run
//! against each implementation of the hardware, one module each:
//!
//! - `configured`: the command line in `POKE_HARDWARE_CMD` (robot
//!   `POKE_HARDWARE_ROBOT`), by default sim_robot in realtime with the PA-10;
//! - `template_bridge`: the bridge template (`bridges/template`);
//! - `python_bridge`: the Python example bridge (`bridges/python/bridge.py`,
//!   in the venv `common::python` makes; SCHED_FIFO priority 30),
//!
//! and a system test of the real rt_control against the template bridge.
//! Run a bridge of your own through the suite with e.g.
//! `POKE_HARDWARE_CMD="PROGRAM ARGS" cargo test --test hardware_contract configured`.

mod common;

use common::hardware_conformance::{exclusive, HardwareCommand, Rig};
use common::*;
use poke_contract::*;
use poke_runtime::client::ControllerClient;
use std::time::{Duration, Instant};

conformance_tests!(configured, suite::HardwareCommand::from_env());
conformance_tests!(template_bridge, suite::HardwareCommand::binary("template_bridge", &[]));
conformance_tests!(python_bridge, super::common::python::hardware_command());

/// The real rt_control, in realtime, drives the template bridge: it gets
/// ready, and a goal sent to it is reached.
#[test]
fn rt_control_reaches_a_goal_on_the_template_bridge() {
    let _one = exclusive();
    // The PA-10 with a stale-state limit of 50 ms (the robot file's
    // `servo.stale_state_ticks`): the bridge runs at normal priority, and on
    // a loaded machine a 10 ms gap would abort the goal.
    let text = std::fs::read_to_string(data_dir().join("robots/pa10.toml")).unwrap();
    assert!(text.contains("stale_state_ticks = 10"), "robots/pa10.toml sets servo.stale_state_ticks = 10");
    let robot = std::env::temp_dir().join(format!("poke-test-pa10-stale50-{}.toml", std::process::id()));
    std::fs::write(&robot, text.replace("stale_state_ticks = 10", "stale_state_ticks = 50")).unwrap();
    let mut spec = HardwareCommand::binary("template_bridge", &[]);
    spec.robot = robot.to_string_lossy().into_owned();
    assert_eq!(spec.description().servo.stale_state_ticks, 50);
    let rig = Rig::start(&spec, "rt_on_template");
    let mut rt = Proc::start_in(&rig.domain, "rt_control", &["--realtime", "--robot", &spec.robot]);
    wait_ready(&rig.node, &[ProcessKind::RtControl], &mut [&mut rt], Duration::from_secs(20));
    let mut client = ControllerClient::new(&rig.node).unwrap();
    let point = PARK_POINT;
    let goal_id = send_park_goal(&mut client);
    let status = client
        .wait_goal(goal_id, Duration::from_secs(20), |_| {})
        .unwrap_or_else(|e| panic!("goal {goal_id} to {point:?}: {e}; rt_control log:\n{}", rt.log_text()));
    let tip = status.pusher_nominal;
    let err = ((tip[0] - point[0]).powi(2) + (tip[1] - point[1]).powi(2) + (tip[2] - point[2]).powi(2)).sqrt();
    assert!(err < 2e-3, "goal done with the tip at {tip:?}, {err} m from {point:?}");
    println!("{{\"test\":\"rt_control_on_template_bridge\",\"final_error_m\":{err:.6}}}");
    let _ = std::fs::remove_file(&robot);
}

/// One-off measurement (not a test; run with `--ignored --nocapture`): the
/// hardware stops (SIGSTOP) while rt_control runs in realtime; how long
/// until rt_control's status shows the stale fault, a goal is rejected
/// with `fault`, and its heartbeat says `fault`. One JSON line per hardware.
#[test]
#[ignore = "benchmark: time from the hardware stopping to the stale fault, the rejected goal and the fault heartbeat"]
fn stale_fault_timing_after_the_hardware_stops() {
    let _one = exclusive();
    for spec in [HardwareCommand::from_env(), HardwareCommand::binary("template_bridge", &[])] {
        let rig = Rig::start(&spec, "stale_timing");
        let mut rt = Proc::start_in(&rig.domain, "rt_control", &["--realtime", "--robot", &spec.robot]);
        wait_ready(&rig.node, &[ProcessKind::RtControl], &mut [&mut rt], Duration::from_secs(20));
        let mut client = ControllerClient::new(&rig.node).unwrap();
        let hb = heartbeat(&rig.node).unwrap().subscriber_builder().create().unwrap();
        std::thread::sleep(Duration::from_millis(500));
        client.latest_status();
        while let Ok(Some(_)) = hb.receive() {}
        let stopped_ns = poke_runtime::time::monotonic_ns();
        rig.hw.signal(libc::SIGSTOP);
        let (mut status_ms, mut reject_ms, mut heartbeat_ms) = (None, None, None);
        let start = Instant::now();
        let ms = || (poke_runtime::time::monotonic_ns() - stopped_ns) as f64 / 1e6;
        while (status_ms.is_none() || reject_ms.is_none() || heartbeat_ms.is_none()) && start.elapsed() < Duration::from_secs(5) {
            client.poll_status(|s| {
                if status_ms.is_none() && s.faults & controller_faults::STALE_STATE != 0 {
                    status_ms = Some(ms());
                }
            });
            while let Ok(Some(h)) = hb.receive() {
                if heartbeat_ms.is_none() && h.process == ProcessKind::RtControl.code() && h.state == ProcessState::Fault.code() {
                    heartbeat_ms = Some(ms());
                }
            }
            if reject_ms.is_none() {
                let mut goal = PusherGoal { goal_id: client.new_goal_id(), kind: GoalKind::Hold.code(), axis: [0.0, 0.0, 1.0], ..PusherGoal::default() };
                goal.n_points = 0;
                if let Err(poke_runtime::client::ClientError::Rejected(r)) = client.send_goal(&goal, Duration::from_secs(1)) {
                    if r.reason == GoalRejection::Fault.code() {
                        reject_ms = Some(ms());
                    }
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        rig.hw.signal(libc::SIGCONT);
        let f = |v: Option<f64>| v.map(|v| format!("{v:.1}")).unwrap_or("null".into());
        println!(
            "{{\"bench\":\"stale_fault_timing\",\"hardware\":\"{}\",\"stale_state_ticks\":{},\"status_fault_ms\":{},\"goal_rejected_fault_ms\":{},\"heartbeat_fault_ms\":{}}}",
            spec.name,
            spec.description().servo.stale_state_ticks,
            f(status_ms),
            f(reject_ms),
            f(heartbeat_ms)
        );
    }
}
