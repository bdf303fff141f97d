//! A non-real-time client of the controller: send pusher goals, read the
//! controller status, wait for a goal to finish. Used by the launcher, the
//! learner and the system tests; a user's own tool can use it too.

use poke_contract::messages::*;
use poke_contract::services::{self, Ipc, ServiceOpenError};
use core::fmt;
use iceoryx2::node::Node;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use std::time::{Duration, Instant};

/// Why a client operation failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientError {
    /// No answer within the timeout.
    Timeout {
        /// What was waited for.
        what: &'static str,
        /// How long, s.
        waited_s: f64,
    },
    /// The controller rejected the goal.
    Rejected(GoalReply),
    /// The goal was aborted (fault, or preempted by another client's goal).
    Aborted {
        /// The goal.
        goal_id: u64,
        /// Fault bits of the status that reported the abort.
        faults: u32,
    },
    /// An iceoryx2 operation failed.
    Ipc(String),
    /// Termination was requested while waiting.
    Terminated,
    /// A process the client depends on died or froze while it waited (the
    /// text names the process, how it ended and what it was doing).
    Lost(String),
}

impl fmt::Display for ClientError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ClientError::Timeout { what, waited_s } => write!(f, "no {what} within {waited_s:.1} s"),
            ClientError::Rejected(r) => write!(
                f,
                "goal {} rejected: reason {:?} (point {}, value {}, limit {})",
                r.goal_id,
                GoalRejection::from_code(r.reason),
                r.index,
                r.value,
                r.limit
            ),
            ClientError::Aborted { goal_id, faults } => {
                write!(f, "goal {goal_id} aborted (fault bits {faults:#x})")
            }
            ClientError::Ipc(e) => write!(f, "iceoryx2: {e}"),
            ClientError::Terminated => write!(f, "terminated"),
            ClientError::Lost(why) => write!(f, "{why}"),
        }
    }
}

impl std::error::Error for ClientError {}

/// A client of rt_control's goal service and status topic.
pub struct ControllerClient {
    client: Client<Ipc, PusherGoal, (), GoalReply, ()>,
    status: Subscriber<Ipc, ControllerStatus, ()>,
    status_ready: Listener<Ipc>,
    latest: Option<ControllerStatus>,
    next_goal_id: u64,
}

impl ControllerClient {
    /// Creates the client's ports on `node`.
    pub fn new(node: &Node<Ipc>) -> Result<Self, ServiceOpenError> {
        let e = |service: &'static str| move |err: String| ServiceOpenError { service, reason: err };
        let client = services::pusher_goal(node)?
            .client_builder()
            .create()
            .map_err(|x| e(poke_contract::PUSHER_GOAL)(format!("{x:?}")))?;
        let status = services::controller_status(node)?
            .subscriber_builder()
            .create()
            .map_err(|x| e(poke_contract::CONTROLLER_STATUS)(format!("{x:?}")))?;
        let status_ready = services::controller_status_ready(node)?
            .listener_builder()
            .create()
            .map_err(|x| e(poke_contract::CONTROLLER_STATUS_READY)(format!("{x:?}")))?;
        // Goal ids unique per client: pid in the high bits.
        let next_goal_id = (std::process::id() as u64) << 32;
        Ok(ControllerClient { client, status, status_ready, latest: None, next_goal_id })
    }

    /// A fresh goal id.
    pub fn new_goal_id(&mut self) -> u64 {
        self.next_goal_id += 1;
        self.next_goal_id
    }

    /// Sends a goal and waits for the controller's reply.
    pub fn send_goal(&mut self, goal: &PusherGoal, timeout: Duration) -> Result<GoalReply, ClientError> {
        self.send_goal_watching(goal, timeout, || Ok(()))
    }

    /// [`send_goal`](Self::send_goal), running `alive` on every turn of the
    /// wait: its error (a process of the set died or froze) ends the wait as
    /// [`ClientError::Lost`].
    pub fn send_goal_watching(
        &mut self,
        goal: &PusherGoal,
        timeout: Duration,
        mut alive: impl FnMut() -> Result<(), String>,
    ) -> Result<GoalReply, ClientError> {
        let start = Instant::now();
        let pending = loop {
            match self.client.send_copy(*goal) {
                Ok(p) => break p,
                Err(e) => {
                    alive().map_err(ClientError::Lost)?;
                    if start.elapsed() > timeout {
                        return Err(ClientError::Ipc(format!("send goal: {e:?}")));
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
        };
        loop {
            match pending.receive() {
                Ok(Some(reply)) => {
                    let reply = *reply.payload();
                    return if reply.accepted == 1 { Ok(reply) } else { Err(ClientError::Rejected(reply)) };
                }
                Ok(None) => {}
                Err(e) => return Err(ClientError::Ipc(format!("receive reply: {e:?}"))),
            }
            alive().map_err(ClientError::Lost)?;
            if crate::process::termination_requested() {
                return Err(ClientError::Terminated);
            }
            if start.elapsed() > timeout {
                return Err(ClientError::Timeout { what: "goal reply", waited_s: timeout.as_secs_f64() });
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }

    /// Drains the status topic, showing `each` every status; the outcome of
    /// goal `goal_id` if a status reported it done or aborted, else `None`
    /// (for a client that lets time pass itself, e.g. a paced lockstep one).
    pub fn poll_goal(
        &mut self,
        goal_id: u64,
        mut each: impl FnMut(&ControllerStatus),
    ) -> Option<Result<ControllerStatus, ClientError>> {
        let mut result = None;
        self.poll_status(|s| {
            each(s);
            if s.goal_id == goal_id && result.is_none() {
                match GoalState::from_code(s.goal_state) {
                    Some(GoalState::Done) => result = Some(Ok(*s)),
                    Some(GoalState::Aborted) => result = Some(Err(ClientError::Aborted { goal_id, faults: s.faults })),
                    _ => {}
                }
            }
        });
        result
    }

    /// Drains the status topic; returns every status received, oldest first.
    pub fn poll_status(&mut self, mut each: impl FnMut(&ControllerStatus)) -> Option<ControllerStatus> {
        while let Ok(Some(s)) = self.status.receive() {
            each(s.payload());
            self.latest = Some(*s.payload());
        }
        self.latest
    }

    /// The latest status (after draining the topic).
    pub fn latest_status(&mut self) -> Option<ControllerStatus> {
        self.poll_status(|_| {})
    }

    /// Waits (on the status event) until `goal_id` is done; `each` sees every
    /// status on the way. Fails on abort, timeout (wall clock) or termination.
    pub fn wait_goal(
        &mut self,
        goal_id: u64,
        timeout: Duration,
        mut each: impl FnMut(&ControllerStatus),
    ) -> Result<ControllerStatus, ClientError> {
        let start = Instant::now();
        loop {
            if let Some(r) = self.poll_goal(goal_id, &mut each) {
                return r;
            }
            if crate::process::termination_requested() {
                return Err(ClientError::Terminated);
            }
            if start.elapsed() > timeout {
                return Err(ClientError::Timeout { what: "goal completion", waited_s: timeout.as_secs_f64() });
            }
            let _ = self.status_ready.timed_wait(|_| {}, Duration::from_millis(50));
        }
    }
}

/// Lockstep only: parks and releases simulated time with [`StepPermit`]s, so
/// that a client acts at a defined tick and a whole run is reproducible.
pub struct StepGate {
    permits: iceoryx2::port::publisher::Publisher<Ipc, StepPermit, ()>,
    permit_ready: iceoryx2::port::notifier::Notifier<Ipc>,
    states: Subscriber<Ipc, JointState, ()>,
    state_ready: Listener<Ipc>,
    /// The controller's commands, subscribed to by the first
    /// [`park_at`](Self::park_at) only: in realtime the controller's loop
    /// would otherwise connect to a subscriber it does not need.
    commands: Option<(Subscriber<Ipc, JointCommand, ()>, Listener<Ipc>)>,
    command_service: services::Topic<JointCommand>,
    command_event: services::Event,
    seq: u64,
    latest: Option<JointState>,
    answered: Option<u64>,
}

impl StepGate {
    /// Creates the gate's ports. Create it (and [`hold_at`](Self::hold_at) a
    /// tick) before the simulator starts to park it from tick 0.
    pub fn new(node: &Node<Ipc>) -> Result<Self, ServiceOpenError> {
        let e = |service: &'static str| move |err: String| ServiceOpenError { service, reason: err };
        let permits = services::sim_step_permit(node)?
            .publisher_builder()
            .create()
            .map_err(|x| e(poke_contract::SIM_STEP_PERMIT)(format!("{x:?}")))?;
        let permit_ready = services::sim_step_permit_ready(node)?
            .notifier_builder()
            .create()
            .map_err(|x| e(poke_contract::SIM_STEP_PERMIT_READY)(format!("{x:?}")))?;
        let states = services::joint_state(node)?
            .subscriber_builder()
            .create()
            .map_err(|x| e(poke_contract::JOINT_STATE)(format!("{x:?}")))?;
        let state_ready = services::joint_state_ready(node)?
            .listener_builder()
            .create()
            .map_err(|x| e(poke_contract::JOINT_STATE_READY)(format!("{x:?}")))?;
        Ok(StepGate {
            permits,
            permit_ready,
            states,
            state_ready,
            commands: None,
            command_service: services::joint_command(node)?,
            command_event: services::joint_command_ready(node)?,
            seq: 0,
            latest: None,
            answered: None,
        })
    }

    /// Lets the simulator advance until its tick is `tick`, then park.
    pub fn hold_at(&mut self, tick: u64) {
        let permit = StepPermit {
            stamp: Stamp { t_ns: crate::time::monotonic_ns(), seq: self.seq },
            until_tick: tick,
        };
        self.seq += 1;
        let _ = self.permits.send_copy(permit);
        let _ = self.permit_ready.notify();
    }

    /// Lets the simulator run freely.
    pub fn release(&mut self) {
        self.hold_at(u64::MAX);
    }

    /// The latest joint state seen.
    pub fn latest_state(&mut self) -> Option<JointState> {
        while let Ok(Some(s)) = self.states.receive() {
            self.latest = Some(*s.payload());
        }
        self.latest
    }

    /// Permits the simulator up to `tick` and waits until it is parked there;
    /// returns the joint state of that tick.
    pub fn run_until(&mut self, tick: u64, timeout: Duration) -> Result<JointState, ClientError> {
        self.wait_parked(tick, false, timeout, || Ok(()))
    }

    /// [`run_until`](Self::run_until), and with `answered` also until the
    /// controller's command of `tick` is out; `alive` runs on every turn of
    /// the wait (at least every 20 ms), its error ends it.
    fn wait_parked(
        &mut self,
        tick: u64,
        answered: bool,
        timeout: Duration,
        mut alive: impl FnMut() -> Result<(), String>,
    ) -> Result<JointState, ClientError> {
        self.hold_at(tick);
        let start = Instant::now();
        loop {
            if !answered || self.answered_tick().is_some_and(|a| a >= tick) {
                if let Some(s) = self.latest_state() {
                    if s.tick >= tick {
                        return Ok(s);
                    }
                }
            }
            alive().map_err(ClientError::Lost)?;
            if crate::process::termination_requested() {
                return Err(ClientError::Terminated);
            }
            if start.elapsed() > timeout {
                return Err(ClientError::Timeout { what: "simulator to reach the permitted tick", waited_s: timeout.as_secs_f64() });
            }
            // A simulator that subscribed after our last permit gets it only
            // when we update connections (iceoryx2 delivers history then).
            let _ = self.permits.update_connections();
            if let (true, Some((_, command_ready))) = (answered, &self.commands) {
                let _ = command_ready.timed_wait(|_| {}, Duration::from_millis(20));
            } else {
                let _ = self.state_ready.timed_wait(|_| {}, Duration::from_millis(20));
            }
        }
    }

    /// The newest tick the controller has answered with its command, since
    /// the first [`park_at`](Self::park_at).
    pub fn answered_tick(&mut self) -> Option<u64> {
        if let Some((commands, _)) = &self.commands {
            while let Ok(Some(c)) = commands.receive() {
                self.answered = Some(self.answered.map_or(c.tick, |a| a.max(c.tick)));
            }
        }
        self.answered
    }

    /// Permits the simulator up to `tick` and waits until it is parked there
    /// with the controller's command for `tick` sent: the controller has
    /// finished its cycle of `tick`, and every perception result the
    /// simulator delivered by then is published (CONTRACT.md, "Timing
    /// modes"). Whatever the client then sends (a goal or poke it waits the
    /// reply of, a cut, a reset) takes effect at tick `tick + 1`, in every
    /// run. Returns the joint state of `tick`. `tick` must lie beyond the
    /// tick the simulator was at when this was first called: the command
    /// topic keeps no history.
    pub fn park_at(&mut self, tick: u64, timeout: Duration) -> Result<JointState, ClientError> {
        self.park_at_watching(tick, timeout, || Ok(()))
    }

    /// [`park_at`](Self::park_at), running `alive` on every turn of the wait
    /// (at least every 20 ms): its error (a process of the set died or froze)
    /// ends the wait at once as [`ClientError::Lost`], where a dead
    /// simulator or controller would otherwise be noticed only at `timeout`.
    pub fn park_at_watching(
        &mut self,
        tick: u64,
        timeout: Duration,
        alive: impl FnMut() -> Result<(), String>,
    ) -> Result<JointState, ClientError> {
        if self.commands.is_none() {
            let sub = self.command_service.subscriber_builder().create();
            let listener = self.command_event.listener_builder().create();
            match (sub, listener) {
                (Ok(s), Ok(l)) => self.commands = Some((s, l)),
                (s, l) => {
                    return Err(ClientError::Ipc(format!(
                        "{}: {:?} / {}: {:?}",
                        poke_contract::JOINT_COMMAND,
                        s.err(),
                        poke_contract::JOINT_COMMAND_READY,
                        l.err()
                    )))
                }
            }
        }
        self.wait_parked(tick, true, timeout, alive)
    }
}
