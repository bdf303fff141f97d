//! What the binary hands the control cycle each cycle.

use poke_contract::{JointState, PokeRequest, PusherEstimate, PusherGoal};

/// The input of one [`crate::ControlCycle::step`]: what arrived since the
/// last cycle. Borrowed slices, so the binary fills fixed-size buffers.
#[derive(Debug, Clone, Copy, Default)]
pub struct CycleInput<'a> {
    /// The newest joint state received since the last cycle, if any.
    pub state: Option<JointState>,
    /// Goals the I/O thread validated and accepted, oldest first.
    pub goals: &'a [PusherGoal],
    /// Pokes the I/O thread validated and accepted, oldest first.
    pub pokes: &'a [PokeRequest],
    /// The latest `PokeCut`'s `poke_id`, if one arrived (applies now or never).
    pub cut: Option<u64>,
    /// Pusher estimates from perception, oldest first.
    pub vision: &'a [PusherEstimate],
    /// The controller's own monotonic clock at the cycle's wake-up, ns.
    pub now_ns: u64,
    /// Realtime mode: wake-up latency against the deadline, ns (0 in lockstep).
    pub wake_latency_ns: u64,
    /// Realtime mode: deadlines missed since the last cycle.
    pub overruns: u64,
    /// Realtime mode: this cycle started after its deadline (no sleep).
    pub late: bool,
    /// Events the binary could not pass on so far (its queue was full).
    pub dropped_events: u64,
}
