//! What the control cycle hands back to the binary each cycle.

use crate::cycle_event::CycleEvent;
use poke_contract::{ControllerStatus, JointCommand, PokeStatus};

/// Most poke statuses one cycle publishes.
pub const MAX_POKE_STATUSES: usize = 16;
/// Most events one cycle reports (more are counted as dropped).
pub const MAX_EVENTS: usize = 32;

/// Running counts of the controller (the heartbeat's counters).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleCounters {
    /// Cycles run with a joint state.
    pub cycles: u64,
    /// Deadlines missed (realtime).
    pub overruns: u64,
    /// Cycles that started late or skipped deadlines (realtime).
    pub late_cycles: u64,
    /// Polyline goals started.
    pub goals_started: u64,
    /// Polyline goals completed.
    pub goals_done: u64,
    /// Transitions into the fault mode.
    pub faults: u64,
    /// Events lost (the cycle's and the binary's).
    pub dropped_events: u64,
    /// Largest wake-up latency reported in a status so far, ns.
    pub max_latency_ns: u64,
    /// Goals and pokes dropped because they reached the cycle during a fault.
    pub rejected_requests: u64,
    /// The hardware's `JointState::rejected_commands` of the newest state.
    pub hardware_rejected_commands: u64,
    /// The hardware's `JointState::flags` (`joint_flags`) of the newest state.
    pub hardware_flags: u32,
}

/// The health of the hardware as the cycle sees it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum HardwareHealth {
    /// No joint state yet.
    #[default]
    Waiting,
    /// Fresh, usable joint states.
    Nominal,
    /// Joint states stale or unusable (`faults` of `controller_faults`).
    Fault(u32),
}

/// The output of one [`crate::ControlCycle::step`], in publishing order:
/// poke statuses, then the controller status, then the joint command.
#[derive(Debug, Clone, Default)]
pub struct CycleOutput {
    /// Poke statuses to publish, in order.
    pub poke_statuses: heapless::Vec<PokeStatus, MAX_POKE_STATUSES>,
    /// The controller status, if one is due.
    pub status: Option<ControllerStatus>,
    /// The joint command for this cycle (none before the first joint state).
    /// Stamped with robot time; a realtime binary restamps it when it sends.
    pub command: Option<JointCommand>,
    /// Events for the I/O thread's log.
    pub events: heapless::Vec<CycleEvent, MAX_EVENTS>,
    /// Robot time of the state used, ns.
    pub robot_time_ns: u64,
    /// The counters after this cycle.
    pub counters: CycleCounters,
    /// The hardware's health after this cycle.
    pub health: HardwareHealth,
}
