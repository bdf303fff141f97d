//! The hardware interface of poke: what every process that claims to be the
//! robot (the simulator, a bridge to the real Hoap-3 or PA-10) needs.
//!
//! - [`CommandValidator`] checks each [`JointCommand`](poke_contract::JointCommand)
//!   against the robot's joint count, limits and the tick timing, with typed
//!   [`CommandRejection`]s counted per kind in [`RejectionCounters`].
//! - [`CommandWatchdog`] says when commands stopped arriving for a stated
//!   number of ticks; the joints then hold.
//! - [`CommandGate`] puts the two together: given the newest command (or
//!   none) at a tick, it decides the [`ServoCommand`] the joints follow and
//!   the `JointState.flags` that report it.
//! - [`HardwarePorts`] are the hardware side's ports of the contract: the
//!   `JointState` publisher and its `joint_state_ready` notifier, the
//!   `JointCommand` subscriber and its listener, and the heartbeat, all
//!   created before any loop.
//!
//! The loop of a bridge, every 1 ms tick, on a thread set up once with
//! `poke_runtime::realtime_setup::apply` (SCHED_FIFO, memory locked, stack
//! pre-faulted, optional CPU pin; the simulator does the same):
//!
//! ```text
//! let state = read_encoders();                    // the robot's API
//! ports.send_state(state, tick, t_ns);            // JointState, stamped
//! ports.notify_state_ready();
//! let cmd = ports.take_newest_command();          // Option<JointCommand>
//! let outcome = gate.apply(cmd.as_ref(), tick);   // validate + watchdog
//! write_joint_velocities(gate.active());          // the robot's API
//! ```
//!
//! The algorithms ([`CommandValidator`], [`CommandWatchdog`], [`CommandGate`])
//! are plain structs without IPC; they use fixed-size storage only and do not
//! allocate, lock or log.

#![deny(missing_docs)]

pub mod command_gate;
pub mod command_limits;
pub mod command_rejection;
pub mod command_validator;
pub mod command_watchdog;
pub mod hardware_ports;
pub mod rejection_counters;
pub mod servo_command;
pub mod timing_mode;

pub use command_gate::{CommandGate, CommandOutcome};
pub use command_limits::{CommandLimits, JointLimits, LimitsError};
pub use command_rejection::CommandRejection;
pub use command_validator::CommandValidator;
pub use command_watchdog::CommandWatchdog;
pub use hardware_ports::{HardwarePorts, PortError};
pub use rejection_counters::RejectionCounters;
pub use servo_command::{ServoCommand, ServoMode, MAX_SERVO_JOINTS};
pub use timing_mode::TimingMode;
