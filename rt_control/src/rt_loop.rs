//! The real-time thread of rt_control: ports, clock and the control cycle.
//!
//! Everything the cycle touches is allocated before the loop starts: the
//! ports, the kinematic chains, the controller and the trajectory (fixed-size).
//! The cycle does not allocate, lock, log or block, except for its one wait:
//! the absolute-deadline sleep in realtime mode or the hardware's "joint state
//! ready" event in lockstep mode.

use crossbeam::queue::ArrayQueue;
use nalgebra::Vector3;
use poke_runtime::process;
use poke_runtime::time::{monotonic_ns, LatencyHistogram, PeriodicClock};
use poke_contract::*;
use poke_description::RobotDescription;
use poke_kinematics::{JointErrorConfig, JointErrorEstimate, JointVector, KinematicChain, PolylineTrajectory, TaskController, TaskTarget};
use rt_control::PokeExecutor;
use std::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// What the real-time thread is configured with.
#[derive(Clone)]
pub struct RtConfig {
    pub domain: Domain,
    pub lockstep: bool,
    pub description: RobotDescription,
    pub latency_report: Option<PathBuf>,
    /// Use perception's pusher estimate in the position task.
    pub visual_servoing: bool,
    /// Add to it what the marker offset misses at the tip, from the arm's
    /// kinematic error identified from the vision samples
    /// ([`crate::JointErrorEstimate`]); for a calibration in the true frame.
    pub joint_error_estimate: bool,
}

/// State shared between the threads: atomics only.
#[derive(Default)]
pub struct Shared {
    pub ready: AtomicBool,
    pub stopped: AtomicBool,
    pub robot_time_ns: AtomicU64,
    pub cycles: AtomicU64,
    pub overruns: AtomicU64,
    pub goals_started: AtomicU64,
    pub goals_done: AtomicU64,
    pub faults: AtomicU64,
    pub dropped_log: AtomicU64,
    pub max_latency_ns: AtomicU64,
    /// Realtime mode: `poke_id + 1` of the latest `PokeCut` the I/O thread
    /// received and the loop has not taken (0: none). (In lockstep the loop
    /// reads the cut topic itself.)
    pub cut_poke: AtomicU64,
}

impl Shared {
    /// Heartbeat counters, in the order CONTRACT.md lists them.
    pub fn counters(&self) -> [u64; 7] {
        [
            self.cycles.load(Ordering::Relaxed),
            self.overruns.load(Ordering::Relaxed),
            self.goals_started.load(Ordering::Relaxed),
            self.goals_done.load(Ordering::Relaxed),
            self.faults.load(Ordering::Relaxed),
            self.dropped_log.load(Ordering::Relaxed),
            self.max_latency_ns.load(Ordering::Relaxed),
        ]
    }
}

/// A log record from the real-time thread: fixed size, no strings.
#[derive(Debug, Clone, Copy)]
pub enum LogRecord {
    GoalStarted { goal_id: u64, tick: u64, points: u32 },
    GoalDone { goal_id: u64, tick: u64, rms_error_m: f64 },
    GoalPreempted { goal_id: u64, tick: u64 },
    PokePhase { poke_id: u64, tick: u64, phase: u32 },
    Fault { tick: u64, faults: u32 },
    FaultCleared { tick: u64 },
}

impl fmt::Display for LogRecord {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            LogRecord::GoalStarted { goal_id, tick, points } => {
                write!(f, "tick {tick}: goal {goal_id} started ({points} points)")
            }
            LogRecord::GoalDone { goal_id, tick, rms_error_m } => write!(
                f,
                "tick {tick}: goal {goal_id} done, RMS tracking error {:.3} mm",
                rms_error_m * 1e3
            ),
            LogRecord::GoalPreempted { goal_id, tick } => {
                write!(f, "tick {tick}: goal {goal_id} preempted by a new goal")
            }
            LogRecord::PokePhase { poke_id, tick, phase } => write!(
                f,
                "tick {tick}: poke {poke_id} {:?}",
                PokePhase::from_code(phase).unwrap_or(PokePhase::Aborted)
            ),
            LogRecord::Fault { tick, faults } => write!(f, "tick {tick}: fault bits {faults:#x}"),
            LogRecord::FaultCleared { tick } => write!(f, "tick {tick}: faults cleared"),
        }
    }
}

fn push_log(log: &ArrayQueue<LogRecord>, shared: &Shared, record: LogRecord) {
    if log.push(record).is_err() {
        shared.dropped_log.fetch_add(1, Ordering::Relaxed);
    }
}

/// Ticks without a new joint state after which the state counts as stale.
const STALE_TICKS: u64 = 10;
/// Lockstep: wall time after our last command before a re-announced state
/// is answered again, ns (the hardware re-announces after 100 ms).
const RESEND_AFTER_NS: u64 = 50_000_000;
/// Status period, ticks.
const STATUS_PERIOD: u64 = 10;
/// Largest vision offset the filter follows, m (longer measurements are clamped to it).
const VISION_OFFSET_MAX: f64 = 0.03;

/// A subscriber to `PokeCut`s: the loop's in lockstep, the I/O thread's in
/// realtime.
pub fn cut_subscriber(node: &iceoryx2::node::Node<Ipc>) -> Result<iceoryx2::port::subscriber::Subscriber<Ipc, PokeCut, ()>, String> {
    poke_cut(node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("cannot subscribe to {POKE_CUT}: {e:?}"))
}

/// `v`, shortened to length `max` if longer.
fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

struct Goal {
    id: u64,
    tool: usize,
    trajectory: PolylineTrajectory,
    axis: Vector3<f64>,
    start_tick: u64,
    sum_sq_error: f64,
    samples: u64,
}

pub fn run(
    config: &RtConfig,
    goals: &ArrayQueue<PusherGoal>,
    pokes: &ArrayQueue<PokeRequest>,
    log: &ArrayQueue<LogRecord>,
    shared: &Shared,
) -> Result<(), String> {
    let desc = &config.description;
    let n = desc.joints.len();
    let mut chains: heapless::Vec<KinematicChain, 4> = heapless::Vec::new();
    for tool in 0..desc.tools.len().min(4) {
        let chain = KinematicChain::nominal(desc, tool).map_err(|e| e.to_string())?;
        let _ = chains.push(chain);
    }
    let mut controllers: heapless::Vec<TaskController, 4> = heapless::Vec::new();
    for chain in chains.iter() {
        let controller = TaskController::new(desc, *chain).map_err(|e| e.to_string())?;
        let _ = controllers.push(controller);
    }

    let node = create_node(&config.domain, "rt_control").map_err(|e| e.to_string())?;
    let state_sub = joint_state(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("cannot subscribe to {JOINT_STATE}: {e:?}"))?;
    let state_ready = joint_state_ready(&node)
        .map_err(|e| e.to_string())?
        .listener_builder()
        .create()
        .map_err(|e| format!("cannot listen on {JOINT_STATE_READY}: {e:?}"))?;
    let command_pub = joint_command(&node)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("cannot publish {JOINT_COMMAND}: {e:?}"))?;
    let command_ready = joint_command_ready(&node)
        .map_err(|e| e.to_string())?
        .notifier_builder()
        .create()
        .map_err(|e| format!("cannot notify {JOINT_COMMAND_READY}: {e:?}"))?;
    let status_pub = controller_status(&node)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("cannot publish {CONTROLLER_STATUS}: {e:?}"))?;
    let poke_status_pub = poke_status(&node)
        .map_err(|e| e.to_string())?
        .publisher_builder()
        .create()
        .map_err(|e| format!("cannot publish {POKE_STATUS}: {e:?}"))?;
    let pusher_sub = pusher_estimate(&node)
        .map_err(|e| e.to_string())?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("cannot subscribe to {PUSHER_ESTIMATE}: {e:?}"))?;
    // Lockstep: cuts are read here, not by the I/O thread, so that a cut sent
    // while the simulator is parked at tick k is taken at tick k + 1 in
    // every run. Realtime: by the I/O thread (each new client's publisher is
    // connected there, not in the 1 kHz loop).
    let cut_sub = if config.lockstep { Some(cut_subscriber(&node)?) } else { None };
    let status_ready = controller_status_ready(&node)
        .map_err(|e| e.to_string())?
        .notifier_builder()
        .create()
        .map_err(|e| format!("cannot notify {CONTROLLER_STATUS_READY}: {e:?}"))?;
    shared.ready.store(true, Ordering::SeqCst);

    let mut clock = PeriodicClock::new(TICK_NS);
    let mut histogram = LatencyHistogram::default();
    let mut period_max_latency = 0u64;

    let mut latest: Option<JointState> = None;
    let mut last_state_tick = 0u64;
    let mut cycles_since_state = 0u64;
    let mut command_seq = 0u64;
    let mut last_command: Option<JointCommand> = None;
    let mut last_command_wall_ns = 0u64;
    let mut status_seq = 0u64;
    let mut mode = ControllerMode::Starting;
    let mut goal: Option<Goal> = None;
    let mut last_goal_id = 0u64;
    let mut goal_state = GoalState::None;
    let mut hold_tool = 0usize;
    let mut hold_position = Vector3::zeros();
    let mut hold_axis = Vector3::new(0.0, 0.0, 1.0);
    let mut faults_period = 0u32;
    let mut faulted = false;
    let mut status_due = false;
    // Visual servoing: nominal tips and joint angles of the last ticks
    // (robot time, tool, tip, q), to pair a camera estimate with the arm at
    // its exposure time.
    const RING: usize = 512;
    let mut tip_ring = [(u64::MAX, usize::MAX, Vector3::<f64>::zeros(), JointVector::zeros()); RING];
    let mut vision_offset = Vector3::<f64>::zeros();
    // The arm's error (one for every tool: the joints are shared) and what
    // the marker offset misses at the tip, updated with each vision sample.
    let mut joint_errors = JointErrorEstimate::new(JointErrorConfig::default());
    let mut unseen = Vector3::<f64>::zeros();
    let mut vision_until_ns = 0u64;
    let mut vision_tool = usize::MAX;
    let mut poke: Option<PokeExecutor> = None;
    let mut poke_seq = 0u64;
    let travel_speed = desc.control.travel_speed;
    // `t_ns` is the robot time of tick `now_tick`; the push bounds are
    // converted with it, so they are on the same clock in both modes.
    let mut publish_poke = |ex: &PokeExecutor, phase: PokePhase, reason: PokeRejection, t_ns: u64, now_tick: u64, tip: Vector3<f64>| {
        let (a, b) = ex.push_ticks();
        let to_ns = |tick: u64| if tick == 0 { 0 } else { t_ns.saturating_sub(now_tick.saturating_sub(tick) * TICK_NS) };
        let _ = poke_status_pub.send_copy(PokeStatus {
            stamp: Stamp { t_ns, seq: poke_seq },
            poke_id: ex.request().poke_id,
            phase: phase.code(),
            reason: reason.code(),
            push_start_ns: to_ns(a),
            push_end_ns: to_ns(b),
            pusher: [tip.x, tip.y, tip.z],
        });
        poke_seq += 1;
    };

    while !process::termination_requested() {
        // 1. Wait for this cycle.
        let mut fresh = false;
        if config.lockstep {
            // Driven by the hardware's tick: wait for its "state ready" event.
            // The 100 ms timeout only serves to notice termination.
            if !state_sub.has_samples().unwrap_or(false) {
                match state_ready.timed_wait(|_| {}, Duration::from_millis(100)) {
                    Ok(_) => {}
                    Err(e) => return Err(format!("waiting for joint state failed: {e:?}")),
                }
            }
        } else {
            let wake = clock.wait();
            histogram.record(wake.latency_ns);
            period_max_latency = period_max_latency.max(wake.latency_ns);
            if wake.overruns > 0 {
                shared.overruns.fetch_add(wake.overruns, Ordering::Relaxed);
            }
        }
        while let Ok(Some(sample)) = state_sub.receive() {
            latest = Some(*sample.payload());
            fresh = true;
        }
        let Some(state) = latest else { continue };
        if config.lockstep && !fresh {
            // The hardware re-announced a state we already answered (it does
            // after 100 ms without a command): our command may have been sent
            // before its subscriber connected, so send it again (same tick;
            // the hardware ignores duplicates). A wake-up soon after the
            // command is the state's own event, left pending when the state
            // was taken before the wait: nothing to resend.
            if let Some(cmd) = last_command {
                if monotonic_ns().saturating_sub(last_command_wall_ns) > RESEND_AFTER_NS {
                    let _ = command_pub.send_copy(cmd);
                    let _ = command_ready.notify();
                    last_command_wall_ns = monotonic_ns();
                }
            }
            continue;
        }
        if fresh && state.tick != last_state_tick {
            cycles_since_state = 0;
        } else {
            cycles_since_state += 1;
        }
        last_state_tick = state.tick;
        shared.cycles.fetch_add(1, Ordering::Relaxed);
        shared.robot_time_ns.store(state.stamp.t_ns, Ordering::Relaxed);

        // 2. Check the state.
        let mut faults = 0u32;
        if state.n_joints as usize != n {
            faults |= controller_faults::JOINT_COUNT;
        }
        if state.position[..n.min(MAX_JOINTS)].iter().any(|v| !v.is_finite()) {
            faults |= controller_faults::BAD_STATE;
        }
        if cycles_since_state > STALE_TICKS {
            faults |= controller_faults::STALE_STATE;
        }
        let mut q = JointVector::zeros();
        for i in 0..n.min(MAX_JOINTS) {
            q[i] = state.position[i];
        }

        // 2b. Visual servoing: pair each pusher estimate that vision saw
        //     with the nominal tip at the frame's exposure and filter the
        //     offset (fixed-size ring, no allocation).
        let active_tool = poke
            .as_ref()
            .map(|p| p.request().tool as usize)
            .or(goal.as_ref().map(|g| g.tool))
            .unwrap_or(hold_tool)
            .min(chains.len() - 1);
        tip_ring[(state.tick as usize) % RING] = (state.stamp.t_ns, active_tool, chains[active_tool].tip(&q).position, q);
        while let Ok(Some(sample)) = pusher_sub.receive() {
            let e = *sample.payload();
            // Only estimates of the active tool's marker correct it.
            if e.valid != 1 || e.marker_found != 1 || e.vision_weight < 0.5 || e.tool as usize != active_tool {
                continue;
            }
            let mut best: Option<(u64, usize, Vector3<f64>, JointVector)> = None;
            let mut best_at = 0usize;
            for (k, entry) in tip_ring.iter().enumerate() {
                if entry.0 != u64::MAX && best.is_none_or(|b| entry.0.abs_diff(e.stamp.t_ns) < b.0.abs_diff(e.stamp.t_ns)) {
                    best = Some(*entry);
                    best_at = k;
                }
            }
            if let Some((t_ns, tool_at_frame, nominal, q_at_frame)) = best {
                if t_ns.abs_diff(e.stamp.t_ns) > 2 * TICK_NS || tool_at_frame != active_tool {
                    continue;
                }
                if vision_tool != active_tool {
                    vision_offset = Vector3::zeros();
                    unseen = Vector3::zeros();
                    vision_tool = active_tool;
                }
                let measured = Vector3::new(e.position[0] - nominal.x, e.position[1] - nominal.y, 0.0);
                vision_offset = clamp_norm(vision_offset + (measured - vision_offset) * 0.3, VISION_OFFSET_MAX);
                vision_until_ns = e.stamp.t_ns + 300_000_000;
                if config.joint_error_estimate {
                    // Learnt only with the arm still at the exposure (its
                    // tip 10 ticks earlier within 50 um): a moving marker's
                    // image is blurred and lags its exposure time.
                    let earlier = tip_ring[(best_at + RING - 10) % RING];
                    let still = earlier.0 != u64::MAX && earlier.1 == tool_at_frame && (earlier.2 - nominal).norm() < 50e-6;
                    // The marker's own offset and parallax (both carry the
                    // blend weight); the correction follows the arm at every
                    // sample.
                    let w = e.vision_weight;
                    let parallax = [e.height_parallax[0] / w, e.height_parallax[1] / w];
                    let chain = &chains[active_tool];
                    let c = if still {
                        joint_errors.add_and_correct(chain, &q_at_frame, [measured.x / w, measured.y / w], parallax)
                    } else {
                        joint_errors.tip_correction(chain, &q_at_frame, parallax)
                    };
                    unseen = clamp_norm(Vector3::new(c.x, c.y, 0.0), VISION_OFFSET_MAX);
                }
            }
        }
        let vision_active = config.visual_servoing && vision_tool == active_tool && state.stamp.t_ns <= vision_until_ns;

        // 3. Goals from the I/O thread.
        if faults == 0 {
            while let Some(new_goal) = goals.pop() {
                let kind = GoalKind::from_code(new_goal.kind);
                if let Some(old) = goal.take() {
                    push_log(log, shared, LogRecord::GoalPreempted { goal_id: old.id, tick: state.tick });
                }
                if let Some(ex) = poke.take() {
                    let tip = chains[ex.request().tool as usize].tip(&q).position;
                    publish_poke(&ex, PokePhase::Aborted, PokeRejection::Preempted, state.stamp.t_ns, state.tick, tip);
                }
                last_goal_id = new_goal.goal_id;
                let tool = (new_goal.tool as usize).min(chains.len() - 1);
                match kind {
                    Some(GoalKind::Polyline) => {
                        let start = chains[tool].tip(&q).position;
                        let mut points: heapless::Vec<Vector3<f64>, MAX_WAYPOINTS> = heapless::Vec::new();
                        for p in new_goal.points.iter().take(new_goal.n_points as usize) {
                            let _ = points.push(Vector3::new(p[0], p[1], p[2]));
                        }
                        match PolylineTrajectory::new(start, &points, new_goal.speed) {
                            Ok(trajectory) => {
                                let a = new_goal.axis;
                                goal = Some(Goal {
                                    id: new_goal.goal_id,
                                    tool,
                                    trajectory,
                                    axis: Vector3::new(a[0], a[1], a[2]).normalize(),
                                    start_tick: state.tick,
                                    sum_sq_error: 0.0,
                                    samples: 0,
                                });
                                goal_state = GoalState::Active;
                                mode = ControllerMode::Tracking;
                                shared.goals_started.fetch_add(1, Ordering::Relaxed);
                                push_log(log, shared, LogRecord::GoalStarted {
                                    goal_id: new_goal.goal_id,
                                    tick: state.tick,
                                    points: new_goal.n_points,
                                });
                            }
                            Err(_) => goal_state = GoalState::Aborted,
                        }
                    }
                    Some(GoalKind::Hold) => {
                        hold_tool = tool;
                        let tip = chains[tool].tip(&q);
                        hold_position = tip.position;
                        let a = new_goal.axis;
                        hold_axis = Vector3::new(a[0], a[1], a[2]).normalize();
                        mode = ControllerMode::Holding;
                        goal_state = GoalState::Done;
                    }
                    Some(GoalKind::Stop) | None => {
                        mode = ControllerMode::Stopped;
                        goal_state = GoalState::Done;
                    }
                }
                status_due = true;
            }
        }

        // 3b. Pokes from the I/O thread (validated there); a poke preempts a goal.
        if faults == 0 {
            while let Some(req) = pokes.pop() {
                let tool = (req.tool as usize).min(chains.len() - 1);
                let tip = chains[tool].tip(&q).position;
                if let Some(old) = goal.take() {
                    push_log(log, shared, LogRecord::GoalPreempted { goal_id: old.id, tick: state.tick });
                    goal_state = GoalState::Aborted;
                }
                if let Some(ex) = poke.take() {
                    publish_poke(&ex, PokePhase::Aborted, PokeRejection::Preempted, state.stamp.t_ns, state.tick, tip);
                }
                match PokeExecutor::start(&req, tip, travel_speed, state.tick) {
                    Ok(ex) => {
                        poke = Some(ex);
                        mode = ControllerMode::Tracking;
                        hold_tool = tool;
                        status_due = true;
                    }
                    Err(_) => {}
                }
            }
        }

        // 4. The control law.
        let mut qdot = JointVector::zeros();
        let mut target_position = hold_position;
        let mut position_error = 0.0;
        let mut axis_error = 0.0;
        let mut tool = hold_tool;
        if faults != 0 {
            if !faulted {
                push_log(log, shared, LogRecord::Fault { tick: state.tick, faults });
                shared.faults.fetch_add(1, Ordering::Relaxed);
                status_due = true;
            }
            faulted = true;
            mode = ControllerMode::Fault;
            if let Some(g) = goal.take() {
                let _ = g;
                goal_state = GoalState::Aborted;
            }
            if let Some(ex) = poke.take() {
                let tip = chains[ex.request().tool as usize].tip(&q).position;
                publish_poke(&ex, PokePhase::Aborted, PokeRejection::Fault, state.stamp.t_ns, state.tick, tip);
            }
        } else {
            if faulted {
                push_log(log, shared, LogRecord::FaultCleared { tick: state.tick });
                faulted = false;
                mode = ControllerMode::Holding;
                hold_position = chains[hold_tool].tip(&q).position;
                status_due = true;
            }
            if mode == ControllerMode::Starting {
                hold_position = chains[hold_tool].tip(&q).position;
                hold_axis = Vector3::new(0.0, 0.0, 1.0);
                mode = ControllerMode::Holding;
                status_due = true;
            }
            // A cut is taken every tick: it applies now or never. `poke_id`
            // u64::MAX wraps to "none" and cannot be cut.
            let mut cut = shared.cut_poke.swap(0, Ordering::Relaxed);
            if let Some(sub) = &cut_sub {
                while let Ok(Some(c)) = sub.receive() {
                    cut = c.payload().poke_id.wrapping_add(1);
                }
            }
            let target = if let Some(ex) = poke.as_mut() {
                tool = ex.request().tool as usize;
                if cut != 0 && cut == ex.request().poke_id.wrapping_add(1) {
                    ex.cut(state.tick);
                }
                let step = ex.step(state.tick);
                if step.changed {
                    let tip = chains[tool].tip(&q).position;
                    publish_poke(ex, step.phase, PokeRejection::None, state.stamp.t_ns, state.tick, tip);
                    push_log(log, shared, LogRecord::PokePhase {
                        poke_id: ex.request().poke_id,
                        tick: state.tick,
                        phase: step.phase.code(),
                    });
                }
                if step.phase == PokePhase::Done {
                    hold_position = step.position;
                    hold_axis = Vector3::new(0.0, 0.0, 1.0);
                    hold_tool = tool;
                    mode = ControllerMode::Holding;
                    status_due = true;
                    poke = None;
                }
                TaskTarget { position: step.position, velocity: step.velocity, axis: Vector3::new(0.0, 0.0, 1.0) }
            } else if let Some(g) = goal.as_mut() {
                tool = g.tool;
                let t = (state.tick - g.start_tick) as f64 * 1e-3;
                let (p, v, done) = g.trajectory.sample(t);
                if done {
                    let rms = if g.samples > 0 { (g.sum_sq_error / g.samples as f64).sqrt() } else { 0.0 };
                    push_log(log, shared, LogRecord::GoalDone { goal_id: g.id, tick: state.tick, rms_error_m: rms });
                    shared.goals_done.fetch_add(1, Ordering::Relaxed);
                    hold_position = p;
                    hold_axis = g.axis;
                    hold_tool = g.tool;
                    goal_state = GoalState::Done;
                    mode = ControllerMode::Holding;
                    status_due = true;
                }
                TaskTarget { position: p, velocity: if done { Vector3::zeros() } else { v }, axis: g.axis }
            } else {
                TaskTarget { position: hold_position, velocity: Vector3::zeros(), axis: hold_axis }
            };
            if goal_state != GoalState::Active {
                goal = None;
            }
            target_position = target.position;
            if mode != ControllerMode::Stopped {
                // With a fresh vision offset the task drives nominal + offset
                // (what the camera sees) to the target.
                let mut corrected = target;
                if vision_active && tool == vision_tool {
                    corrected.position -= vision_offset + unseen;
                }
                let out = controllers[tool].update(&q, &corrected, 1e-3);
                qdot = out.qdot;
                position_error = out.position_error;
                axis_error = out.axis_error;
                faults |= out.flags;
                if let Some(g) = goal.as_mut() {
                    g.sum_sq_error += position_error * position_error;
                    g.samples += 1;
                }
            }
            if position_error > 5e-3 {
                faults |= controller_faults::TRACKING;
            }
        }
        faults_period |= faults;

        // 5. Status at 100 Hz and on changes, before the command: when a
        //    lockstep client sees the command of tick k, it has the status of k.
        if status_due || state.tick % STATUS_PERIOD == 0 {
            let tip = chains[tool].tip(&q);
            let status = ControllerStatus {
                stamp: Stamp { t_ns: state.stamp.t_ns, seq: status_seq },
                tick: state.tick,
                mode: mode.code(),
                goal_state: goal_state.code(),
                goal_id: last_goal_id,
                faults: faults_period,
                tool: tool as u32,
                pusher_nominal: [tip.position.x, tip.position.y, tip.position.z],
                pusher_target: [target_position.x, target_position.y, target_position.z],
                position_error,
                axis_error,
                cycles: shared.cycles.load(Ordering::Relaxed),
                overruns: shared.overruns.load(Ordering::Relaxed),
                max_wakeup_latency_ns: period_max_latency,
                dropped_log_records: shared.dropped_log.load(Ordering::Relaxed),
                vision_offset: [vision_offset.x + unseen.x, vision_offset.y + unseen.y, vision_offset.z],
                vision_active: vision_active as u32,
                reserved: 0,
            };
            status_seq += 1;
            let _ = status_pub.send_copy(status);
            let _ = status_ready.notify();
            shared.max_latency_ns.fetch_max(period_max_latency, Ordering::Relaxed);
            period_max_latency = 0;
            faults_period = 0;
            status_due = false;
        }

        // 6. The command for this tick.
        let mut command = JointCommand {
            stamp: Stamp { t_ns: state.stamp.t_ns, seq: command_seq },
            tick: state.tick,
            n_joints: n as u32,
            mode: CommandMode::Velocity.code(),
            value: [0.0; MAX_JOINTS],
        };
        if !config.lockstep {
            command.stamp.t_ns = monotonic_ns();
        }
        for i in 0..n.min(MAX_JOINTS) {
            command.value[i] = qdot[i];
        }
        command_seq += 1;
        last_command = Some(command);
        let _ = command_pub.send_copy(command);
        let _ = command_ready.notify();
        last_command_wall_ns = monotonic_ns();
    }

    if let Some(path) = &config.latency_report {
        if !config.lockstep {
            let json = format!(
                "{{\"bench\":\"rt_control_wakeup_latency\",\"cycles\":{},\"median_us\":{:.1},\"p99_us\":{:.1},\"p999_us\":{:.1},\"max_us\":{:.1},\"mean_us\":{:.1},\"overruns\":{}}}\n",
                histogram.count(),
                histogram.quantile_ns(0.5) as f64 / 1e3,
                histogram.quantile_ns(0.99) as f64 / 1e3,
                histogram.quantile_ns(0.999) as f64 / 1e3,
                histogram.max_ns() as f64 / 1e3,
                histogram.mean_ns() / 1e3,
                shared.overruns.load(Ordering::Relaxed)
            );
            std::fs::write(path, json).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
    }
    Ok(())
}
