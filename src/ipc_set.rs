//! The running set over its iceoryx2 ports: what the executives see of it
//! ([`poke_executive::RunningSet`]).

use crate::set::RunningSet as Processes;
use iceoryx2::port::client::Client;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ZeroCopySend;
use poke_contract::*;
use poke_executive::{RealtimeClock, RunningSet, SetError, StepControl};
use poke_runtime::client::{ClientError, ControllerClient, StepGate};
use poke_runtime::process;
use std::time::{Duration, Instant};

/// Wall-clock limit of a poke request or an object reset, s.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// The supervised processes and the ports an executive uses.
pub struct IpcSet<'a> {
    procs: &'a mut Processes,
    poke: Client<Ipc, PokeRequest, (), PokeReply, ()>,
    poke_status: Subscriber<Ipc, PokeStatus, ()>,
    cut: Publisher<Ipc, PokeCut, ()>,
    /// The simulator's object reset; `None` in realtime (no sim-only service).
    reset: Option<Client<Ipc, SimReset, (), SimResetReply, ()>>,
    poses: Subscriber<Ipc, ObjectPoseEstimate, ()>,
    controller: ControllerClient,
    clock: Clock,
}

/// The set's clock: a lockstep simulator's step permits, or the hardware's
/// joint states in realtime (no permits).
pub enum Clock {
    /// Lockstep: step permits.
    Gate(StepGate),
    /// Realtime: no permits.
    Realtime(RealtimeClock),
}

impl Clock {
    /// The clock of a set on `node`: realtime if `realtime`.
    pub fn open(node: &iceoryx2::node::Node<Ipc>, realtime: bool) -> anyhow::Result<Clock> {
        Ok(if realtime { Clock::Realtime(RealtimeClock::new(node)?) } else { Clock::Gate(StepGate::new(node)?) })
    }

    fn control(&mut self) -> &mut dyn StepControl {
        match self {
            Clock::Gate(g) => g,
            Clock::Realtime(r) => r,
        }
    }
}

impl StepControl for Clock {
    fn latest_state(&mut self) -> Option<JointState> {
        self.control().latest_state()
    }
    fn park_at(&mut self, tick: u64, timeout: Duration) -> Result<JointState, ClientError> {
        self.control().park_at(tick, timeout)
    }
    fn hold_at(&mut self, tick: u64) {
        self.control().hold_at(tick)
    }
    fn release(&mut self) {
        self.control().release()
    }
}

impl<'a> IpcSet<'a> {
    /// Opens the ports on the launcher's node.
    pub fn open(procs: &'a mut Processes) -> anyhow::Result<Self> {
        let node = &procs.node;
        let poke = poke(node)?.client_builder().create().map_err(|e| anyhow::anyhow!("poke client: {e:?}"))?;
        let poke_status =
            poke_status(node)?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("poke status: {e:?}"))?;
        let cut = poke_cut(node)?.publisher_builder().create().map_err(|e| anyhow::anyhow!("poke cut: {e:?}"))?;
        let reset = match procs.realtime {
            true => None,
            false => Some(sim_reset(node)?.client_builder().create().map_err(|e| anyhow::anyhow!("sim reset client: {e:?}"))?),
        };
        let poses = object_pose(node)?.subscriber_builder().create().map_err(|e| anyhow::anyhow!("object pose: {e:?}"))?;
        let controller = ControllerClient::new(node)?;
        let clock = Clock::open(node, procs.realtime)?;
        Ok(IpcSet { procs, poke, poke_status, cut, reset, poses, controller, clock })
    }
}

/// A request-response call: send, then poll the pending response, with the
/// set checked on every turn ([`Processes::check`]): a dead or frozen
/// process ends the wait at once, named.
fn call<Req, Resp>(
    procs: &mut Processes,
    client: &Client<Ipc, Req, (), Resp, ()>,
    req: Req,
    what: &str,
    timeout: Duration,
) -> Result<Resp, SetError>
where
    Req: core::fmt::Debug + ZeroCopySend + Copy + 'static,
    Resp: core::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    let start = Instant::now();
    let pending = loop {
        match client.send_copy(req) {
            Ok(p) => break p,
            Err(e) => {
                procs.check()?;
                if start.elapsed() > timeout {
                    return Err(SetError::Ipc(format!("cannot send {what}: {e:?}")));
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    };
    loop {
        match pending.receive() {
            Ok(Some(r)) => return Ok(*r.payload()),
            Ok(None) => {}
            Err(e) => return Err(SetError::Ipc(format!("{what}: receive reply: {e:?}"))),
        }
        procs.check()?;
        if process::termination_requested() {
            return Err(SetError::Interrupted);
        }
        if start.elapsed() > timeout {
            return Err(SetError::Ipc(format!("no reply to {what} within {:.0} s", timeout.as_secs_f64())));
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

impl StepControl for IpcSet<'_> {
    fn latest_state(&mut self) -> Option<JointState> {
        self.clock.latest_state()
    }
    fn park_at(&mut self, tick: u64, timeout: Duration) -> Result<JointState, ClientError> {
        let procs = &mut *self.procs;
        match &mut self.clock {
            // Lockstep: the wait watches the set, so a dead or frozen process ends it, named.
            Clock::Gate(gate) => gate.park_at_watching(tick, timeout, || procs.check().map_err(|e| e.to_string())),
            Clock::Realtime(clock) => clock.park_at(tick, timeout),
        }
    }
    fn hold_at(&mut self, tick: u64) {
        self.clock.hold_at(tick)
    }
    fn release(&mut self) {
        self.clock.release()
    }
}

impl RunningSet for IpcSet<'_> {
    fn check(&mut self) -> Result<(), SetError> {
        self.procs.check()?;
        self.procs.monitor.poll();
        if process::termination_requested() {
            return Err(SetError::Interrupted);
        }
        Ok(())
    }
    fn receive_pose(&mut self) -> Option<ObjectPoseEstimate> {
        self.poses.receive().ok().flatten().map(|e| *e.payload())
    }
    fn receive_poke_status(&mut self) -> Option<PokeStatus> {
        self.poke_status.receive().ok().flatten().map(|s| *s.payload())
    }
    fn send_poke(&mut self, req: PokeRequest) -> Result<PokeReply, SetError> {
        call(self.procs, &self.poke, req, "poke request", REQUEST_TIMEOUT)
    }
    fn cut_poke(&mut self, poke_id: u64) -> bool {
        matches!(self.cut.send_copy(PokeCut { poke_id }), Ok(n) if n > 0)
    }
    fn reset_object(&mut self, req: SimReset) -> Result<SimResetReply, SetError> {
        match &self.reset {
            Some(reset) => call(self.procs, reset, req, "object reset", REQUEST_TIMEOUT),
            None => Err(SetError::Ipc("realtime: no simulator reset (the object is put back by hand)".into())),
        }
    }
    fn controller_status(&mut self) -> Option<ControllerStatus> {
        self.controller.latest_status()
    }
    fn new_goal_id(&mut self) -> u64 {
        self.controller.new_goal_id()
    }
    fn send_goal(&mut self, goal: &PusherGoal) -> Result<(), ClientError> {
        let procs = &mut *self.procs;
        self.controller.send_goal_watching(goal, REQUEST_TIMEOUT, || procs.check().map_err(|e| e.to_string())).map(|_| ())
    }
    fn poll_goal(&mut self, goal_id: u64) -> Option<Result<(), ClientError>> {
        self.controller.poll_goal(goal_id, |_| {}).map(|r| r.map(|_| ()))
    }
}

/// A [`StepGate`] whose waits check the set ([`Processes::check`]): for a
/// client that paces with its own gate (`poke calibrate`).
pub struct WatchedGate<'a> {
    gate: &'a mut Clock,
    procs: &'a mut Processes,
}

impl<'a> WatchedGate<'a> {
    /// `gate`, its waits watching `procs`.
    pub fn new(gate: &'a mut Clock, procs: &'a mut Processes) -> Self {
        WatchedGate { gate, procs }
    }
}

impl StepControl for WatchedGate<'_> {
    fn latest_state(&mut self) -> Option<JointState> {
        self.gate.latest_state()
    }
    fn park_at(&mut self, tick: u64, timeout: Duration) -> Result<JointState, ClientError> {
        let procs = &mut *self.procs;
        match &mut *self.gate {
            Clock::Gate(gate) => gate.park_at_watching(tick, timeout, || procs.check().map_err(|e| e.to_string())),
            Clock::Realtime(clock) => clock.park_at(tick, timeout),
        }
    }
    fn hold_at(&mut self, tick: u64) {
        self.gate.hold_at(tick)
    }
    fn release(&mut self) {
        self.gate.release()
    }
}
