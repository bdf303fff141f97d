//! Pacing a lockstep simulator from a client: the one place that decides at
//! which ticks a client's waits look at the world (CONTRACT.md, "Timing
//! modes").

use crate::step_control::StepControl;
use poke_runtime::client::ClientError;
use std::time::Duration;

/// Frame period assumed before the client has measured one, ticks (30 Hz).
pub const DEFAULT_FRAME_TICKS: u64 = 33;

/// Why pacing failed.
#[derive(Debug, thiserror::Error)]
#[error("{}", match reason {
    ClientError::Lost(why) => format!("{why} (while pacing the simulator to tick {tick})"),
    other => format!("pacing the simulator to tick {tick}: {other}"),
})]
pub struct PaceError {
    /// The tick the simulator was to reach.
    pub tick: u64,
    /// Why it did not (a process of the set died or froze: [`ClientError::Lost`]).
    pub reason: ClientError,
}

/// Lets simulated time pass for a client's wait loops.
#[derive(Debug, Clone)]
pub struct Pacer {
    /// The simulator waits for our permits (it was started parked).
    paced: bool,
    /// The tick the simulator is parked at, once paced.
    parked_at: u64,
    /// Wall-clock limit of one step.
    timeout: Duration,
    /// The clock may be held (a simulator that takes step permits); false
    /// in realtime, where the hardware's clock runs on and takes no permits.
    holds: bool,
}

impl Pacer {
    /// A pacer; `paced` if the simulator was started parked.
    pub fn new(paced: bool, timeout: Duration) -> Self {
        Pacer { paced, parked_at: 0, timeout, holds: true }
    }

    /// A pacer of a realtime set (hardware, or a simulator in realtime):
    /// waits sleep, and time is never held: no step permits are sent.
    pub fn realtime(timeout: Duration) -> Self {
        Pacer { paced: false, parked_at: 0, timeout, holds: false }
    }

    /// Whether the clock is the hardware's, running on in wall-clock time
    /// ([`Pacer::realtime`]).
    pub fn is_realtime(&self) -> bool {
        !self.holds
    }

    /// Whether the simulator waits for this client's permits.
    pub fn paced(&self) -> bool {
        self.paced
    }

    /// The tick of the newest joint state: paced, the tick the simulator is
    /// parked at, after which what the client sends takes effect.
    pub fn tick(&self, gate: &mut impl StepControl) -> u64 {
        gate.latest_state().map_or(0, |s| s.tick)
    }

    /// Lets time pass while a wait loop waits for something, once per loop.
    ///
    /// Paced: the simulator advances to the next multiple of `period_ticks`
    /// (the camera's frame period: a tick at which perception's results of
    /// a new frame are delivered) and parks there, with the controller done
    /// with that tick. Every wait then sees the world at the same ticks, and
    /// what it sends takes effect at the same ticks, in every run, however
    /// busy the machine is. Unpaced and realtime: sleeps 1 ms of wall time.
    pub fn pace(&mut self, gate: &mut impl StepControl, period_ticks: u64) -> Result<(), PaceError> {
        if !self.paced {
            std::thread::sleep(Duration::from_millis(1));
            return Ok(());
        }
        let period = period_ticks.max(1);
        let next = (self.parked_at / period + 1) * period;
        let state = gate.park_at(next, self.timeout).map_err(|reason| PaceError { tick: next, reason })?;
        self.parked_at = state.tick;
        Ok(())
    }

    /// Runs `work` with simulated time standing still (training, with the
    /// CPUs given to it). Paced, time stands still anyway between
    /// [`Pacer::pace`] calls; otherwise the simulator is held at its current
    /// tick and released after. Realtime, the robot holds its pose while
    /// `work` runs, and time runs on.
    pub fn parked<R>(&mut self, gate: &mut impl StepControl, work: impl FnOnce() -> R) -> R {
        if self.paced || !self.holds {
            return work();
        }
        let tick = gate.latest_state().map(|s| s.tick);
        if let Some(tick) = tick {
            gate.hold_at(tick);
        }
        let r = work();
        gate.release();
        r
    }
}
