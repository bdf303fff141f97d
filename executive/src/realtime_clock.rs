//! The clock of a realtime set as the [`crate::Pacer`] sees it: the
//! hardware's joint states, and no step permits.

use crate::step_control::StepControl;
use iceoryx2::node::Node;
use iceoryx2::port::subscriber::Subscriber;
use poke_contract::*;
use poke_runtime::client::ClientError;
use std::time::Duration;

/// The hardware's clock in realtime: the newest [`JointState`] of
/// `poke/hw/joint_state`. It opens no step-permit port (the hardware, or a
/// simulator in realtime, takes none): holding and parking are refused or
/// do nothing.
pub struct RealtimeClock {
    states: Subscriber<Ipc, JointState, ()>,
    latest: Option<JointState>,
}

impl RealtimeClock {
    /// Subscribes to the joint states on `node`.
    pub fn new(node: &Node<Ipc>) -> Result<Self, ServiceOpenError> {
        let states = joint_state(node)?
            .subscriber_builder()
            .create()
            .map_err(|e| ServiceOpenError { service: JOINT_STATE, reason: format!("{e:?}") })?;
        Ok(RealtimeClock { states, latest: None })
    }
}

impl StepControl for RealtimeClock {
    fn latest_state(&mut self) -> Option<JointState> {
        while let Ok(Some(s)) = self.states.receive() {
            self.latest = Some(*s.payload());
        }
        self.latest
    }
    /// Refused: the hardware's clock cannot be parked.
    fn park_at(&mut self, _tick: u64, _timeout: Duration) -> Result<JointState, ClientError> {
        Err(ClientError::Ipc("realtime: the hardware takes no step permits (the clock cannot be parked)".into()))
    }
    /// Nothing: the hardware's clock runs on.
    fn hold_at(&mut self, _tick: u64) {}
    /// Nothing: the hardware's clock runs on.
    fn release(&mut self) {}
}
