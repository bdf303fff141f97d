//! The I/O thread of rt_control: serves pusher goals and pokes over
//! request-response (validated here, queued to the real-time thread),
//! takes poke cuts in realtime mode, publishes the heartbeat and prints the
//! real-time thread's events.

use crate::rt_thread::cut_subscriber;
use crate::shared::{health, Shared};
use crate::RtConfig;
use anyhow::{anyhow, Result};
use iceoryx2::node::Node;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use poke_contract::*;
use poke_runtime::process::{self, HeartbeatPublisher};
use poke_runtime::timing_statistics::{TimingAggregator, TimingPublisher};
use std::sync::atomic::Ordering;
use std::time::Duration;

/// The I/O thread's servers.
struct IoPorts {
    goal_server: Server<Ipc, PusherGoal, (), GoalReply, ()>,
    poke_server: Server<Ipc, PokeRequest, (), PokeReply, ()>,
    /// Realtime only (in lockstep the real-time thread reads cuts itself).
    cuts: Option<Subscriber<Ipc, PokeCut, ()>>,
}

impl IoPorts {
    fn create(node: &Node<Ipc>, lockstep: bool) -> Result<Self> {
        Ok(IoPorts {
            goal_server: pusher_goal(node)?
                .server_builder()
                .create()
                .map_err(|e| anyhow!("cannot create the {PUSHER_GOAL} server: {e:?}"))?,
            poke_server: poke(node)?
                .server_builder()
                .create()
                .map_err(|e| anyhow!("cannot create the {POKE} server: {e:?}"))?,
            cuts: if lockstep { None } else { Some(cut_subscriber(node)?) },
        })
    }
}

/// The mode word of the heartbeat and the log.
fn mode_name(config: &RtConfig) -> &'static str {
    if config.lockstep {
        "lockstep"
    } else {
        "realtime"
    }
}

/// Runs the I/O thread until termination or the real-time thread's end.
pub fn run(config: &RtConfig, shared: &Shared) -> Result<()> {
    let node = create_node(&config.domain, "rt_control.io")?;
    let mut heartbeat = HeartbeatPublisher::new(&node, ProcessKind::RtControl)?;
    heartbeat.set_state(ProcessState::Starting, "creating ports");
    let ports = IoPorts::create(&node, config.lockstep)?;
    // Realtime: the cycle's timing samples, aggregated here, off the loop.
    let mut timing = if config.lockstep { None } else { Some((TimingAggregator::new(3), TimingPublisher::new(&node, ProcessKind::RtControl)?)) };
    let mut ready_sent = false;
    while !process::termination_requested() && !shared.stopped.load(Ordering::SeqCst) {
        if !ready_sent && shared.ready.load(Ordering::SeqCst) {
            heartbeat.set_state(ProcessState::Ready, &format!("{} {}", config.description.name, mode_name(config)));
            eprintln!(
                "rt_control: ready: robot {} ({} joints, {} tool(s)), {} mode, domain {}",
                config.description.name,
                config.description.joints.len(),
                config.description.tools.len(),
                mode_name(config),
                config.domain
            );
            ready_sent = true;
        }
        if ready_sent {
            update_heartbeat(config, shared, &mut heartbeat);
        }
        serve_goals(config, &ports, shared);
        serve_pokes(config, &ports, shared);
        while let Some(Ok(Some(cut))) = ports.cuts.as_ref().map(|c| c.receive()) {
            // Taken by the loop on its next tick (`Shared::cut_poke`);
            // `poke_id` u64::MAX wraps to "none" and cannot be cut.
            shared.cut_poke.store(cut.payload().poke_id.wrapping_add(1), Ordering::Relaxed);
        }
        shared.drain_events();
        if let Some((aggregator, publisher)) = timing.as_mut() {
            aggregator.drain(&shared.timing);
            publisher.tick(|| aggregator.statistics(shared.scheduling(), shared.timing.dropped()));
        }
        heartbeat.set_counters(shared.robot_time_ns.load(Ordering::Relaxed), &shared.counters());
        heartbeat.tick();
        std::thread::sleep(Duration::from_millis(2));
    }
    if let Some((aggregator, publisher)) = timing.as_mut() {
        aggregator.drain(&shared.timing);
        publisher.send(aggregator.statistics(shared.scheduling(), shared.timing.dropped()));
    }
    heartbeat.set_state(ProcessState::Stopping, "terminated");
    Ok(())
}

/// True while the cycle sees the hardware's state stale or unusable.
fn hardware_faulted(shared: &Shared) -> bool {
    shared.health.load(Ordering::Relaxed) == health::FAULT
}

/// What is wrong with the hardware, for the log and the heartbeat.
fn fault_text(config: &RtConfig, shared: &Shared) -> String {
    let bits = shared.fault_bits.load(Ordering::Relaxed);
    if bits & controller_faults::OVERRUN != 0 {
        return format!("overrun hold: {} consecutive late cycles (fault bits {bits:#x})", config.description.control.overrun_hold_cycles);
    }
    let what = if bits & controller_faults::STALE_STATE != 0 {
        "stale joint state"
    } else if bits & controller_faults::JOINT_COUNT != 0 {
        "joint state with a wrong joint count"
    } else {
        "joint state with a non-finite value"
    };
    format!("hardware fault: {what} (fault bits {bits:#x})")
}

/// The heartbeat's state: `Fault` while the hardware is faulted, else
/// `Ready` with the robot, the mode and the hardware's flags.
fn update_heartbeat(config: &RtConfig, shared: &Shared, heartbeat: &mut HeartbeatPublisher) {
    if hardware_faulted(shared) {
        heartbeat.set_state(ProcessState::Fault, &fault_text(config, shared));
        return;
    }
    let flags = shared.hardware_flags.load(Ordering::Relaxed);
    let rejected = shared.hardware_rejected.load(Ordering::Relaxed);
    let mut detail = format!("{} {}", config.description.name, mode_name(config));
    if flags != 0 || rejected != 0 {
        detail += &format!("; hardware flags {flags:#x}, {rejected} command(s) rejected");
    }
    heartbeat.set_state(ProcessState::Ready, &detail);
}

/// Answers every pending goal request: rejected if invalid, while the
/// hardware is faulted (`fault`) or if the queue is full, else queued to the
/// real-time thread.
fn serve_goals(config: &RtConfig, ports: &IoPorts, shared: &Shared) {
    while let Ok(Some(request)) = ports.goal_server.receive() {
        let goal = *request.payload();
        let reply = match rt_control::validate_goal(&config.description, &goal) {
            Err(rejection) => {
                eprintln!("rt_control: goal {} rejected: {rejection}", goal.goal_id);
                rejection.to_reply(goal.goal_id)
            }
            Ok(()) if hardware_faulted(shared) => {
                eprintln!("rt_control: goal {} rejected: {}", goal.goal_id, fault_text(config, shared));
                GoalReply { goal_id: goal.goal_id, accepted: 0, reason: GoalRejection::Fault.code(), ..GoalReply::default() }
            }
            Ok(()) => match shared.goals.push(goal) {
                Ok(()) => GoalReply { goal_id: goal.goal_id, accepted: 1, ..GoalReply::default() },
                Err(_) => {
                    eprintln!("rt_control: goal {} rejected: the goal queue is full", goal.goal_id);
                    GoalReply { goal_id: goal.goal_id, accepted: 0, reason: GoalRejection::Busy.code(), ..GoalReply::default() }
                }
            },
        };
        let _ = request.send_copy(reply);
    }
}

/// Answers every pending poke request, as [`serve_goals`].
fn serve_pokes(config: &RtConfig, ports: &IoPorts, shared: &Shared) {
    while let Ok(Some(request)) = ports.poke_server.receive() {
        let req = *request.payload();
        let reply = match rt_control::validate_poke(&config.description, &req) {
            Err(e) => {
                eprintln!("rt_control: poke {} rejected: {e}", req.poke_id);
                e.to_reply(req.poke_id)
            }
            Ok(()) if hardware_faulted(shared) => {
                eprintln!("rt_control: poke {} rejected: {}", req.poke_id, fault_text(config, shared));
                PokeReply { poke_id: req.poke_id, reason: PokeRejection::Fault.code(), ..PokeReply::default() }
            }
            Ok(()) => match shared.pokes.push(req) {
                Ok(()) => PokeReply { poke_id: req.poke_id, accepted: 1, ..PokeReply::default() },
                Err(_) => PokeReply { poke_id: req.poke_id, reason: PokeRejection::Busy.code(), ..PokeReply::default() },
            },
        };
        let _ = request.send_copy(reply);
    }
}
