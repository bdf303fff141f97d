//! Pacing a lockstep simulator from a client: the one place that decides at
//! which ticks a client's waits look at the world (CONTRACT.md, "Timing
//! modes").

use poke_runtime::client::StepGate;
use poke_contract::*;
use std::time::Duration;

/// Frame period assumed before the client has measured one, ticks (30 Hz).
pub(crate) const DEFAULT_FRAME_TICKS: u64 = 33;

/// Lets simulated time pass for a client's wait loops.
pub(crate) struct Pacer {
    /// The step permits, and the newest joint state.
    pub(crate) gate: StepGate,
    /// The simulator waits for our permits (it was started parked).
    paced: bool,
    /// The tick the simulator is parked at, once paced.
    parked_at: u64,
    /// Wall-clock limit of one step.
    timeout: Duration,
}

impl Pacer {
    /// A pacer on `node`; `paced` if the simulator was started parked
    /// ([`crate::set::RunningSet::paced`]).
    pub(crate) fn new(node: &iceoryx2::node::Node<Ipc>, paced: bool, timeout: Duration) -> Result<Self, String> {
        Ok(Pacer { gate: StepGate::new(node).map_err(|e| e.to_string())?, paced, parked_at: 0, timeout })
    }

    /// The tick of the newest joint state: paced, the tick the simulator is
    /// parked at, after which what the client sends takes effect.
    pub(crate) fn tick(&mut self) -> u64 {
        self.gate.latest_state().map_or(0, |s| s.tick)
    }

    /// Lets time pass while a wait loop waits for something, once per loop.
    ///
    /// Paced: the simulator advances to the next multiple of `period_ticks`
    /// (the camera's frame period: a tick at which perception's results of
    /// a new frame are delivered) and parks there, with the controller done
    /// with that tick. Every wait then sees the world at the same ticks, and
    /// what it sends takes effect at the same ticks, in every run, however
    /// busy the machine is. Unpaced: sleeps 1 ms of wall time.
    pub(crate) fn pace(&mut self, period_ticks: u64) -> Result<(), String> {
        if !self.paced {
            std::thread::sleep(Duration::from_millis(1));
            return Ok(());
        }
        let period = period_ticks.max(1);
        let next = (self.parked_at / period + 1) * period;
        let state = self.gate.park_at(next, self.timeout).map_err(|e| format!("pacing the simulator to tick {next}: {e}"))?;
        self.parked_at = state.tick;
        Ok(())
    }

    /// Runs `work` with simulated time standing still (training, with the
    /// CPUs given to it). Paced, time stands still anyway between
    /// [`Pacer::pace`] calls; otherwise the simulator is held at its current
    /// tick and released after.
    pub(crate) fn parked<R>(&mut self, work: impl FnOnce() -> R) -> R {
        if self.paced {
            return work();
        }
        let tick = self.gate.latest_state().map(|s| s.tick);
        if let Some(tick) = tick {
            self.gate.hold_at(tick);
        }
        let r = work();
        self.gate.release();
        r
    }
}
