//! A stand-in for the robot: a kinematic servo model.

use crate::robot_api::{JointReading, RobotApi, RobotApiError};
use poke_contract::MAX_JOINTS;
use poke_hardware::CommandLimits;

/// A kinematic servo model in place of a real robot: each joint's position
/// integrates the commanded velocity over one tick per [`read_joints`]
/// (`dt`, normally 1 ms), clamped to the joint limits; the velocity read
/// back is the commanded one, 0 when a limit stops it. No dynamics, no
/// encoder quantization: the simplest hardware that behaves as the contract
/// says, to run the bridge without a robot.
///
/// [`read_joints`]: RobotApi::read_joints
#[derive(Debug, Clone)]
pub struct LoopbackRobot {
    limits: CommandLimits,
    dt: f64,
    q: [f64; MAX_JOINTS],
    v: [f64; MAX_JOINTS],
    commanded: [f64; MAX_JOINTS],
}

impl LoopbackRobot {
    /// A robot with `limits`, at rest at `initial` (rad, clamped to the
    /// limits; missing joints at 0 clamped), advancing `dt` seconds per read.
    pub fn new(limits: CommandLimits, initial: &[f64], dt: f64) -> Self {
        let mut q = [0.0; MAX_JOINTS];
        for (i, qi) in q.iter_mut().enumerate().take(limits.n_joints()) {
            let j = limits.joint(i);
            *qi = initial.get(i).copied().unwrap_or(0.0).clamp(j.min, j.max);
        }
        LoopbackRobot { limits, dt, q, v: [0.0; MAX_JOINTS], commanded: [0.0; MAX_JOINTS] }
    }
}

impl RobotApi for LoopbackRobot {
    fn n_joints(&self) -> usize {
        self.limits.n_joints()
    }

    fn read_joints(&mut self) -> Result<JointReading, RobotApiError> {
        for i in 0..self.limits.n_joints() {
            let j = self.limits.joint(i);
            let q = self.q[i] + self.commanded[i] * self.dt;
            self.q[i] = q.clamp(j.min, j.max);
            self.v[i] = if q == self.q[i] { self.commanded[i] } else { 0.0 };
        }
        Ok(JointReading { position: self.q, velocity: self.v })
    }

    fn write_velocities(&mut self, velocity: &[f64]) -> Result<(), RobotApiError> {
        for i in 0..self.limits.n_joints() {
            let vm = self.limits.joint(i).max_velocity;
            // The validator clamped already; a real servo would clamp too.
            self.commanded[i] = velocity.get(i).copied().unwrap_or(0.0).clamp(-vm, vm);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use poke_hardware::JointLimits;

    fn robot() -> LoopbackRobot {
        let j = JointLimits { min: -1.0, max: 1.0, max_velocity: 2.0 };
        LoopbackRobot::new(CommandLimits::new(&[j; 2]).unwrap(), &[0.0, 0.5], 1e-3)
    }

    #[test]
    fn position_integrates_the_commanded_velocity() {
        let mut r = robot();
        r.write_velocities(&[1.0, -0.5]).unwrap();
        let mut reading = JointReading::default();
        for _ in 0..100 {
            reading = r.read_joints().unwrap();
        }
        assert!((reading.position[0] - 0.1).abs() < 1e-12, "{reading:?}");
        assert!((reading.position[1] - 0.45).abs() < 1e-12);
        assert_eq!(reading.velocity[..2], [1.0, -0.5]);
        r.write_velocities(&[0.0, 0.0]).unwrap();
        let held = r.read_joints().unwrap();
        assert_eq!(held.position[..2], reading.position[..2], "zero velocity holds");
    }

    #[test]
    fn limits_stop_the_joint() {
        let mut r = robot();
        r.write_velocities(&[5.0, 0.0]).unwrap(); // clamped to 2 rad/s
        let mut reading = r.read_joints().unwrap();
        assert!((reading.position[0] - 0.002).abs() < 1e-12);
        for _ in 0..1000 {
            reading = r.read_joints().unwrap();
        }
        assert_eq!((reading.position[0], reading.velocity[0]), (1.0, 0.0));
    }
}
