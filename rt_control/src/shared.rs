//! State shared between the real-time and the I/O thread: atomics and
//! bounded lock-free queues only.

use crossbeam::queue::ArrayQueue;
use poke_runtime::realtime_setup::AppliedScheduling;
use poke_runtime::timing_statistics::SampleQueue;
use poke_contract::{PokeRequest, PusherGoal};
use rt_control::{CycleCounters, CycleEvent, HardwareHealth};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

/// Goals accepted by the I/O thread and not yet taken by the cycle.
pub const GOAL_QUEUE: usize = 8;
/// Pokes accepted by the I/O thread and not yet taken by the cycle.
pub const POKE_QUEUE: usize = 4;
/// Events of the cycle not yet printed.
const EVENT_QUEUE: usize = 256;

/// Hardware health codes of [`Shared::health`].
pub mod health {
    /// No joint state yet.
    pub const WAITING: u32 = 0;
    /// Fresh joint states.
    pub const NOMINAL: u32 = 1;
    /// Stale or unusable joint states.
    pub const FAULT: u32 = 2;
}

/// What the threads share.
pub struct Shared {
    /// All ports of the real-time thread are created.
    pub ready: AtomicBool,
    /// The real-time thread has ended.
    pub stopped: AtomicBool,
    /// Robot time of the last state used, ns.
    pub robot_time_ns: AtomicU64,
    /// [`health`] code of the hardware as the cycle sees it.
    pub health: AtomicU32,
    /// Fault bits of the last faulted cycle.
    pub fault_bits: AtomicU32,
    /// The hardware's `JointState::flags` of the newest state.
    pub hardware_flags: AtomicU32,
    /// The hardware's `JointState::rejected_commands` of the newest state.
    pub hardware_rejected: AtomicU64,
    counters: [AtomicU64; 8],
    /// Events the real-time thread could not queue.
    pub dropped_events: AtomicU64,
    /// Realtime mode: `poke_id + 1` of the latest `PokeCut` the I/O thread
    /// received and the loop has not taken (0: none). (In lockstep the loop
    /// reads the cut topic itself.)
    pub cut_poke: AtomicU64,
    /// Goals to the real-time thread.
    pub goals: ArrayQueue<PusherGoal>,
    /// Pokes to the real-time thread.
    pub pokes: ArrayQueue<PokeRequest>,
    /// Events from the real-time thread.
    pub events: ArrayQueue<CycleEvent>,
    /// Realtime: one timing sample per cycle, to the I/O thread's aggregator.
    pub timing: SampleQueue,
    /// The real-time thread's scheduling: SCHED_FIFO priority, 0 if normal.
    pub fifo_priority: AtomicU32,
}

impl Default for Shared {
    fn default() -> Self {
        Shared {
            ready: AtomicBool::new(false),
            stopped: AtomicBool::new(false),
            robot_time_ns: AtomicU64::new(0),
            health: AtomicU32::new(health::WAITING),
            fault_bits: AtomicU32::new(0),
            hardware_flags: AtomicU32::new(0),
            hardware_rejected: AtomicU64::new(0),
            counters: Default::default(),
            dropped_events: AtomicU64::new(0),
            cut_poke: AtomicU64::new(0),
            goals: ArrayQueue::new(GOAL_QUEUE),
            pokes: ArrayQueue::new(POKE_QUEUE),
            events: ArrayQueue::new(EVENT_QUEUE),
            timing: SampleQueue::default(),
            fifo_priority: AtomicU32::new(0),
        }
    }
}

impl Shared {
    /// Publishes the cycle's counters and health (real-time thread).
    pub fn store(&self, robot_time_ns: u64, c: &CycleCounters, hw: HardwareHealth) {
        self.robot_time_ns.store(robot_time_ns, Ordering::Relaxed);
        let values = [c.cycles, c.overruns, c.goals_started, c.goals_done, c.faults, c.dropped_events, c.max_latency_ns, c.late_cycles];
        for (slot, v) in self.counters.iter().zip(values) {
            slot.store(v, Ordering::Relaxed);
        }
        let (code, bits) = match hw {
            HardwareHealth::Waiting => (health::WAITING, 0),
            HardwareHealth::Nominal => (health::NOMINAL, 0),
            HardwareHealth::Fault(bits) => (health::FAULT, bits),
        };
        self.fault_bits.store(bits, Ordering::Relaxed);
        self.hardware_flags.store(c.hardware_flags, Ordering::Relaxed);
        self.hardware_rejected.store(c.hardware_rejected_commands, Ordering::Relaxed);
        self.health.store(code, Ordering::Relaxed);
    }

    /// Notes the scheduling the real-time thread got.
    pub fn set_scheduling(&self, granted: AppliedScheduling) {
        self.fifo_priority.store(granted.fifo_priority(), Ordering::Relaxed);
    }

    /// The scheduling the real-time thread got.
    pub fn scheduling(&self) -> AppliedScheduling {
        AppliedScheduling::from_priority(self.fifo_priority.load(Ordering::Relaxed))
    }

    /// Queues an event for printing, counting it if the queue is full.
    pub fn push_event(&self, event: CycleEvent) {
        if self.events.push(event).is_err() {
            self.dropped_events.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Heartbeat counters, in the order CONTRACT.md lists them: cycles,
    /// overruns, goals started, goals done, faults, dropped log records,
    /// max wake-up latency, late cycles.
    pub fn counters(&self) -> [u64; 8] {
        let mut out = [0; 8];
        for (o, c) in out.iter_mut().zip(&self.counters) {
            *o = c.load(Ordering::Relaxed);
        }
        out[5] += self.dropped_events.load(Ordering::Relaxed);
        out
    }

    /// Prints the queued events.
    pub fn drain_events(&self) {
        while let Some(event) = self.events.pop() {
            eprintln!("rt_control: {event}");
        }
    }
}
