//! The real-time thread of rt_control: its ports, its clock, and per cycle
//! read ports → [`ControlCycle::step`] → write ports.
//!
//! Everything the cycle touches is created before the loop starts. The loop
//! does not allocate, lock, log or block, except for its one wait: the
//! absolute-deadline sleep in realtime mode or the hardware's "joint state
//! ready" event in lockstep mode.

use crate::shared::{Shared, GOAL_QUEUE, POKE_QUEUE};
use crate::RtConfig;
use anyhow::{anyhow, Context, Result};
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use poke_contract::*;
use poke_runtime::process;
use poke_runtime::time::{monotonic_ns, LatencyHistogram, PeriodicClock};
use poke_runtime::timing_statistics::TimingSample;
use poke_contract::timing_measures as measure;
use rt_control::{ControlCycle, CycleConfig, CycleInput, CycleOutput};
use std::time::Duration;

/// Lockstep: wall time after our last command before a re-announced state
/// is answered again, ns (the hardware re-announces after 100 ms).
const RESEND_AFTER_NS: u64 = 50_000_000;
/// Pusher estimates taken per cycle (the topic's subscriber buffer).
const MAX_ESTIMATES: usize = 64;

/// A subscriber to `PokeCut`s: the loop's in lockstep, the I/O thread's in
/// realtime.
pub fn cut_subscriber(node: &Node<Ipc>) -> Result<Subscriber<Ipc, PokeCut, ()>> {
    poke_cut(node)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {POKE_CUT}: {e:?}"))
}

/// The real-time thread's ports.
struct RtPorts {
    state_sub: Subscriber<Ipc, JointState, ()>,
    state_ready: Listener<Ipc>,
    command_pub: Publisher<Ipc, JointCommand, ()>,
    command_ready: Notifier<Ipc>,
    status_pub: Publisher<Ipc, ControllerStatus, ()>,
    status_ready: Notifier<Ipc>,
    poke_status_pub: Publisher<Ipc, PokeStatus, ()>,
    pusher_sub: Subscriber<Ipc, PusherEstimate, ()>,
    /// Lockstep only: cuts are read here, not by the I/O thread, so that a
    /// cut sent while the simulator is parked at tick k is taken at tick
    /// k + 1 in every run. Realtime: by the I/O thread (each new client's
    /// publisher is connected there, not in the 1 kHz loop).
    cut_sub: Option<Subscriber<Ipc, PokeCut, ()>>,
}

impl RtPorts {
    fn create(node: &Node<Ipc>, lockstep: bool) -> Result<Self> {
        Ok(RtPorts {
            state_sub: joint_state(node)?
                .subscriber_builder()
                .create()
                .map_err(|e| anyhow!("cannot subscribe to {JOINT_STATE}: {e:?}"))?,
            state_ready: joint_state_ready(node)?
                .listener_builder()
                .create()
                .map_err(|e| anyhow!("cannot listen on {JOINT_STATE_READY}: {e:?}"))?,
            command_pub: joint_command(node)?
                .publisher_builder()
                .create()
                .map_err(|e| anyhow!("cannot publish {JOINT_COMMAND}: {e:?}"))?,
            command_ready: joint_command_ready(node)?
                .notifier_builder()
                .create()
                .map_err(|e| anyhow!("cannot notify {JOINT_COMMAND_READY}: {e:?}"))?,
            status_pub: controller_status(node)?
                .publisher_builder()
                .create()
                .map_err(|e| anyhow!("cannot publish {CONTROLLER_STATUS}: {e:?}"))?,
            poke_status_pub: poke_status(node)?
                .publisher_builder()
                .create()
                .map_err(|e| anyhow!("cannot publish {POKE_STATUS}: {e:?}"))?,
            pusher_sub: pusher_estimate(node)?
                .subscriber_builder()
                .create()
                .map_err(|e| anyhow!("cannot subscribe to {PUSHER_ESTIMATE}: {e:?}"))?,
            cut_sub: if lockstep { Some(cut_subscriber(node)?) } else { None },
            status_ready: controller_status_ready(node)?
                .notifier_builder()
                .create()
                .map_err(|e| anyhow!("cannot notify {CONTROLLER_STATUS_READY}: {e:?}"))?,
        })
    }

    /// The newest joint state received, if any.
    fn newest_state(&self) -> Option<JointState> {
        let mut latest = None;
        while let Ok(Some(sample)) = self.state_sub.receive() {
            latest = Some(*sample.payload());
        }
        latest
    }

    /// Publishes what the cycle produced, in order: poke statuses, the
    /// status, the command. Returns the command sent (realtime: stamped
    /// with its send time).
    fn publish(&self, out: &CycleOutput, lockstep: bool) -> Option<JointCommand> {
        for s in &out.poke_statuses {
            let _ = self.poke_status_pub.send_copy(*s);
        }
        if let Some(status) = out.status {
            let _ = self.status_pub.send_copy(status);
            let _ = self.status_ready.notify();
        }
        let mut command = out.command?;
        if !lockstep {
            command.stamp.t_ns = monotonic_ns();
        }
        let _ = self.command_pub.send_copy(command);
        let _ = self.command_ready.notify();
        Some(command)
    }

    /// Sends `command` again (same tick; the hardware ignores duplicates).
    fn resend(&self, command: JointCommand) {
        let _ = self.command_pub.send_copy(command);
        let _ = self.command_ready.notify();
    }
}

/// What arrived for the cycle besides the joint state, in fixed-size buffers.
#[derive(Default)]
struct Arrivals {
    goals: heapless::Vec<PusherGoal, GOAL_QUEUE>,
    pokes: heapless::Vec<PokeRequest, POKE_QUEUE>,
    vision: heapless::Vec<PusherEstimate, MAX_ESTIMATES>,
    cut: Option<u64>,
}

impl Arrivals {
    /// Takes what arrived since the last cycle.
    fn take(&mut self, ports: &RtPorts, shared: &Shared) {
        self.vision.clear();
        while !self.vision.is_full() {
            match ports.pusher_sub.receive() {
                Ok(Some(sample)) => {
                    let _ = self.vision.push(*sample.payload());
                }
                _ => break,
            }
        }
        let mut cut = self.take_shared(shared);
        if let Some(sub) = &ports.cut_sub {
            while let Ok(Some(c)) = sub.receive() {
                cut = c.payload().poke_id.wrapping_add(1);
            }
        }
        self.cut = cut.checked_sub(1);
    }

    /// Takes the goals and pokes the I/O thread queued; returns its cut
    /// (`poke_id + 1`, 0: none) and sets [`Arrivals::cut`] from it.
    fn take_shared(&mut self, shared: &Shared) -> u64 {
        self.goals.clear();
        self.pokes.clear();
        while !self.goals.is_full() {
            match shared.goals.pop() {
                Some(g) => {
                    let _ = self.goals.push(g);
                }
                None => break,
            }
        }
        while !self.pokes.is_full() {
            match shared.pokes.pop() {
                Some(p) => {
                    let _ = self.pokes.push(p);
                }
                None => break,
            }
        }
        // `poke_id` u64::MAX wraps to "none" and cannot be cut.
        let cut = shared.cut_poke.swap(0, std::sync::atomic::Ordering::Relaxed);
        self.cut = cut.checked_sub(1);
        cut
    }
}

/// Hands the cycle's events and counters to the I/O thread.
fn hand_over(out: &CycleOutput, shared: &Shared) {
    for event in &out.events {
        shared.push_event(*event);
    }
    shared.store(out.robot_time_ns, &out.counters, out.health);
}

/// Runs the real-time thread until termination.
pub fn run(config: &RtConfig, shared: &Shared) -> Result<()> {
    let cycle_config = CycleConfig { visual_servoing: config.visual_servoing, joint_error_estimate: config.joint_error_estimate };
    let mut cycle = Box::new(ControlCycle::new(&config.description, cycle_config).context("building the controller")?);
    let node = create_node(&config.domain, "rt_control")?;
    let ports = RtPorts::create(&node, config.lockstep)?;
    let granted = poke_runtime::realtime_setup::apply("rt_control", &config.realtime);
    shared.set_scheduling(granted);
    shared.ready.store(true, std::sync::atomic::Ordering::SeqCst);

    let mut clock = PeriodicClock::on_grid(TICK_NS);
    let mut histogram = LatencyHistogram::default();
    let mut arrivals = Box::<Arrivals>::default();
    let mut last_command: Option<JointCommand> = None;
    let mut last_command_wall_ns = 0u64;
    let mut trigger = PhaseTrigger::default();
    while !process::termination_requested() {
        let mut input = CycleInput::default();
        if config.lockstep {
            // Driven by the hardware's tick: wait for its "state ready" event.
            // The 100 ms timeout only serves to notice termination.
            if !ports.state_sub.has_samples().unwrap_or(false) {
                ports
                    .state_ready
                    .timed_wait(|_| {}, Duration::from_millis(100))
                    .map_err(|e| anyhow!("waiting for joint state failed: {e:?}"))?;
            }
        } else if config.clock == ClockMode::PhaseLocked {
            // A fallback wake-up (no state in time) is the hardware's gap,
            // which the stale-state rule judges; lateness is set below.
            let _fallback = trigger.wait(&ports);
        } else {
            let wake = clock.wait();
            histogram.record(wake.latency_ns);
            input.wake_latency_ns = wake.latency_ns;
            input.overruns = wake.overruns;
            input.late = wake.late;
        }
        input.now_ns = monotonic_ns();
        input.state = ports.newest_state();
        if !config.lockstep && config.clock == ClockMode::PhaseLocked {
            // Phase-locked: the wake-up is measured against the state's
            // stamp, the hardware's tick.
            let stamp = input.state.map(|s| s.stamp.t_ns).unwrap_or(input.now_ns);
            input.wake_latency_ns = input.now_ns.saturating_sub(stamp);
            if input.state.is_some() {
                trigger.state_used(input.now_ns);
            }
            // Late: the controller started more than a period after the
            // state it answers was sampled (its own delay, not the hardware's).
            input.late = input.state.is_some() && input.wake_latency_ns > TICK_NS;
            histogram.record(input.wake_latency_ns);
        }
        if config.lockstep && input.state.is_none() {
            // The hardware re-announced a state we already answered (it does
            // after 100 ms without a command): our command may have been sent
            // before its subscriber connected, so send it again. A wake-up
            // soon after the command is the state's own event, left pending
            // when the state was taken before the wait: nothing to resend.
            if let Some(cmd) = last_command {
                if monotonic_ns().saturating_sub(last_command_wall_ns) > RESEND_AFTER_NS {
                    ports.resend(cmd);
                    last_command_wall_ns = monotonic_ns();
                }
            }
            continue;
        }
        arrivals.take(&ports, shared);
        input.goals = &arrivals.goals;
        input.pokes = &arrivals.pokes;
        input.vision = &arrivals.vision;
        input.cut = arrivals.cut;
        input.dropped_events = shared.dropped_events.load(std::sync::atomic::Ordering::Relaxed);
        let out = cycle.step(&input);
        if let Some(command) = ports.publish(&out, config.lockstep) {
            last_command = Some(command);
            last_command_wall_ns = monotonic_ns();
            if !config.lockstep {
                shared.timing.push(cycle_sample(&input, &out, command.stamp.t_ns));
            }
        }
        hand_over(&out, shared);
    }
    if let (Some(path), false) = (&config.latency_report, config.lockstep) {
        write_latency_report(path, &histogram, cycle.counters().overruns)?;
    }
    Ok(())
}

/// How the realtime cycle is clocked (`--clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockMode {
    /// Each cycle is triggered by the hardware's `joint_state_ready`, with a
    /// deadline fallback one period after the state was due.
    PhaseLocked,
    /// The controller's own 1 kHz clock (absolute deadlines on the
    /// `CLOCK_MONOTONIC` millisecond grid), not locked to the hardware's.
    Free,
}

/// Phase-locked mode: waits for the hardware's "state ready" event, or at
/// most until one period after the next state was due (the fallback: the
/// cycle then runs late with the last state).
#[derive(Default)]
struct PhaseTrigger {
    /// The stamp the next state is due with, ns (0 before the first state).
    next_due_ns: u64,
}

impl PhaseTrigger {
    /// Waits; returns true if the fallback deadline ended the wait (late).
    fn wait(&mut self, ports: &RtPorts) -> bool {
        if ports.state_sub.has_samples().unwrap_or(false) {
            // The state is there: take its event too.
            let _ = ports.state_ready.try_wait(|_| {});
            return false;
        }
        let now = monotonic_ns();
        let fallback = if self.next_due_ns == 0 { now + 100 * TICK_NS } else { self.next_due_ns + TICK_NS };
        if fallback > now {
            let _ = ports.state_ready.timed_wait(|_| {}, Duration::from_nanos(fallback - now));
        }
        if ports.state_sub.has_samples().unwrap_or(false) || self.next_due_ns == 0 {
            return false;
        }
        // No state within the fallback: run late; the next fallback is a period on.
        self.next_due_ns = (self.next_due_ns + TICK_NS).max(monotonic_ns());
        true
    }

    /// A state arrived for the cycle that woke at `woke_ns`: the next is
    /// due a period later.
    fn state_used(&mut self, woke_ns: u64) {
        self.next_due_ns = woke_ns + TICK_NS;
    }
}

/// The timing sample of a realtime cycle: wake-up latency, compute time
/// (wake-up to the command sent), state age (command sent − state stamp).
fn cycle_sample(input: &CycleInput, out: &CycleOutput, sent_ns: u64) -> TimingSample {
    let mut values_ns = [0; poke_contract::MAX_TIMING_MEASURES];
    values_ns[measure::CONTROLLER_WAKE] = input.wake_latency_ns;
    values_ns[measure::CONTROLLER_COMPUTE] = sent_ns.saturating_sub(input.now_ns);
    values_ns[measure::CONTROLLER_STATE_AGE] = sent_ns.saturating_sub(out.robot_time_ns);
    TimingSample { values_ns, valid: 0b111, late: input.late || input.overruns > 0, overruns: input.overruns }
}

/// The latency report's JSON keys, in this order.
#[derive(serde::Serialize)]
struct LatencyReport {
    bench: &'static str,
    cycles: u64,
    median_us: f64,
    p99_us: f64,
    p999_us: f64,
    max_us: f64,
    mean_us: f64,
    overruns: u64,
}

/// The wake-up latency histogram summary (JSON, one line).
fn write_latency_report(path: &std::path::Path, histogram: &LatencyHistogram, overruns: u64) -> Result<()> {
    let us = |ns: f64| (ns / 1e3 * 10.0).round() / 10.0;
    let report = LatencyReport {
        bench: "rt_control_wakeup_latency",
        cycles: histogram.count(),
        median_us: us(histogram.quantile_ns(0.5) as f64),
        p99_us: us(histogram.quantile_ns(0.99) as f64),
        p999_us: us(histogram.quantile_ns(0.999) as f64),
        max_us: us(histogram.max_ns() as f64),
        mean_us: us(histogram.mean_ns()),
        overruns,
    };
    let json = serde_json::to_string(&report).context("encoding the latency report")?;
    std::fs::write(path, json + "\n").with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use poke_kinematics::test_support::{hoap3, ready_q};
    use poke_runtime::time::DeadlineSchedule;

    #[global_allocator]
    static ALLOCATOR: poke_testkit::CountingAllocator = poke_testkit::CountingAllocator;

    /// The loop body without its ports: the schedule, the arrivals from the
    /// I/O thread, the cycle, the timing sample and the hand-over.
    #[test]
    fn the_loop_body_does_not_allocate() {
        let desc = hoap3();
        let mut cycle = Box::new(ControlCycle::new(&desc, CycleConfig::default()).unwrap());
        let shared = Shared::default();
        let mut arrivals = Box::<Arrivals>::default();
        let mut schedule = DeadlineSchedule::new(TICK_NS, TICK_NS);
        let q = ready_q(&desc);
        let mut state = JointState { n_joints: desc.joints.len() as u32, ..JointState::default() };
        for i in 0..desc.joints.len() {
            state.position[i] = q[i];
        }
        let mut goal = PusherGoal { goal_id: 1, kind: GoalKind::Polyline.code(), n_points: 1, speed: 0.05, ..PusherGoal::default() };
        let tip = desc.tools[0].reach_min;
        goal.points[0] = [tip[0] * 0.5 + desc.tools[0].reach_max[0] * 0.5, tip[1] * 0.5 + desc.tools[0].reach_max[1] * 0.5, desc.control.pushing_height];
        let before = poke_testkit::allocations();
        for k in 0..5000u64 {
            // Every 7th cycle is ready late; a goal every 1000.
            let now = (k + 1) * TICK_NS - 200_000 + if k % 7 == 0 { 300_000 } else { 0 };
            let planned = schedule.plan(now);
            if k % 1000 == 1 {
                let _ = shared.goals.push(goal);
            }
            state.tick = k;
            state.stamp = Stamp { t_ns: k * TICK_NS, seq: k };
            let mut input = CycleInput { now_ns: now, late: planned.late, overruns: planned.overruns, state: Some(state), ..CycleInput::default() };
            arrivals.take_shared(&shared);
            input.goals = &arrivals.goals;
            input.pokes = &arrivals.pokes;
            input.cut = arrivals.cut;
            let out = cycle.step(&input);
            let sent = out.command.map(|c| c.stamp.t_ns + 30_000).unwrap_or(0);
            shared.timing.push(cycle_sample(&input, &out, sent));
            hand_over(&out, &shared);
            while shared.timing.pop().is_some() {}
            while shared.events.pop().is_some() {}
        }
        assert_eq!(poke_testkit::allocations() - before, 0, "allocations in the loop body");
        assert!(cycle.counters().goals_started >= 1, "the goals reached the cycle");
        assert!(cycle.counters().late_cycles > 0);
    }
}
