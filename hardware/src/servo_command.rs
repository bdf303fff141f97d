//! The checked command the joint servos follow.

/// Largest number of joints of a command (the contract's `MAX_JOINTS`).
pub const MAX_SERVO_JOINTS: usize = poke_contract::MAX_JOINTS;

/// How a [`ServoCommand`]'s values are to be followed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServoMode {
    /// Values are joint velocities, rad/s.
    Velocity,
    /// Values are joint positions, rad.
    Position,
}

/// A checked command for the joint servos (see [`CommandValidator`](crate::CommandValidator)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoCommand {
    /// Velocity or position mode.
    pub mode: ServoMode,
    /// Per joint velocity (rad/s) or position (rad); slots beyond the joint count are ignored.
    pub value: [f64; MAX_SERVO_JOINTS],
}

impl ServoCommand {
    /// Zero velocity on every joint: what the servos do without a valid command.
    pub const fn hold() -> Self {
        ServoCommand { mode: ServoMode::Velocity, value: [0.0; MAX_SERVO_JOINTS] }
    }

    /// A velocity command (rad/s); missing joints get 0, extra values are ignored.
    pub fn velocity(v: &[f64]) -> Self {
        let mut value = [0.0; MAX_SERVO_JOINTS];
        for (d, s) in value.iter_mut().zip(v) {
            *d = *s;
        }
        ServoCommand { mode: ServoMode::Velocity, value }
    }

    /// A position command (rad); missing joints get 0, extra values are ignored.
    pub fn position(q: &[f64]) -> Self {
        let mut value = [0.0; MAX_SERVO_JOINTS];
        for (d, s) in value.iter_mut().zip(q) {
            *d = *s;
        }
        ServoCommand { mode: ServoMode::Position, value }
    }
}
