//! Every timing rule of the contract, each defined once.
//!
//! CONTRACT.md ("Timing rules") states each rule with the same number; a
//! test (`contract/tests/layout.rs`) checks that the document's table and
//! [`ALL`] agree. A constant's unit is the end of its name: `_NS`
//! nanoseconds, `_TICKS` servo ticks of [`TICK_NS`], `_COUNT` a number.

macro_rules! timing_constants {
    ($($(#[$m:meta])* $name:ident = $value:expr;)+) => {
        $($(#[$m])* pub const $name: u64 = $value;)+
        /// Every constant of this module with its name, for tools and tests.
        pub const ALL: &[(&str, u64)] = &[$((stringify!($name), $name)),+];
    };
}

timing_constants! {
    /// The servo period of the hardware and of the controller: 1 ms (1 kHz).
    /// In realtime the hardware's tick advances by exactly one per period:
    /// the controller's trajectories run on the hardware tick.
    TICK_NS = 1_000_000;
    /// The controller faults with `STALE_STATE` when more than this many
    /// consecutive cycles pass without a `JointState` carrying a new tick (a
    /// repeated tick counts as no state). The default of the robot file's
    /// `servo.stale_state_ticks` (1..=100): a shorter gap pauses the
    /// trajectory (its clock is the hardware tick), a longer one faults.
    STALE_STATE_TICKS = 10;
    /// Realtime: the hardware accepts a `JointCommand` only if
    /// `k - COMMAND_MAX_AGE_TICKS <= tick <= k`, where k is the tick of its
    /// latest published `JointState`. Older is stale, newer is from the
    /// future (a controller still answering the hardware before a restart);
    /// both are rejected. Lockstep accepts only `tick == k`. Not
    /// configurable: every hardware accepts the same commands.
    COMMAND_MAX_AGE_TICKS = 5;
    /// Command watchdog: when no command was applied during the last this
    /// many ticks (`k - last applied tick > COMMAND_WATCHDOG_TICKS`, or none
    /// since start), the hardware holds (velocity 0) and sets
    /// `COMMAND_TIMEOUT` in `JointState.flags`. Not configurable.
    COMMAND_WATCHDOG_TICKS = 20;
    /// The controller publishes a `ControllerStatus` on every tick that is a
    /// multiple of this (100 Hz), and on every goal state change.
    STATUS_PERIOD_TICKS = 10;
    /// Every process publishes a `Heartbeat` at least this often (10 Hz,
    /// wall clock), and at once on a change of its state.
    HEARTBEAT_PERIOD_NS = 100_000_000;
    /// A client (the launcher and every command that starts a set) takes a
    /// process of its set whose newest heartbeat is older than this (wall
    /// clock, counted while the client is watching) for frozen: it names it
    /// and stops the run.
    HEARTBEAT_TIMEOUT_NS = 500_000_000;
    /// Visual servoing uses the vision offset for this long after the
    /// exposure of the pusher estimate that last updated it (robot time).
    VISION_OFFSET_MAX_AGE_NS = 300_000_000;
    /// Lockstep: with no command for this long (wall time), the hardware
    /// notifies `JOINT_STATE_READY` again without a new sample.
    LOCKSTEP_REANNOUNCE_NS = 100_000_000;
    /// Lockstep camera: the longest wait for perception's `FrameDone` of a
    /// frame when the simulator was started parked (a paced run), wall time.
    FRAME_DONE_WAIT_PARKED_NS = 10_000_000_000;
    /// Lockstep camera: the longest wait for a `FrameDone` otherwise, wall time.
    FRAME_DONE_WAIT_NS = 500_000_000;
    /// Lockstep camera: after this many `FrameDone` timeouts in a row the
    /// simulator stops waiting until perception has caught up.
    FRAME_DONE_TIMEOUTS_COUNT = 3;
    /// iceoryx2 `global.creation_timeout` of every domain: how long a process
    /// waits for a service another process is creating.
    SERVICE_CREATION_TIMEOUT_NS = 10_000_000_000;
    /// A process retries opening a service for this long (wall time) before
    /// it gives up: two processes creating a service at once can see it
    /// "hanging in creation" or "being created" for a moment.
    SERVICE_OPEN_RETRY_NS = 5_000_000_000;
}
