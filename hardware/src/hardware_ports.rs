//! The hardware side's ports of the contract.

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use poke_contract::{
    joint_command, joint_command_ready, joint_state, joint_state_ready, Ipc, JointCommand, JointState, ProcessKind,
    ServiceOpenError, Stamp, JOINT_COMMAND, JOINT_COMMAND_READY, JOINT_STATE, JOINT_STATE_READY,
};
use poke_runtime::process::HeartbeatPublisher;
use std::time::Duration;

/// A port of the hardware side could not be created or used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PortError {
    /// The service could not be opened or created.
    #[error(transparent)]
    Service(#[from] ServiceOpenError),
    /// The service exists but the port on it could not be created.
    #[error("cannot create port {service}: {reason}")]
    Port {
        /// The service name.
        service: &'static str,
        /// iceoryx2's error, as text.
        reason: String,
    },
    /// Waiting on an event failed (other than by a termination signal).
    #[error("waiting on {service} failed: {reason}")]
    Wait {
        /// The service name.
        service: &'static str,
        /// iceoryx2's error, as text.
        reason: String,
    },
}

fn port_err<E: core::fmt::Debug>(service: &'static str) -> impl FnOnce(E) -> PortError {
    move |e| PortError::Port { service, reason: format!("{e:?}") }
}

/// Every port a process that claims to be the robot has: the `JointState`
/// publisher and its `joint_state_ready` notifier, the `JointCommand`
/// subscriber and its `joint_command_ready` listener, and the heartbeat
/// (process kind `Hardware`). Created together, before any loop: iceoryx2
/// connects lazily, and the loop must not pay for that.
pub struct HardwarePorts {
    heartbeat: HeartbeatPublisher,
    state_pub: Publisher<Ipc, JointState, ()>,
    state_ready: Notifier<Ipc>,
    command_sub: Subscriber<Ipc, JointCommand, ()>,
    command_ready: Listener<Ipc>,
    state_seq: u64,
}

impl HardwarePorts {
    /// Creates the heartbeat (state `Starting`) and the joint ports on `node`.
    pub fn create(node: &Node<Ipc>) -> Result<Self, PortError> {
        let heartbeat = HeartbeatPublisher::new(node, ProcessKind::Hardware)?;
        let state_pub = joint_state(node)?.publisher_builder().create().map_err(port_err(JOINT_STATE))?;
        let state_ready =
            joint_state_ready(node)?.notifier_builder().create().map_err(port_err(JOINT_STATE_READY))?;
        let command_sub = joint_command(node)?.subscriber_builder().create().map_err(port_err(JOINT_COMMAND))?;
        let command_ready =
            joint_command_ready(node)?.listener_builder().create().map_err(port_err(JOINT_COMMAND_READY))?;
        Ok(HardwarePorts { heartbeat, state_pub, state_ready, command_sub, command_ready, state_seq: 0 })
    }

    /// The heartbeat publisher (state, detail, counters).
    pub fn heartbeat(&mut self) -> &mut HeartbeatPublisher {
        &mut self.heartbeat
    }

    /// Publishes `state` as the state of `tick`, stamped with robot time
    /// `t_ns` and this publisher's next sequence number. Does not notify
    /// (see [`notify_state_ready`](Self::notify_state_ready)), so that other
    /// samples of the tick can be sent before subscribers wake.
    pub fn send_state(&mut self, mut state: JointState, tick: u64, t_ns: u64) {
        state.stamp = Stamp { t_ns, seq: self.state_seq };
        state.tick = tick;
        self.state_seq += 1;
        let _ = self.state_pub.send_copy(state);
    }

    /// Wakes the subscribers of the joint state (`joint_state_ready`).
    pub fn notify_state_ready(&self) {
        let _ = self.state_ready.notify();
    }

    /// [`send_state`](Self::send_state) then [`notify_state_ready`](Self::notify_state_ready).
    pub fn publish_state(&mut self, state: JointState, tick: u64, t_ns: u64) {
        self.send_state(state, tick, t_ns);
        self.notify_state_ready();
    }

    /// Connects subscribers that appeared since the last send, so that they
    /// get the history (the last state) without waiting for the next one.
    pub fn update_connections(&self) {
        let _ = self.state_pub.update_connections();
    }

    /// Hands every command received since the last call to `f`, oldest first.
    pub fn drain_commands(&self, mut f: impl FnMut(JointCommand)) {
        while let Ok(Some(sample)) = self.command_sub.receive() {
            f(*sample.payload());
        }
    }

    /// The newest command received since the last call (older ones are dropped).
    pub fn take_newest_command(&self) -> Option<JointCommand> {
        let mut newest = None;
        self.drain_commands(|c| newest = Some(c));
        newest
    }

    /// Waits up to `timeout` for a `joint_command_ready` notification;
    /// returns the number of notifications (0: the timeout passed). A
    /// termination signal interrupts the wait with an error.
    pub fn wait_for_command(&self, timeout: Duration) -> Result<u64, PortError> {
        self.command_ready
            .timed_wait(|_| {}, timeout)
            .map_err(|e| PortError::Wait { service: JOINT_COMMAND_READY, reason: format!("{e:?}") })
    }
}
