//! What the control cycle reports to the I/O thread: fixed-size records,
//! no strings, printed off the real-time thread.

use core::fmt;
use poke_contract::PokePhase;

/// An event of one control cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CycleEvent {
    /// A polyline goal started.
    GoalStarted {
        /// The goal.
        goal_id: u64,
        /// Hardware tick.
        tick: u64,
        /// Its number of points.
        points: u32,
    },
    /// A polyline goal reached its end.
    GoalDone {
        /// The goal.
        goal_id: u64,
        /// Hardware tick.
        tick: u64,
        /// RMS tracking error over the goal, m.
        rms_error_m: f64,
    },
    /// A goal was replaced by a newer goal or a poke.
    GoalPreempted {
        /// The goal.
        goal_id: u64,
        /// Hardware tick.
        tick: u64,
    },
    /// A goal or poke that reached the cycle while the hardware was stale or
    /// faulted was dropped, never started.
    RequestDropped {
        /// `goal_id` or `poke_id`.
        id: u64,
        /// True for a poke, false for a goal.
        poke: bool,
        /// Hardware tick of the last state.
        tick: u64,
    },
    /// A poke entered a phase.
    PokePhase {
        /// The poke.
        poke_id: u64,
        /// Hardware tick.
        tick: u64,
        /// [`PokePhase`] code.
        phase: u32,
    },
    /// The joint state became unusable (bits of `controller_faults`).
    Fault {
        /// Hardware tick of the last state.
        tick: u64,
        /// The fault bits.
        faults: u32,
    },
    /// The joint state is usable again.
    FaultCleared {
        /// Hardware tick.
        tick: u64,
    },
    /// The hardware's tick went backwards (the hardware restarted): the goal
    /// or poke was aborted and the controller holds.
    HardwareRestart {
        /// The last tick before the restart.
        previous_tick: u64,
        /// The first tick after it.
        tick: u64,
    },
    /// Hardware flags (`joint_flags`) changed.
    HardwareFlags {
        /// Hardware tick.
        tick: u64,
        /// The new flags.
        flags: u32,
        /// Commands the hardware rejected so far.
        rejected_commands: u64,
    },
}

impl fmt::Display for CycleEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            CycleEvent::GoalStarted { goal_id, tick, points } => {
                write!(f, "tick {tick}: goal {goal_id} started ({points} points)")
            }
            CycleEvent::GoalDone { goal_id, tick, rms_error_m } => write!(
                f,
                "tick {tick}: goal {goal_id} done, RMS tracking error {:.3} mm",
                rms_error_m * 1e3
            ),
            CycleEvent::GoalPreempted { goal_id, tick } => {
                write!(f, "tick {tick}: goal {goal_id} preempted by a new goal")
            }
            CycleEvent::RequestDropped { id, poke, tick } => write!(
                f,
                "tick {tick}: {} {id} dropped: it arrived while the hardware was stale or faulted",
                if poke { "poke" } else { "goal" }
            ),
            CycleEvent::PokePhase { poke_id, tick, phase } => write!(
                f,
                "tick {tick}: poke {poke_id} {:?}",
                PokePhase::from_code(phase).unwrap_or(PokePhase::Aborted)
            ),
            CycleEvent::Fault { tick, faults } => write!(f, "tick {tick}: fault bits {faults:#x}"),
            CycleEvent::FaultCleared { tick } => write!(f, "tick {tick}: faults cleared"),
            CycleEvent::HardwareRestart { previous_tick, tick } => write!(
                f,
                "tick {tick}: the hardware tick went back from {previous_tick} (restart): goal aborted, holding"
            ),
            CycleEvent::HardwareFlags { tick, flags, rejected_commands } => write!(
                f,
                "tick {tick}: hardware flags {flags:#x}, {rejected_commands} command(s) rejected by the hardware"
            ),
        }
    }
}
