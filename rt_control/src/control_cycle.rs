//! The whole per-cycle logic of the 1 kHz controller as one plain struct:
//! the goal / poke / hold / fault mode machine, goal and poke acceptance, the
//! vision offset and the status to publish. The binary only waits for the
//! cycle, reads the ports, calls [`ControlCycle::step`] and writes the ports.
//!
//! Fixed-size storage only: [`ControlCycle::step`] does not allocate, lock,
//! block or log.

use crate::active_goal::ActiveGoal;
use crate::cycle_event::CycleEvent;
use crate::cycle_input::CycleInput;
use crate::cycle_output::{CycleCounters, CycleOutput, HardwareHealth};
use crate::overrun_guard::OverrunGuard;
use poke_kinematics::kinematic_chain::{ChainError, JointVector, KinematicChain};
use crate::poke_executor::PokeExecutor;
use poke_kinematics::polyline_trajectory::PolylineTrajectory;
use poke_kinematics::task_controller::{ControllerError, TaskController, TaskTarget};
use crate::vision_servo::VisionServo;
use nalgebra::Vector3;
use poke_contract::*;
use poke_description::RobotDescription;

/// Status period, ticks: the contract's rule.
pub const STATUS_PERIOD: u64 = poke_contract::timing::STATUS_PERIOD_TICKS;
/// Most tools the controller drives.
pub const MAX_TOOLS: usize = 4;
/// Goals waiting for the next usable joint state.
const PENDING_GOALS: usize = 8;
/// Pokes waiting for the next usable joint state.
const PENDING_POKES: usize = 4;

/// The control cycle could not be built from a description.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CycleError {
    /// A tool's kinematic chain could not be built.
    #[error("tools[{tool}]: {source}")]
    Chain {
        /// The tool index.
        tool: usize,
        /// Why.
        source: ChainError,
    },
    /// A tool's controller could not be built.
    #[error("tools[{tool}]: {source}")]
    Controller {
        /// The tool index.
        tool: usize,
        /// Why.
        source: ControllerError,
    },
    /// The description has no tool.
    #[error("tools.len() = 0: the robot needs 1..={MAX_TOOLS} tools")]
    NoTool,
}

/// What the cycle is configured with, besides the robot description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleConfig {
    /// Use perception's pusher estimate in the position task.
    pub visual_servoing: bool,
    /// Add to it what the marker offset misses at the tip, from the arm's
    /// kinematic error identified from the vision samples.
    pub joint_error_estimate: bool,
}

impl Default for CycleConfig {
    fn default() -> Self {
        CycleConfig { visual_servoing: true, joint_error_estimate: false }
    }
}

/// The result of the control law in one cycle.
struct LawResult {
    qdot: JointVector,
    target_position: Vector3<f64>,
    position_error: f64,
    axis_error: f64,
    tool: usize,
    faults: u32,
}

/// The 1 kHz control cycle. See the module documentation.
pub struct ControlCycle {
    n: usize,
    chains: heapless::Vec<KinematicChain, MAX_TOOLS>,
    controllers: heapless::Vec<TaskController, MAX_TOOLS>,
    travel_speed: f64,
    config: CycleConfig,
    latest: Option<JointState>,
    stale_ticks: u64,
    last_state_tick: u64,
    cycles_since_state: u64,
    status_seq: u64,
    command_seq: u64,
    mode: ControllerMode,
    goal: Option<ActiveGoal>,
    last_goal_id: u64,
    goal_state: GoalState,
    hold_tool: usize,
    hold_position: Vector3<f64>,
    hold_axis: Vector3<f64>,
    faults_period: u32,
    faulted: bool,
    status_due: bool,
    vision: VisionServo,
    poke: Option<PokeExecutor>,
    poke_seq: u64,
    pending_goals: heapless::Deque<PusherGoal, PENDING_GOALS>,
    pending_pokes: heapless::Deque<PokeRequest, PENDING_POKES>,
    counters: CycleCounters,
    period_max_latency: u64,
    overrun: OverrunGuard,
}

impl ControlCycle {
    /// A cycle for `desc` (at most [`MAX_TOOLS`] tools are used), in mode
    /// `Starting` until the first joint state.
    pub fn new(desc: &RobotDescription, config: CycleConfig) -> Result<Self, CycleError> {
        if desc.tools.is_empty() {
            return Err(CycleError::NoTool);
        }
        let mut chains = heapless::Vec::new();
        let mut controllers = heapless::Vec::new();
        for tool in 0..desc.tools.len().min(MAX_TOOLS) {
            let chain = KinematicChain::nominal(desc, tool).map_err(|source| CycleError::Chain { tool, source })?;
            let controller =
                TaskController::new(desc, chain).map_err(|source| CycleError::Controller { tool, source })?;
            let _ = chains.push(chain);
            let _ = controllers.push(controller);
        }
        Ok(ControlCycle {
            n: desc.joints.len(),
            chains,
            controllers,
            travel_speed: desc.control.travel_speed,
            config,
            latest: None,
            stale_ticks: desc.servo.stale_state_ticks as u64,
            last_state_tick: 0,
            cycles_since_state: 0,
            status_seq: 0,
            command_seq: 0,
            mode: ControllerMode::Starting,
            goal: None,
            last_goal_id: 0,
            goal_state: GoalState::None,
            hold_tool: 0,
            hold_position: Vector3::zeros(),
            hold_axis: Vector3::new(0.0, 0.0, 1.0),
            faults_period: 0,
            faulted: false,
            status_due: false,
            vision: VisionServo::new(config.joint_error_estimate),
            poke: None,
            poke_seq: 0,
            pending_goals: heapless::Deque::new(),
            pending_pokes: heapless::Deque::new(),
            counters: CycleCounters::default(),
            period_max_latency: 0,
            overrun: OverrunGuard::new(desc.control.overrun_hold_cycles),
        })
    }

    /// Cycles without a joint state carrying a new tick after which the
    /// state counts as stale (`controller_faults::STALE_STATE`): the robot
    /// description's `servo.stale_state_ticks` (default the contract's
    /// `STALE_STATE_TICKS`). A shorter gap pauses the trajectories, whose
    /// clock is the hardware tick.
    pub fn stale_state_ticks(&self) -> u64 {
        self.stale_ticks
    }

    /// The controller's mode.
    pub fn mode(&self) -> ControllerMode {
        self.mode
    }

    /// The overrun policy's state (late cycles, hold).
    pub fn overrun_guard(&self) -> &OverrunGuard {
        &self.overrun
    }

    /// The counters so far.
    pub fn counters(&self) -> CycleCounters {
        self.counters
    }

    /// One control cycle: takes what arrived, runs the mode machine and the
    /// control law, and returns what to publish.
    pub fn step(&mut self, input: &CycleInput) -> CycleOutput {
        let mut out = CycleOutput::default();
        self.period_max_latency = self.period_max_latency.max(input.wake_latency_ns);
        self.counters.overruns += input.overruns;
        // Realtime: N consecutive late cycles hold (lockstep cycles are never late).
        let overrun_hold = self.overrun.observe(input.late || input.overruns > 0);
        self.counters.late_cycles = self.overrun.late_cycles();
        self.queue_requests(input, &mut out);
        let fresh = input.state.is_some();
        let previous = self.latest;
        if let Some(s) = input.state {
            self.latest = Some(s);
        }
        let Some(state) = self.latest else {
            out.counters = self.counters;
            return out;
        };
        if fresh && state.tick != self.last_state_tick {
            self.cycles_since_state = 0;
        } else {
            self.cycles_since_state += 1;
        }
        let restarted = fresh && previous.is_some() && state.tick < self.last_state_tick;
        let previous_tick = self.last_state_tick;
        self.last_state_tick = state.tick;
        self.counters.cycles += 1;
        out.robot_time_ns = state.stamp.t_ns;

        // Check the state.
        let (mut faults, q) = self.check_state(&state);
        if overrun_hold {
            faults |= controller_faults::OVERRUN;
        }
        if restarted {
            self.restart(&state, &q, previous_tick, &mut out);
        }
        self.note_hardware_flags(&state, &mut out);

        // Visual servoing: pair each pusher estimate with the nominal tip at
        // the frame's exposure and filter the offset.
        let active_tool = self
            .poke
            .as_ref()
            .map(|p| p.request().tool as usize)
            .or(self.goal.as_ref().map(|g| g.tool))
            .unwrap_or(self.hold_tool)
            .min(self.chains.len() - 1);
        let tip = self.chains[active_tool].tip(&q).position;
        self.vision.record(state.tick, state.stamp.t_ns, active_tool, tip, q);
        for e in input.vision {
            self.vision.add(e, active_tool, &self.chains[active_tool]);
        }
        let vision_active = self.config.visual_servoing && self.vision.active(active_tool, state.stamp.t_ns);

        // Goals, then pokes (a poke preempts a goal). A request that reached
        // the cycle while the state is unusable is dropped, never started
        // later (the I/O thread rejects new ones with `fault` meanwhile).
        if faults == 0 {
            self.start_goals(&state, &q, &mut out);
            self.start_pokes(&state, &q, &mut out);
        } else {
            self.drop_pending(&state, &mut out);
        }

        // The control law.
        let law = if faults != 0 {
            self.fault(&state, &q, faults, &mut out)
        } else {
            self.control(&state, &q, vision_active, input.cut, &mut out)
        };
        faults |= law.faults;
        self.faults_period |= faults;

        // Status at 100 Hz and on changes, before the command: when a
        // lockstep client sees the command of tick k, it has the status of k.
        // A cycle without a new tick counts the period in its own cycles (a
        // frozen tick would make every cycle due, or none); while the state
        // is stale the stamp is the controller's own clock (`now_ns`).
        let stale = faults & controller_faults::STALE_STATE != 0;
        let period_due = if self.cycles_since_state > 0 {
            self.counters.cycles % STATUS_PERIOD == 0
        } else {
            state.tick % STATUS_PERIOD == 0
        };
        if self.status_due || period_due {
            let t_ns = if stale { input.now_ns } else { state.stamp.t_ns };
            out.status = Some(self.status(t_ns, &state, &q, &law, vision_active, input.dropped_events));
        }

        // The command for this tick.
        let mut command = JointCommand {
            stamp: Stamp { t_ns: state.stamp.t_ns, seq: self.command_seq },
            tick: state.tick,
            n_joints: self.n as u32,
            mode: CommandMode::Velocity.code(),
            value: [0.0; MAX_JOINTS],
        };
        for i in 0..self.n.min(MAX_JOINTS) {
            command.value[i] = law.qdot[i];
        }
        self.command_seq += 1;
        out.command = Some(command);
        out.health = if self.faulted { HardwareHealth::Fault(faults) } else { HardwareHealth::Nominal };
        out.counters = self.counters;
        out
    }

    /// Keeps the goals and pokes that arrived until a usable joint state.
    fn queue_requests(&mut self, input: &CycleInput, out: &mut CycleOutput) {
        let tick = self.last_state_tick;
        for g in input.goals {
            if self.pending_goals.push_back(*g).is_err() {
                self.counters.rejected_requests += 1;
                self.event(out, CycleEvent::RequestDropped { id: g.goal_id, poke: false, tick });
            }
        }
        for p in input.pokes {
            if self.pending_pokes.push_back(*p).is_err() {
                self.counters.rejected_requests += 1;
                self.event(out, CycleEvent::RequestDropped { id: p.poke_id, poke: true, tick });
            }
        }
    }

    /// Drops the goals and pokes waiting for a usable state.
    fn drop_pending(&mut self, state: &JointState, out: &mut CycleOutput) {
        while let Some(g) = self.pending_goals.pop_front() {
            self.counters.rejected_requests += 1;
            self.event(out, CycleEvent::RequestDropped { id: g.goal_id, poke: false, tick: state.tick });
        }
        while let Some(p) = self.pending_pokes.pop_front() {
            self.counters.rejected_requests += 1;
            self.event(out, CycleEvent::RequestDropped { id: p.poke_id, poke: true, tick: state.tick });
        }
    }

    /// The fault bits of the state itself, and its joint vector.
    fn check_state(&self, state: &JointState) -> (u32, JointVector) {
        let n = self.n;
        let mut faults = 0u32;
        if state.n_joints as usize != n {
            faults |= controller_faults::JOINT_COUNT;
        }
        if state.position[..n.min(MAX_JOINTS)].iter().any(|v| !v.is_finite()) {
            faults |= controller_faults::BAD_STATE;
        }
        if self.cycles_since_state > self.stale_ticks {
            faults |= controller_faults::STALE_STATE;
        }
        let mut q = JointVector::zeros();
        for i in 0..n.min(MAX_JOINTS) {
            q[i] = state.position[i];
        }
        (faults, q)
    }

    /// The hardware's tick went backwards: the trajectories' clock is gone.
    /// Aborts the goal and the poke and holds where the tip is now.
    fn restart(&mut self, state: &JointState, q: &JointVector, previous_tick: u64, out: &mut CycleOutput) {
        self.event(out, CycleEvent::HardwareRestart { previous_tick, tick: state.tick });
        if let Some(g) = self.goal.take() {
            self.hold_tool = g.tool;
            self.hold_axis = g.axis;
            self.goal_state = GoalState::Aborted;
        }
        if let Some(ex) = self.poke.take() {
            self.hold_tool = (ex.request().tool as usize).min(self.chains.len() - 1);
            self.hold_axis = Vector3::new(0.0, 0.0, 1.0);
            let tip = self.chains[self.hold_tool].tip(q).position;
            self.poke_status(out, &ex, PokePhase::Aborted, PokeRejection::Fault, state, tip);
        }
        if self.mode == ControllerMode::Tracking {
            self.mode = ControllerMode::Holding;
        }
        self.hold_position = self.chains[self.hold_tool].tip(q).position;
        self.vision.clear_history();
        self.status_due = true;
    }

    /// Reports changes of the hardware's flags and rejected-command count.
    fn note_hardware_flags(&mut self, state: &JointState, out: &mut CycleOutput) {
        if state.flags != self.counters.hardware_flags {
            let rejected_commands = state.rejected_commands;
            self.event(out, CycleEvent::HardwareFlags { tick: state.tick, flags: state.flags, rejected_commands });
        }
        self.counters.hardware_flags = state.flags;
        self.counters.hardware_rejected_commands = state.rejected_commands;
    }

    /// Starts the goals that arrived, in order (each preempts the last).
    fn start_goals(&mut self, state: &JointState, q: &JointVector, out: &mut CycleOutput) {
        while let Some(new_goal) = self.pending_goals.pop_front() {
            let kind = GoalKind::from_code(new_goal.kind);
            if let Some(old) = self.goal.take() {
                self.event(out, CycleEvent::GoalPreempted { goal_id: old.id, tick: state.tick });
            }
            if let Some(ex) = self.poke.take() {
                let tip = self.chains[ex.request().tool as usize].tip(q).position;
                self.poke_status(out, &ex, PokePhase::Aborted, PokeRejection::Preempted, state, tip);
            }
            self.last_goal_id = new_goal.goal_id;
            let tool = (new_goal.tool as usize).min(self.chains.len() - 1);
            match kind {
                Some(GoalKind::Polyline) => self.start_polyline(&new_goal, tool, state, q, out),
                Some(GoalKind::Hold) => {
                    self.hold_tool = tool;
                    let tip = self.chains[tool].tip(q);
                    self.hold_position = tip.position;
                    let a = new_goal.axis;
                    self.hold_axis = Vector3::new(a[0], a[1], a[2]).normalize();
                    self.mode = ControllerMode::Holding;
                    self.goal_state = GoalState::Done;
                }
                Some(GoalKind::Stop) | None => {
                    self.mode = ControllerMode::Stopped;
                    self.goal_state = GoalState::Done;
                }
            }
            self.status_due = true;
        }
    }

    /// Starts a polyline goal from the tool's tip.
    fn start_polyline(&mut self, new_goal: &PusherGoal, tool: usize, state: &JointState, q: &JointVector, out: &mut CycleOutput) {
        let start = self.chains[tool].tip(q).position;
        let mut points: heapless::Vec<Vector3<f64>, MAX_WAYPOINTS> = heapless::Vec::new();
        for p in new_goal.points.iter().take(new_goal.n_points as usize) {
            let _ = points.push(Vector3::new(p[0], p[1], p[2]));
        }
        match PolylineTrajectory::new(start, &points, new_goal.speed) {
            Ok(trajectory) => {
                let a = new_goal.axis;
                self.goal = Some(ActiveGoal {
                    id: new_goal.goal_id,
                    tool,
                    trajectory,
                    axis: Vector3::new(a[0], a[1], a[2]).normalize(),
                    start_tick: state.tick,
                    sum_sq_error: 0.0,
                    samples: 0,
                });
                self.goal_state = GoalState::Active;
                self.mode = ControllerMode::Tracking;
                self.counters.goals_started += 1;
                self.event(out, CycleEvent::GoalStarted { goal_id: new_goal.goal_id, tick: state.tick, points: new_goal.n_points });
            }
            Err(_) => self.goal_state = GoalState::Aborted,
        }
    }

    /// Starts the pokes that arrived, in order (each preempts a goal or poke).
    fn start_pokes(&mut self, state: &JointState, q: &JointVector, out: &mut CycleOutput) {
        while let Some(req) = self.pending_pokes.pop_front() {
            let tool = (req.tool as usize).min(self.chains.len() - 1);
            let tip = self.chains[tool].tip(q).position;
            if let Some(old) = self.goal.take() {
                self.event(out, CycleEvent::GoalPreempted { goal_id: old.id, tick: state.tick });
                self.goal_state = GoalState::Aborted;
            }
            if let Some(ex) = self.poke.take() {
                self.poke_status(out, &ex, PokePhase::Aborted, PokeRejection::Preempted, state, tip);
            }
            if let Ok(ex) = PokeExecutor::start(&req, tip, self.travel_speed, state.tick) {
                self.poke = Some(ex);
                self.mode = ControllerMode::Tracking;
                self.hold_tool = tool;
                self.status_due = true;
            }
        }
    }

    /// A fault: abort the goal and the poke, fault mode, zero velocity.
    fn fault(&mut self, state: &JointState, q: &JointVector, faults: u32, out: &mut CycleOutput) -> LawResult {
        if !self.faulted {
            self.event(out, CycleEvent::Fault { tick: state.tick, faults });
            self.counters.faults += 1;
            self.status_due = true;
        }
        self.faulted = true;
        self.mode = ControllerMode::Fault;
        // The aborted goal's or poke's tool stays the active one, so the
        // status (and perception) follow the marker that is on the arm.
        if let Some(g) = self.goal.take() {
            self.hold_tool = g.tool;
            self.hold_axis = g.axis;
            self.goal_state = GoalState::Aborted;
        }
        if let Some(ex) = self.poke.take() {
            let tool = ex.request().tool as usize;
            let tip = self.chains[tool].tip(q).position;
            self.hold_tool = tool.min(self.chains.len() - 1);
            self.hold_axis = Vector3::new(0.0, 0.0, 1.0);
            self.poke_status(out, &ex, PokePhase::Aborted, PokeRejection::Fault, state, tip);
        }
        LawResult {
            qdot: JointVector::zeros(),
            target_position: self.hold_position,
            position_error: 0.0,
            axis_error: 0.0,
            tool: self.hold_tool,
            faults: 0,
        }
    }

    /// A usable state: leave the fault or start mode, follow the poke, the
    /// goal or the hold, and run the task controller.
    fn control(&mut self, state: &JointState, q: &JointVector, vision_active: bool, cut: Option<u64>, out: &mut CycleOutput) -> LawResult {
        if self.faulted {
            self.event(out, CycleEvent::FaultCleared { tick: state.tick });
            self.faulted = false;
            self.mode = ControllerMode::Holding;
            self.hold_position = self.chains[self.hold_tool].tip(q).position;
            self.status_due = true;
        }
        if self.mode == ControllerMode::Starting {
            self.hold_position = self.chains[self.hold_tool].tip(q).position;
            self.hold_axis = Vector3::new(0.0, 0.0, 1.0);
            self.mode = ControllerMode::Holding;
            self.status_due = true;
        }
        let mut tool = self.hold_tool;
        let target = if self.poke.is_some() {
            self.poke_target(state, q, cut, &mut tool, out)
        } else if self.goal.is_some() {
            self.goal_target(state, &mut tool, out)
        } else {
            TaskTarget { position: self.hold_position, velocity: Vector3::zeros(), axis: self.hold_axis }
        };
        if self.goal_state != GoalState::Active {
            self.goal = None;
        }
        let mut law = LawResult {
            qdot: JointVector::zeros(),
            target_position: target.position,
            position_error: 0.0,
            axis_error: 0.0,
            tool,
            faults: 0,
        };
        if self.mode != ControllerMode::Stopped {
            // With a fresh vision offset the task drives nominal + offset
            // (what the camera sees) to the target.
            let mut corrected = target;
            if vision_active && tool == self.vision.tool() {
                corrected.position -= self.vision.correction();
            }
            let o = self.controllers[tool].update(q, &corrected, 1e-3);
            law.qdot = o.qdot;
            law.position_error = o.position_error;
            law.axis_error = o.axis_error;
            law.faults |= o.flags;
            if let Some(g) = self.goal.as_mut() {
                g.sum_sq_error += law.position_error * law.position_error;
                g.samples += 1;
            }
        }
        if law.position_error > 5e-3 {
            law.faults |= controller_faults::TRACKING;
        }
        law
    }

    /// The poke's target this tick (takes a cut, publishes phase changes).
    fn poke_target(&mut self, state: &JointState, q: &JointVector, cut: Option<u64>, tool: &mut usize, out: &mut CycleOutput) -> TaskTarget {
        let Some(mut ex) = self.poke.take() else {
            return TaskTarget { position: self.hold_position, velocity: Vector3::zeros(), axis: self.hold_axis };
        };
        *tool = ex.request().tool as usize;
        // `poke_id` u64::MAX means "none" and cannot be cut.
        if let Some(id) = cut {
            if id != u64::MAX && id == ex.request().poke_id {
                ex.cut(state.tick);
            }
        }
        let step = ex.step(state.tick);
        if step.changed {
            let tip = self.chains[*tool].tip(q).position;
            self.poke_status(out, &ex, step.phase, PokeRejection::None, state, tip);
            self.event(out, CycleEvent::PokePhase { poke_id: ex.request().poke_id, tick: state.tick, phase: step.phase.code() });
        }
        if step.phase == PokePhase::Done {
            self.hold_position = step.position;
            self.hold_axis = Vector3::new(0.0, 0.0, 1.0);
            self.hold_tool = *tool;
            self.mode = ControllerMode::Holding;
            self.status_due = true;
        } else {
            self.poke = Some(ex);
        }
        TaskTarget { position: step.position, velocity: step.velocity, axis: Vector3::new(0.0, 0.0, 1.0) }
    }

    /// The goal's target this tick (ends the goal at its last point).
    fn goal_target(&mut self, state: &JointState, tool: &mut usize, out: &mut CycleOutput) -> TaskTarget {
        let Some(g) = self.goal.as_ref() else {
            return TaskTarget { position: self.hold_position, velocity: Vector3::zeros(), axis: self.hold_axis };
        };
        *tool = g.tool;
        let (p, v, done) = g.trajectory.sample(g.time_at(state.tick));
        let (id, axis, goal_tool, rms) = (g.id, g.axis, g.tool, g.rms_error());
        if done {
            self.event(out, CycleEvent::GoalDone { goal_id: id, tick: state.tick, rms_error_m: rms });
            self.counters.goals_done += 1;
            self.hold_position = p;
            self.hold_axis = axis;
            self.hold_tool = goal_tool;
            self.goal_state = GoalState::Done;
            self.mode = ControllerMode::Holding;
            self.status_due = true;
        }
        TaskTarget { position: p, velocity: if done { Vector3::zeros() } else { v }, axis }
    }

    /// The status of this cycle; starts a new status period.
    fn status(&mut self, t_ns: u64, state: &JointState, q: &JointVector, law: &LawResult, vision_active: bool, dropped: u64) -> ControllerStatus {
        let tip = self.chains[law.tool].tip(q);
        let status = ControllerStatus {
            stamp: Stamp { t_ns, seq: self.status_seq },
            tick: state.tick,
            mode: self.mode.code(),
            goal_state: self.goal_state.code(),
            goal_id: self.last_goal_id,
            faults: self.faults_period,
            tool: law.tool as u32,
            pusher_nominal: [tip.position.x, tip.position.y, tip.position.z],
            pusher_target: [law.target_position.x, law.target_position.y, law.target_position.z],
            position_error: law.position_error,
            axis_error: law.axis_error,
            cycles: self.counters.cycles,
            overruns: self.counters.overruns,
            max_wakeup_latency_ns: self.period_max_latency,
            dropped_log_records: self.counters.dropped_events + dropped,
            vision_offset: self.vision.reported(),
            vision_active: vision_active as u32,
            reserved: 0,
        };
        self.status_seq += 1;
        self.counters.max_latency_ns = self.counters.max_latency_ns.max(self.period_max_latency);
        self.period_max_latency = 0;
        self.faults_period = 0;
        self.status_due = false;
        status
    }

    /// Adds an event, or counts it as dropped.
    fn event(&mut self, out: &mut CycleOutput, event: CycleEvent) {
        if out.events.push(event).is_err() {
            self.counters.dropped_events += 1;
        }
    }

    /// Adds a poke status. `state`'s robot time is that of its tick; the
    /// push bounds are converted with it, so they are on the same clock in
    /// both modes.
    fn poke_status(&mut self, out: &mut CycleOutput, ex: &PokeExecutor, phase: PokePhase, reason: PokeRejection, state: &JointState, tip: Vector3<f64>) {
        let (t_ns, now_tick) = (state.stamp.t_ns, state.tick);
        let (a, b) = ex.push_ticks();
        let to_ns = |tick: u64| if tick == 0 { 0 } else { t_ns.saturating_sub(now_tick.saturating_sub(tick) * TICK_NS) };
        let status = PokeStatus {
            stamp: Stamp { t_ns, seq: self.poke_seq },
            poke_id: ex.request().poke_id,
            phase: phase.code(),
            reason: reason.code(),
            push_start_ns: to_ns(a),
            push_end_ns: to_ns(b),
            pusher: [tip.x, tip.y, tip.z],
        };
        self.poke_seq += 1;
        if out.poke_statuses.push(status).is_err() {
            self.counters.dropped_events += 1;
        }
    }
}
