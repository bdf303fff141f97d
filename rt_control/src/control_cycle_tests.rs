//! Tests of [`ControlCycle`] driven without IPC: a kinematic arm that
//! integrates the commanded velocities, and joint states built from it.

use crate::control_cycle::{ControlCycle, CycleConfig};
use crate::cycle_event::CycleEvent;
use crate::cycle_input::CycleInput;
use crate::cycle_output::{CycleOutput, HardwareHealth};
use poke_kinematics::kinematic_chain::{JointVector, KinematicChain};
use crate::test_support::{allocations, hoap3, ready_q};
use poke_contract::*;
use poke_description::RobotDescription;

/// The contract's stale-state limit, the robots' default.
const STALE_TICKS: u64 = poke_contract::timing::STALE_STATE_TICKS;

/// A kinematic arm: integrates the commanded velocities, one tick per step.
struct Arm {
    q: JointVector,
    n: usize,
    tick: u64,
}

impl Arm {
    fn new(desc: &RobotDescription) -> Self {
        Arm { q: ready_q(desc), n: desc.joints.len(), tick: 0 }
    }

    fn state(&self) -> JointState {
        let mut s = JointState {
            stamp: Stamp { t_ns: self.tick * TICK_NS, seq: self.tick },
            tick: self.tick,
            n_joints: self.n as u32,
            ..JointState::default()
        };
        for i in 0..self.n {
            s.position[i] = self.q[i];
        }
        s
    }

    fn apply(&mut self, out: &CycleOutput) {
        if let Some(c) = out.command {
            assert_eq!(c.tick, self.tick, "the command answers the state's tick");
            for i in 0..self.n {
                assert!(c.value[i].is_finite());
                self.q[i] += c.value[i] * 1e-3;
            }
        }
        self.tick += 1;
    }
}

/// One cycle with a fresh state from `arm`, then the arm moves.
fn cycle(c: &mut ControlCycle, arm: &mut Arm, goals: &[PusherGoal], pokes: &[PokeRequest]) -> CycleOutput {
    let input = CycleInput { state: Some(arm.state()), goals, pokes, ..CycleInput::default() };
    let out = c.step(&input);
    arm.apply(&out);
    out
}

/// A polyline goal of tool 0 from the ready tip `dx` m along x, at 5 cm/s.
fn goal(desc: &RobotDescription, id: u64, dx: f64) -> PusherGoal {
    let g = tool_goal(desc, id, 0, dx);
    crate::validate_goal(desc, &g).expect("the test goal is valid");
    g
}

/// A polyline goal of `tool` from its ready tip `dx` m along x, at 5 cm/s.
fn tool_goal(desc: &RobotDescription, id: u64, tool: u32, dx: f64) -> PusherGoal {
    let chain = KinematicChain::nominal(desc, tool as usize).unwrap();
    let tip = chain.tip(&ready_q(desc)).position;
    let mut g = PusherGoal {
        goal_id: id,
        kind: GoalKind::Polyline.code(),
        tool,
        n_points: 1,
        speed: 0.05,
        axis: [0.0, 0.0, 1.0],
        ..PusherGoal::default()
    };
    g.points[0] = [tip.x + dx, tip.y, tip.z];
    g
}

fn new_cycle(desc: &RobotDescription) -> ControlCycle {
    ControlCycle::new(desc, CycleConfig::default()).unwrap()
}

/// The status of the cycle (forced by a change or the period).
fn status_of(out: &CycleOutput) -> ControllerStatus {
    out.status.expect("a status is due")
}

#[test]
fn step_does_not_allocate_over_10000_cycles() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    let goals = [goal(&desc, 1, 0.02), goal(&desc, 2, -0.02)];
    let mut vision = [PusherEstimate::default(); 2];
    let before = allocations();
    let mut started = 0;
    for k in 0..10_000u64 {
        let g: &[PusherGoal] = match k {
            10 => &goals[..1],
            5_000 => &goals[1..],
            _ => &[],
        };
        vision[0].stamp.t_ns = arm.tick * TICK_NS;
        vision[0].valid = 1;
        vision[0].marker_found = 1;
        vision[0].vision_weight = 1.0;
        let input = CycleInput { state: Some(arm.state()), goals: g, vision: &vision[..(k % 33 == 0) as usize], ..CycleInput::default() };
        let out = c.step(&input);
        started += out.events.iter().filter(|e| matches!(e, CycleEvent::GoalStarted { .. })).count();
        arm.apply(&out);
    }
    assert_eq!(allocations() - before, 0, "ControlCycle::step allocated");
    assert_eq!(started, 2);
    assert_eq!(c.counters().goals_done, 2, "both goals reached their end");
}

#[test]
fn goal_reaches_its_end_and_holds() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    let first = cycle(&mut c, &mut arm, &[goal(&desc, 7, 0.02)], &[]);
    assert_eq!(status_of(&first).goal_state, GoalState::Active.code());
    let mut last = None;
    for _ in 0..2_000 {
        let out = cycle(&mut c, &mut arm, &[], &[]);
        last = out.status.or(last);
    }
    let s = last.unwrap();
    assert_eq!((s.mode, s.goal_state, s.goal_id), (ControllerMode::Holding.code(), GoalState::Done.code(), 7));
    assert!(s.position_error < 1e-3, "{}", s.position_error);
}

#[test]
fn hardware_tick_restarting_at_zero_aborts_the_goal_and_holds() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    cycle(&mut c, &mut arm, &[goal(&desc, 3, 0.05)], &[]);
    for _ in 0..300 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    arm.tick = 0; // the hardware restarted
    let out = cycle(&mut c, &mut arm, &[], &[]);
    assert!(out.events.iter().any(|e| matches!(e, CycleEvent::HardwareRestart { previous_tick: 300, tick: 0 })), "{:?}", out.events);
    let s = status_of(&out);
    assert_eq!((s.mode, s.goal_state), (ControllerMode::Holding.code(), GoalState::Aborted.code()));
    for _ in 0..100 {
        let out = cycle(&mut c, &mut arm, &[], &[]);
        assert_eq!(out.health, HardwareHealth::Nominal);
    }
    assert_eq!(c.counters().goals_done, 0);
}

#[test]
fn fault_during_a_goal_aborts_it_and_holds_after() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    cycle(&mut c, &mut arm, &[goal(&desc, 4, 0.05)], &[]);
    for _ in 0..200 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    let mut bad = arm.state();
    bad.position[1] = f64::NAN;
    let out = c.step(&CycleInput { state: Some(bad), ..CycleInput::default() });
    let s = status_of(&out);
    assert_eq!((s.mode, s.goal_state), (ControllerMode::Fault.code(), GoalState::Aborted.code()));
    assert_ne!(s.faults & controller_faults::BAD_STATE, 0);
    assert!(out.command.unwrap().value.iter().all(|v| *v == 0.0), "a fault commands zero velocity");
    assert!(matches!(out.health, HardwareHealth::Fault(f) if f & controller_faults::BAD_STATE != 0));
    arm.tick += 1;
    let out = cycle(&mut c, &mut arm, &[], &[]);
    assert!(out.events.iter().any(|e| matches!(e, CycleEvent::FaultCleared { .. })));
    assert_eq!(status_of(&out).mode, ControllerMode::Holding.code());
    assert_eq!(c.counters().faults, 1);
}

/// Runs `cycles` realtime cycles without a new joint state (the hardware
/// stopped), the controller's clock at `t0_ns` + 1 ms per cycle.
fn stall(c: &mut ControlCycle, cycles: u64, t0_ns: u64, goals: &[PusherGoal]) -> Vec<CycleOutput> {
    (0..cycles)
        .map(|k| {
            let g = if k == cycles - 1 { goals } else { &[] };
            c.step(&CycleInput { goals: g, now_ns: t0_ns + k * TICK_NS, ..CycleInput::default() })
        })
        .collect()
}

#[test]
fn stale_state_faults_after_the_stale_limit() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    for _ in 0..20 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    let outs = stall(&mut c, STALE_TICKS + 1, 0, &[]);
    let fault_at = outs.iter().position(|o| o.events.iter().any(|e| matches!(e, CycleEvent::Fault { .. })));
    assert_eq!(fault_at, Some(STALE_TICKS as usize), "stale after {STALE_TICKS} cycles without a new tick");
    assert_eq!(c.mode(), ControllerMode::Fault);
    assert!(matches!(outs.last().unwrap().health, HardwareHealth::Fault(f) if f & controller_faults::STALE_STATE != 0));
}

#[test]
fn the_stale_limit_is_the_robot_descriptions() {
    let mut desc = hoap3();
    assert_eq!(new_cycle(&desc).stale_state_ticks(), STALE_TICKS, "robots/hoap3.toml keeps the contract's default");
    desc.servo.stale_state_ticks = 40;
    let mut c = new_cycle(&desc);
    assert_eq!(c.stale_state_ticks(), 40);
    let mut arm = Arm::new(&desc);
    for _ in 0..20 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    let outs = stall(&mut c, 41, 0, &[]);
    let fault_at = outs.iter().position(|o| o.events.iter().any(|e| matches!(e, CycleEvent::Fault { .. })));
    assert_eq!(fault_at, Some(40), "stale after 40 cycles without a new tick");
}

#[test]
fn a_gap_shorter_than_the_limit_pauses_the_goal() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    cycle(&mut c, &mut arm, &[goal(&desc, 6, 0.02)], &[]);
    for _ in 0..100 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    // The last state before the gap has a status (tick 110, a status period).
    let before = loop {
        if let Some(s) = cycle(&mut c, &mut arm, &[], &[]).status {
            break s;
        }
    };
    // The hardware's tick stops for the limit: no fault, the trajectory's
    // point does not move, and every command answers the last tick.
    let outs = stall(&mut c, STALE_TICKS, 0, &[]);
    for o in &outs {
        assert!(o.events.iter().all(|e| !matches!(e, CycleEvent::Fault { .. })), "{:?}", o.events);
        assert_eq!(o.health, HardwareHealth::Nominal);
        assert_eq!(o.command.unwrap().tick, before.tick);
        if let Some(s) = o.status {
            assert_eq!((s.goal_state, s.pusher_target), (GoalState::Active.code(), before.pusher_target));
        }
    }
    // Ticks resume: the goal goes on from the paused point to its end.
    let mut last = None;
    for _ in 0..2_000 {
        let out = cycle(&mut c, &mut arm, &[], &[]);
        assert!(out.events.iter().all(|e| !matches!(e, CycleEvent::Fault { .. })));
        last = out.status.or(last);
    }
    let s = last.unwrap();
    assert_eq!((s.goal_state, s.goal_id), (GoalState::Done.code(), 6));
    assert_eq!(c.counters().faults, 0);
}

#[test]
fn a_goal_that_arrives_during_a_fault_is_dropped_and_never_started() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    for _ in 0..20 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    let g = [goal(&desc, 9, 0.02)];
    let outs = stall(&mut c, 3 * STALE_TICKS, 0, &g);
    let last = outs.last().unwrap();
    assert!(last.events.iter().any(|e| matches!(e, CycleEvent::RequestDropped { id: 9, poke: false, .. })), "{:?}", last.events);
    assert_eq!(c.counters().rejected_requests, 1);
    // The hardware comes back: the goal sent during the fault does not start.
    for _ in 0..100 {
        let out = cycle(&mut c, &mut arm, &[], &[]);
        assert!(!out.events.iter().any(|e| matches!(e, CycleEvent::GoalStarted { .. })));
    }
    assert_eq!(c.mode(), ControllerMode::Holding);
    assert_eq!(c.counters().goals_started, 0);
}

#[test]
fn status_keeps_its_rate_and_the_controllers_stamp_while_stale() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    // Stop at a tick that is a multiple of the status period: the frozen
    // tick would make every stale cycle due.
    while arm.tick != 21 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    let t0 = 5_000_000_000;
    let outs = stall(&mut c, 1_000, t0, &[]);
    let statuses: Vec<ControllerStatus> = outs.iter().filter_map(|o| o.status).collect();
    // One per STATUS_PERIOD cycles, plus the one of the fault transition.
    assert!((100..=101).contains(&statuses.len()), "{} statuses in 1000 stale cycles", statuses.len());
    let stale: Vec<&ControllerStatus> = statuses.iter().filter(|s| s.faults & controller_faults::STALE_STATE != 0).collect();
    assert!(stale.len() >= 99);
    for w in stale.windows(2) {
        assert!(w[1].stamp.t_ns > w[0].stamp.t_ns, "stamps advance with the controller's clock");
        assert!(w[1].stamp.t_ns >= t0);
    }
}

#[test]
fn the_aborted_goals_tool_stays_active() {
    let desc = hoap3();
    assert!(desc.tools.len() >= 2, "the Hoap-3 has two tools");
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    // To the middle of tool 1's reachable box.
    let (lo, hi) = (desc.tools[1].reach_min, desc.tools[1].reach_max);
    let mut g = tool_goal(&desc, 5, 1, 0.0);
    g.points[0] = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
    crate::validate_goal(&desc, &g).unwrap();
    cycle(&mut c, &mut arm, &[g], &[]);
    for _ in 0..100 {
        cycle(&mut c, &mut arm, &[], &[]);
    }
    let outs = stall(&mut c, 3 * STALE_TICKS, 0, &[]);
    let s = outs.iter().filter_map(|o| o.status).last().unwrap();
    assert_eq!((s.mode, s.goal_state, s.tool), (ControllerMode::Fault.code(), GoalState::Aborted.code(), 1));
    arm.tick += 1;
    let s = status_of(&cycle(&mut c, &mut arm, &[], &[]));
    assert_eq!((s.mode, s.tool), (ControllerMode::Holding.code(), 1), "holds with the goal's tool");
}

#[test]
fn hardware_flags_and_rejected_commands_are_reported() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    cycle(&mut c, &mut arm, &[], &[]);
    let mut s = arm.state();
    s.flags = joint_flags::COMMAND_REJECTED;
    s.rejected_commands = 3;
    let out = c.step(&CycleInput { state: Some(s), ..CycleInput::default() });
    assert!(out.events.iter().any(|e| matches!(
        e,
        CycleEvent::HardwareFlags { flags: joint_flags::COMMAND_REJECTED, rejected_commands: 3, .. }
    )));
    assert_eq!((out.counters.hardware_flags, out.counters.hardware_rejected_commands), (joint_flags::COMMAND_REJECTED, 3));
}

/// One cycle as [`cycle`], started late (`late`) or on time.
fn timed_cycle(c: &mut ControlCycle, arm: &mut Arm, late: bool, goals: &[PusherGoal]) -> CycleOutput {
    let input = CycleInput { state: Some(arm.state()), goals, late, ..CycleInput::default() };
    let out = c.step(&input);
    arm.apply(&out);
    out
}

#[test]
fn consecutive_late_cycles_put_the_controller_into_the_overrun_hold() {
    let desc = hoap3();
    let limit = desc.control.overrun_hold_cycles as u64;
    assert!(limit >= 2);
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    timed_cycle(&mut c, &mut arm, false, &[goal(&desc, 7, 0.05)]);
    // Late cycles below the limit, interrupted by one on time: counted only.
    for _ in 0..3 {
        for _ in 0..limit - 1 {
            let out = timed_cycle(&mut c, &mut arm, true, &[]);
            assert!(matches!(out.health, HardwareHealth::Nominal));
        }
        timed_cycle(&mut c, &mut arm, false, &[]);
    }
    assert_eq!(c.counters().late_cycles, 3 * (limit - 1));
    assert_eq!(c.mode(), ControllerMode::Tracking);
    // `limit` in a row: the goal is aborted and the joints stand still.
    let mut held = None;
    for _ in 0..limit {
        held = Some(timed_cycle(&mut c, &mut arm, true, &[]));
    }
    let out = held.unwrap();
    assert!(out.events.iter().any(|e| matches!(e, CycleEvent::Fault { faults, .. } if faults & controller_faults::OVERRUN != 0)));
    assert!(matches!(out.health, HardwareHealth::Fault(f) if f & controller_faults::OVERRUN != 0));
    assert!(out.command.unwrap().value.iter().all(|v| *v == 0.0));
    let s = status_of(&out);
    assert_eq!((s.mode, s.goal_state), (ControllerMode::Fault.code(), GoalState::Aborted.code()));
    assert_ne!(s.faults & controller_faults::OVERRUN, 0);
    // The hold lasts until enough cycles in a row are on time.
    for _ in 1..crate::OVERRUN_RELEASE_CYCLES {
        let out = timed_cycle(&mut c, &mut arm, false, &[]);
        assert!(matches!(out.health, HardwareHealth::Fault(_)));
    }
    let out = timed_cycle(&mut c, &mut arm, false, &[]);
    assert!(out.events.iter().any(|e| matches!(e, CycleEvent::FaultCleared { .. })));
    assert_eq!(c.mode(), ControllerMode::Holding);
    assert_eq!(c.counters().late_cycles, 3 * (limit - 1) + limit);
}

#[test]
fn skipped_deadlines_count_as_late_cycles() {
    let desc = hoap3();
    let mut c = new_cycle(&desc);
    let mut arm = Arm::new(&desc);
    let input = CycleInput { state: Some(arm.state()), overruns: 5, ..CycleInput::default() };
    let out = c.step(&input);
    arm.apply(&out);
    assert_eq!((c.counters().overruns, c.counters().late_cycles), (5, 1));
}
