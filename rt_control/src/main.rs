//! `rt_control`: the 1 kHz velocity task controller process.
//!
//! Two threads:
//! - the real-time thread owns its node and ports, its clock (absolute
//!   `clock_nanosleep` in realtime mode; the hardware's tick in lockstep) and
//!   fixed-size state; per cycle it reads the latest joint state and writes
//!   one joint command;
//! - the I/O thread serves pusher goals, publishes the heartbeat and prints the
//!   real-time thread's log records.
//!
//! They talk through bounded lock-free queues (crossbeam `ArrayQueue`): the
//! real-time thread only ever `push`es with a drop counter and `pop`s.

mod rt_loop;

use crossbeam::queue::ArrayQueue;
use poke_runtime::process::{self, Args, HeartbeatPublisher};
use poke_contract::*;
use poke_description::RobotDescription;
use rt_loop::{LogRecord, RtConfig, Shared};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

const USAGE: &str = "\
rt_control: the 1 kHz velocity task controller

usage: rt_control [--lockstep | --realtime] [options]

  --domain NAME        iceoryx2 domain (default: default)
  --robot NAME|FILE    robot description: robots/NAME.toml or a path (default: hoap3)
  --data DIR           directory with robots/ (default: the checkout)
  --lockstep           one cycle per joint state from the hardware (default)
  --realtime           own 1 kHz clock (absolute clock_nanosleep)
  --latency-report F   realtime mode: write the wake-up latency histogram summary (JSON) to F on exit
  --no-visual-servoing ignore perception's pusher estimate (kinematics only)
  --joint-error-estimate  add to the marker's offset what it misses at the
                       tip, from the arm's kinematic error identified from
                       the vision samples: for a camera calibrated in the
                       true frame (e.g. while the arm matched its model) and
                       an arm that drifted since. A robot-driven calibration
                       absorbs the error into its frame; the estimate then
                       fits what is left of it and does not help
";

fn main() -> ExitCode {
    process::process_main("rt_control", USAGE, parse, run)
}

fn parse(argv: Vec<String>) -> Result<RtConfig, String> {
    let mut a = Args::parse(argv, &["--lockstep", "--realtime", "--no-visual-servoing", "--joint-error-estimate"]).map_err(|e| e.to_string())?;
    let domain = a.domain().map_err(|e| e.to_string())?;
    let lockstep_flag = a.flag("--lockstep");
    let realtime = a.flag("--realtime");
    if lockstep_flag && realtime {
        return Err("--lockstep and --realtime exclude each other".into());
    }
    let data = process::data_root(a.value("--data"));
    let robot_path = process::data_file(&data, "robots", &a.value("--robot").unwrap_or_else(|| "hoap3".into()));
    let latency_report = a.value("--latency-report").map(Into::into);
    let visual_servoing = !a.flag("--no-visual-servoing");
    let joint_error_estimate = a.flag("--joint-error-estimate");
    a.finish().map_err(|e| e.to_string())?;
    let description = RobotDescription::load(&robot_path).map_err(|e| e.to_string())?;
    Ok(RtConfig { domain, lockstep: !realtime, description, latency_report, visual_servoing, joint_error_estimate })
}

fn run(config: RtConfig) -> Result<(), String> {
    let goals = Arc::new(ArrayQueue::<PusherGoal>::new(8));
    let pokes = Arc::new(ArrayQueue::<PokeRequest>::new(4));
    let log = Arc::new(ArrayQueue::<LogRecord>::new(256));
    let shared = Arc::new(Shared::default());

    let rt = {
        let (config, goals, pokes, log, shared) =
            (config.clone(), goals.clone(), pokes.clone(), log.clone(), shared.clone());
        std::thread::Builder::new()
            .name("rt_control.rt".into())
            .spawn(move || {
                let result = rt_loop::run(&config, &goals, &pokes, &log, &shared);
                shared.stopped.store(true, Ordering::SeqCst);
                result
            })
            .map_err(|e| format!("cannot start the real-time thread: {e}"))?
    };

    let io_result = io_loop(&config, &goals, &pokes, &log, &shared);
    if io_result.is_err() {
        process::request_termination();
    }
    let rt_result = rt.join().map_err(|_| "the real-time thread panicked".to_string())?;
    drain_log(&log);
    rt_result?;
    io_result
}

fn io_loop(
    config: &RtConfig,
    goals: &ArrayQueue<PusherGoal>,
    pokes: &ArrayQueue<PokeRequest>,
    log: &ArrayQueue<LogRecord>,
    shared: &Shared,
) -> Result<(), String> {
    let node = create_node(&config.domain, "rt_control.io").map_err(|e| e.to_string())?;
    let mut heartbeat =
        HeartbeatPublisher::new(&node, ProcessKind::RtControl).map_err(|e| e.to_string())?;
    heartbeat.set_state(ProcessState::Starting, "creating ports");
    let server = pusher_goal(&node)
        .map_err(|e| e.to_string())?
        .server_builder()
        .create()
        .map_err(|e| format!("cannot create the {PUSHER_GOAL} server: {e:?}"))?;
    let poke_server = poke(&node)
        .map_err(|e| e.to_string())?
        .server_builder()
        .create()
        .map_err(|e| format!("cannot create the {POKE} server: {e:?}"))?;
    // Realtime only (in lockstep the loop reads cuts itself).
    let cuts = if config.lockstep { None } else { Some(rt_loop::cut_subscriber(&node)?) };
    let mut ready_sent = false;
    while !process::termination_requested() && !shared.stopped.load(Ordering::SeqCst) {
        if !ready_sent && shared.ready.load(Ordering::SeqCst) {
            heartbeat.set_state(
                ProcessState::Ready,
                &format!("{} {}", config.description.name, if config.lockstep { "lockstep" } else { "realtime" }),
            );
            eprintln!(
                "rt_control: ready: robot {} ({} joints, {} tool(s)), {} mode, domain {}",
                config.description.name,
                config.description.joints.len(),
                config.description.tools.len(),
                if config.lockstep { "lockstep" } else { "realtime" },
                config.domain
            );
            ready_sent = true;
        }
        while let Ok(Some(request)) = server.receive() {
            let goal = *request.payload();
            let reply = match rt_control::validate_goal(&config.description, &goal) {
                Err(rejection) => {
                    eprintln!("rt_control: goal {} rejected: {rejection}", goal.goal_id);
                    rejection.to_reply(goal.goal_id)
                }
                Ok(()) => match goals.push(goal) {
                    Ok(()) => GoalReply { goal_id: goal.goal_id, accepted: 1, ..GoalReply::default() },
                    Err(_) => GoalReply {
                        goal_id: goal.goal_id,
                        accepted: 0,
                        reason: GoalRejection::Busy.code(),
                        ..GoalReply::default()
                    },
                },
            };
            if reply.reason == GoalRejection::Busy.code() {
                eprintln!("rt_control: goal {} rejected: the goal queue is full", goal.goal_id);
            }
            let _ = request.send_copy(reply);
        }
        while let Ok(Some(request)) = poke_server.receive() {
            let req = *request.payload();
            let reply = match rt_control::validate_poke(&config.description, &req) {
                Err(e) => {
                    eprintln!("rt_control: poke {} rejected: {e}", req.poke_id);
                    e.to_reply(req.poke_id)
                }
                Ok(()) => match pokes.push(req) {
                    Ok(()) => PokeReply { poke_id: req.poke_id, accepted: 1, ..PokeReply::default() },
                    Err(_) => PokeReply { poke_id: req.poke_id, reason: PokeRejection::Busy.code(), ..PokeReply::default() },
                },
            };
            let _ = request.send_copy(reply);
        }
        while let Some(Ok(Some(cut))) = cuts.as_ref().map(|c| c.receive()) {
            // Taken by the loop on its next tick (`Shared::cut_poke`);
            // `poke_id` u64::MAX wraps to "none" and cannot be cut.
            shared.cut_poke.store(cut.payload().poke_id.wrapping_add(1), Ordering::Relaxed);
        }
        drain_log(log);
        heartbeat.set_counters(shared.robot_time_ns.load(Ordering::Relaxed), &shared.counters());
        heartbeat.tick();
        std::thread::sleep(Duration::from_millis(2));
    }
    heartbeat.set_state(ProcessState::Stopping, "terminated");
    Ok(())
}

fn drain_log(log: &ArrayQueue<LogRecord>) {
    while let Some(record) = log.pop() {
        eprintln!("rt_control: {record}");
    }
}
