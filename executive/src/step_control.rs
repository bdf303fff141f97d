//! Step permits of a lockstep simulator, as the [`crate::Pacer`] uses them.

use poke_contract::JointState;
use poke_runtime::client::{ClientError, StepGate};
use std::time::Duration;

/// What pacing needs of a lockstep simulator: its newest joint state, and
/// permits to advance to a tick.
pub trait StepControl {
    /// The newest joint state seen.
    fn latest_state(&mut self) -> Option<JointState>;
    /// Permits the simulator up to `tick` and waits until it is parked there
    /// with the controller done with that tick ([`StepGate::park_at`]).
    fn park_at(&mut self, tick: u64, timeout: Duration) -> Result<JointState, ClientError>;
    /// Lets the simulator advance to `tick`, then park (no wait).
    fn hold_at(&mut self, tick: u64);
    /// Lets the simulator run freely.
    fn release(&mut self);
}

impl StepControl for StepGate {
    fn latest_state(&mut self) -> Option<JointState> {
        StepGate::latest_state(self)
    }
    fn park_at(&mut self, tick: u64, timeout: Duration) -> Result<JointState, ClientError> {
        StepGate::park_at(self, tick, timeout)
    }
    fn hold_at(&mut self, tick: u64) {
        StepGate::hold_at(self, tick)
    }
    fn release(&mut self) {
        StepGate::release(self)
    }
}
