//! The joint limits a command is checked against.

use crate::servo_command::MAX_SERVO_JOINTS;
use poke_description::RobotDescription;

/// The limits of one joint that a command must respect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit, rad.
    pub min: f64,
    /// Upper position limit, rad (> `min`).
    pub max: f64,
    /// Velocity limit, rad/s (> 0).
    pub max_velocity: f64,
}

/// Why joint limits were refused. Display names the field, the value and the allowed range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LimitsError {
    /// The joint count is 0 or above [`MAX_SERVO_JOINTS`].
    #[error("joint count = {n}: must be in 1..={MAX_SERVO_JOINTS}")]
    JointCount {
        /// Number of joints given.
        n: usize,
    },
    /// A joint limit is out of its range.
    #[error("joint[{joint}].{field} = {value} {unit}: {rule}")]
    Joint {
        /// Joint index.
        joint: usize,
        /// Field name.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// Unit of the value.
        unit: &'static str,
        /// The rule, e.g. `must be finite and > 0`.
        rule: &'static str,
    },
}

impl JointLimits {
    /// Checks the limits of joint `joint`.
    pub fn validate(&self, joint: usize) -> Result<(), LimitsError> {
        let err = |field, value, unit, rule| Err(LimitsError::Joint { joint, field, value, unit, rule });
        if !self.min.is_finite() {
            return err("min", self.min, "rad", "must be finite");
        }
        if !self.max.is_finite() || self.max <= self.min {
            return err("max", self.max, "rad", "must be finite and > min");
        }
        if !(self.max_velocity.is_finite() && self.max_velocity > 0.0) {
            return err("max_velocity", self.max_velocity, "rad/s", "must be finite and > 0");
        }
        Ok(())
    }
}

/// The limits of every joint of a robot, in fixed-size storage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandLimits {
    n_joints: usize,
    min: [f64; MAX_SERVO_JOINTS],
    max: [f64; MAX_SERVO_JOINTS],
    max_velocity: [f64; MAX_SERVO_JOINTS],
}

impl CommandLimits {
    /// Limits of each joint (validated).
    pub fn new(joints: &[JointLimits]) -> Result<Self, LimitsError> {
        let n = joints.len();
        if n == 0 || n > MAX_SERVO_JOINTS {
            return Err(LimitsError::JointCount { n });
        }
        let mut l = CommandLimits {
            n_joints: n,
            min: [0.0; MAX_SERVO_JOINTS],
            max: [0.0; MAX_SERVO_JOINTS],
            max_velocity: [0.0; MAX_SERVO_JOINTS],
        };
        for (i, j) in joints.iter().enumerate() {
            j.validate(i)?;
            l.min[i] = j.min;
            l.max[i] = j.max;
            l.max_velocity[i] = j.max_velocity;
        }
        Ok(l)
    }

    /// The limits of a robot description's joints (`robots/*.toml`).
    pub fn from_description(desc: &RobotDescription) -> Result<Self, LimitsError> {
        let n = desc.joints.len();
        if n > MAX_SERVO_JOINTS {
            return Err(LimitsError::JointCount { n });
        }
        let mut joints = [JointLimits { min: 0.0, max: 0.0, max_velocity: 0.0 }; MAX_SERVO_JOINTS];
        for (l, j) in joints.iter_mut().zip(&desc.joints) {
            *l = JointLimits { min: j.min, max: j.max, max_velocity: j.max_velocity };
        }
        Self::new(&joints[..n])
    }

    /// Number of joints of the robot.
    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    /// The limits of joint `i` (`i < n_joints`).
    pub fn joint(&self, i: usize) -> JointLimits {
        JointLimits { min: self.min[i], max: self.max[i], max_velocity: self.max_velocity[i] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_bad_limits_naming_field_and_value() {
        let ok = JointLimits { min: -1.0, max: 1.0, max_velocity: 2.0 };
        assert_eq!(CommandLimits::new(&[]).unwrap_err().to_string(), "joint count = 0: must be in 1..=7");
        assert_eq!(CommandLimits::new(&[ok; 8]).unwrap_err(), LimitsError::JointCount { n: 8 });
        let e = CommandLimits::new(&[ok, JointLimits { max: -2.0, ..ok }]).unwrap_err();
        assert_eq!(e.to_string(), "joint[1].max = -2 rad: must be finite and > min");
        let e = CommandLimits::new(&[JointLimits { max_velocity: f64::NAN, ..ok }]).unwrap_err();
        assert_eq!(e.to_string(), "joint[0].max_velocity = NaN rad/s: must be finite and > 0");
        let l = CommandLimits::new(&[ok, ok]).unwrap();
        assert_eq!(l.n_joints(), 2);
        assert_eq!(l.joint(1), ok);
    }

    #[test]
    fn the_repository_robots_give_their_joint_limits() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        for name in ["hoap3", "pa10"] {
            let desc = RobotDescription::load(&root.join(format!("robots/{name}.toml"))).unwrap();
            let l = CommandLimits::from_description(&desc).unwrap();
            assert_eq!(l.n_joints(), desc.joints.len());
            for (i, j) in desc.joints.iter().enumerate() {
                assert_eq!(l.joint(i), JointLimits { min: j.min, max: j.max, max_velocity: j.max_velocity });
            }
        }
    }
}
