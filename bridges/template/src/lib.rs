//! A template of a hardware bridge: the process that stands where
//! `sim_robot` stands and talks to a real robot. It shows where the robot's
//! API plugs in ([`RobotApi`]: read the encoders, write joint velocities,
//! every 1 ms) and does everything else the contract (`contract/CONTRACT.md`)
//! asks of the hardware:
//!
//! - publishes a `JointState` every tick (`tick` +1 per ms, `stamp.t_ns`
//!   the `CLOCK_MONOTONIC` time of the reading) and notifies
//!   `joint_state_ready`;
//! - checks every `JointCommand` with `poke_hardware`'s validator
//!   (realtime: `COMMAND_MAX_AGE_TICKS`) and runs its watchdog
//!   (`COMMAND_WATCHDOG_TICKS`), holding on a rejection or a timeout;
//! - publishes its heartbeat (process kind hardware, the hardware counters).
//!
//! [`LoopbackRobot`] stands in for the robot (a kinematic servo model), so
//! the template runs and passes the conformance suite
//! (`tests/hardware_contract.rs`) without one. See `README.md` for adapting it.

#![deny(missing_docs)]

pub mod bridge;
pub mod loopback_robot;
pub mod robot_api;

pub use bridge::{Bridge, BridgeCounters, BridgeError};
pub use loopback_robot::LoopbackRobot;
pub use robot_api::{JointReading, RobotApi, RobotApiError};
