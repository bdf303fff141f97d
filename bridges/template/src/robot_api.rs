//! The seam to the real robot: what a bridge needs from the robot's own API.

use poke_contract::MAX_JOINTS;

/// A robot API call failed (a lost USB frame, a servo amplifier fault, ...).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RobotApiError {
    /// The robot did not answer within its cycle.
    #[error("robot API: no answer within the cycle ({what})")]
    Timeout {
        /// The call, e.g. `read_joints`.
        what: &'static str,
    },
    /// The robot reported a fault; `code` is its own error code.
    #[error("robot API: {what} failed with code {code}")]
    Failed {
        /// The call.
        what: &'static str,
        /// The robot's error code.
        code: i32,
    },
}

/// One reading of the encoders, in the contract's units and joint order
/// (the order of `[[joint]]` in the robot description).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointReading {
    /// Joint positions, rad (slots beyond the joint count: 0).
    pub position: [f64; MAX_JOINTS],
    /// Joint velocities, rad/s, as the robot estimates them from its
    /// encoders (or differentiated by the bridge).
    pub velocity: [f64; MAX_JOINTS],
}

/// What a real robot's API must offer the bridge. Both calls are made once
/// per 1 ms tick from the bridge's real-time loop, so they must not block
/// longer than a fraction of a millisecond, allocate or lock.
///
/// To adapt the bridge to a robot, implement this trait with the robot's
/// calls (Hoap-3: the USB frame exchange, encoders in pulses at 209 per
/// degree, speed commands in pulses per ms; PA-10: the servo board's
/// velocity mode) and give it to [`Bridge`](crate::Bridge) in `main.rs`
/// instead of [`LoopbackRobot`](crate::LoopbackRobot).
pub trait RobotApi {
    /// Number of joints the robot drives (must equal the description's).
    fn n_joints(&self) -> usize;

    /// Reads the encoders now: positions in rad, velocities in rad/s.
    fn read_joints(&mut self) -> Result<JointReading, RobotApiError>;

    /// Sends one joint velocity per joint, rad/s, already checked against
    /// the joint's velocity limit. All zeros is the hold; the robot follows
    /// the values until the next call.
    fn write_velocities(&mut self, velocity: &[f64]) -> Result<(), RobotApiError>;
}
