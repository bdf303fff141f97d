//! The velocity task controller (paper Sec. VI): pusher tip position as the
//! primary task, the cylinder axis direction by quaternion feedback in the
//! null space of the position task, and a posture term in the null space of
//! both (redundant arms only). Joint velocity and joint position limits are
//! enforced on the result. Allocation-free; one call per 1 kHz tick.

use crate::kinematic_chain::{JointVector, KinematicChain};
use poke_contract::MAX_JOINTS;
use crate::pseudo_inverse::PseudoInverse;
use nalgebra::{SMatrix, Vector2, Vector3};
use poke_contract::controller_faults::{BAD_STATE, JOINT_LIMIT, VELOCITY_SATURATED};
use poke_description::RobotDescription;

/// What the controller should achieve this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskTarget {
    /// Desired pusher tip position in `world`, m.
    pub position: Vector3<f64>,
    /// Feed-forward tip velocity in `world`, m/s.
    pub velocity: Vector3<f64>,
    /// Desired cylinder axis in `world` (normalised internally; must be non-zero).
    pub axis: Vector3<f64>,
}

/// The controller's answer for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Joint velocity command, rad/s (entries beyond `n` are 0).
    pub qdot: JointVector,
    /// |target position − tip position (nominal model)|, m (NaN on bad input).
    pub position_error: f64,
    /// Angle between the cylinder axis and its target, rad (NaN on bad input).
    pub axis_error: f64,
    /// Bits of `poke_contract::controller_faults`: `VELOCITY_SATURATED`,
    /// `JOINT_LIMIT`, and `BAD_STATE` when `q`, the target or `dt` is not
    /// finite (then `qdot` is 0).
    pub flags: u32,
}

/// Conditioning of the last update, for monitoring.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControllerDiagnostics {
    /// Smallest singular value of the 3×n position Jacobian, m/rad.
    pub position_sigma_min: f64,
    /// Smallest singular value of the axis Jacobian projected into the
    /// position task's null space (2×n), rad/rad.
    pub axis_sigma_min: f64,
    /// Uniform factor (≤ 1) applied to respect the joint velocity limits.
    pub velocity_scale: f64,
}

/// A controller could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ControllerError {
    /// The chain's joint count differs from the description's.
    #[error("chain.n = {chain}: must equal the description's joint count {description}")]
    JointCount {
        /// Joints of the chain.
        chain: usize,
        /// Joints of the description.
        description: usize,
    },
}


/// The velocity task controller. See the module documentation.
#[derive(Debug, Clone, Copy)]
pub struct TaskController {
    chain: KinematicChain,
    n: usize,
    q_min: JointVector,
    q_max: JointVector,
    v_max: JointVector,
    a_max: JointVector,
    q_ready: JointVector,
    position_gain: f64,
    axis_gain: f64,
    dls_damping: f64,
    dls_threshold: f64,
    null_space_gain: f64,
    max_tip_speed: f64,
    max_axis_rate: f64,
    margin: f64,
    limit_gain: f64,
    diagnostics: ControllerDiagnostics,
}

/// Two unit vectors orthogonal to unit `a` and to each other.
fn orthonormal_basis(a: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if a.x.abs() < 0.6 {
        Vector3::x()
    } else if a.y.abs() < 0.6 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let e1 = a.cross(&helper).normalize();
    let e2 = a.cross(&e1);
    (e1, e2)
}

/// Shortest-arc rotation from unit `a` to unit `b` as (angle, unit axis).
/// For antiparallel vectors the axis is any vector orthogonal to `a`.
pub fn shortest_arc(a: &Vector3<f64>, b: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let c = a.cross(b);
    let s = c.norm();
    let angle = s.atan2(a.dot(b));
    if s > 1e-12 {
        (angle, c / s)
    } else if a.dot(b) < 0.0 {
        (angle, orthonormal_basis(a).0)
    } else {
        (angle, Vector3::zeros())
    }
}

impl TaskController {
    /// Builds the controller for `chain` (normally `KinematicChain::nominal`)
    /// with the limits and gains of `desc`.
    pub fn new(desc: &RobotDescription, chain: KinematicChain) -> Result<Self, ControllerError> {
        let n = desc.joints.len();
        if chain.n() != n || n > MAX_JOINTS {
            return Err(ControllerError::JointCount {
                chain: chain.n(),
                description: n,
            });
        }
        let mut q_min = JointVector::zeros();
        let mut q_max = JointVector::zeros();
        let mut v_max = JointVector::zeros();
        let mut a_max = JointVector::zeros();
        let mut q_ready = JointVector::zeros();
        for (i, j) in desc.joints.iter().enumerate() {
            q_min[i] = j.min;
            q_max[i] = j.max;
            v_max[i] = j.max_velocity;
            a_max[i] = j.max_acceleration;
            q_ready[i] = desc.control.ready.get(i).copied().unwrap_or(j.home);
        }
        let c = &desc.control;
        Ok(TaskController {
            chain,
            n,
            q_min,
            q_max,
            v_max,
            a_max,
            q_ready,
            position_gain: c.position_gain,
            axis_gain: c.axis_gain,
            dls_damping: c.dls_damping,
            dls_threshold: c.dls_threshold,
            null_space_gain: c.null_space_gain,
            max_tip_speed: c.max_tip_speed,
            max_axis_rate: c.max_axis_rate,
            margin: c.joint_limit_margin,
            limit_gain: c.joint_limit_gain,
            diagnostics: ControllerDiagnostics::default(),
        })
    }

    /// The chain the controller works with.
    pub fn chain(&self) -> &KinematicChain {
        &self.chain
    }

    /// Replaces the chain (e.g. another tool); the joint count must stay the same.
    pub fn set_chain(&mut self, chain: KinematicChain) -> Result<(), ControllerError> {
        if chain.n() != self.n {
            return Err(ControllerError::JointCount {
                chain: chain.n(),
                description: self.n,
            });
        }
        self.chain = chain;
        Ok(())
    }

    /// Conditioning numbers of the last [`update`](Self::update).
    pub fn diagnostics(&self) -> ControllerDiagnostics {
        self.diagnostics
    }

    /// A target that holds the tip where it is at `q`, with cylinder axis `axis`.
    pub fn hold_target(&self, q: &JointVector, axis: Vector3<f64>) -> TaskTarget {
        TaskTarget {
            position: self.chain.tip(q).position,
            velocity: Vector3::zeros(),
            axis,
        }
    }

    fn bad(&mut self) -> ControlOutput {
        ControlOutput {
            qdot: JointVector::zeros(),
            position_error: f64::NAN,
            axis_error: f64::NAN,
            flags: BAD_STATE,
        }
    }

    /// One control cycle: joint velocities for joint positions `q` (rad) and
    /// `target`, with `dt` the control period (s).
    pub fn update(&mut self, q: &JointVector, target: &TaskTarget, dt: f64) -> ControlOutput {
        let n = self.n;
        let axis_norm = target.axis.norm();
        if !(dt.is_finite() && dt > 0.0)
            || q.iter().take(n).any(|x| !x.is_finite())
            || !target
                .position
                .iter()
                .chain(target.velocity.iter())
                .all(|x| x.is_finite())
            || !(axis_norm.is_finite() && axis_norm > 1e-9)
        {
            return self.bad();
        }
        let mut q = *q;
        for i in n..MAX_JOINTS {
            q[i] = 0.0;
        }
        let axis_d = target.axis / axis_norm;
        let (tip, jp, jw) = self.chain.tip_and_jacobian(&q);

        // Primary task: tip position, v = v_ff + Kp e (feedback capped at max tip speed).
        let e_p = target.position - tip.position;
        let mut fb = e_p * self.position_gain;
        let fb_norm = fb.norm();
        if fb_norm > self.max_tip_speed {
            fb *= self.max_tip_speed / fb_norm;
        }
        let v = target.velocity + fb;
        let p1 = PseudoInverse::<3>::new(&jp, self.dls_damping, self.dls_threshold);
        let qd1 = p1.damped * v;
        let n1 = p1.null_space_projector(&jp);

        // Secondary task: the cylinder axis, quaternion error feedback.
        // The error quaternion is the shortest arc from the current to the
        // desired axis, (cos θ/2, sin θ/2 k); ω = 2 K_a sin(θ/2) k. Only the two
        // components of ω orthogonal to the axis matter (rotation about the
        // cylinder axis is free), so the task Jacobian is [e1ᵀ; e2ᵀ] J_ω.
        let (angle, k) = shortest_arc(&tip.axis, &axis_d);
        let mut w = k * (2.0 * self.axis_gain * (0.5 * angle).sin());
        let w_norm = w.norm();
        if w_norm > self.max_axis_rate {
            w *= self.max_axis_rate / w_norm;
        }
        let (e1, e2) = orthonormal_basis(&tip.axis);
        let mut j2 = SMatrix::<f64, 2, MAX_JOINTS>::zeros();
        j2.set_row(0, &(e1.transpose() * jw));
        j2.set_row(1, &(e2.transpose() * jw));
        let w2 = Vector2::new(e1.dot(&w), e2.dot(&w));
        let j2n = j2 * n1;
        let p2 = PseudoInverse::<2>::new(&j2n, self.dls_damping, self.dls_threshold);
        let qd2 = n1 * (p2.damped * (w2 - j2 * qd1));
        let mut qdot = qd1 + qd2;

        // Posture in the null space of both tasks (acts only on redundant arms).
        if self.null_space_gain > 0.0 && n > 5 {
            let mut j12 = SMatrix::<f64, 5, MAX_JOINTS>::zeros();
            j12.fixed_rows_mut::<3>(0).copy_from(&jp);
            j12.fixed_rows_mut::<2>(3).copy_from(&j2);
            let p12 = PseudoInverse::<5>::new(&j12, 0.0, self.dls_threshold);
            let n12 = p12.null_space_projector(&j12);
            let mut dq = JointVector::zeros();
            for i in 0..n {
                // Normalised by the joint range so that every joint counts alike.
                let range = self.q_max[i] - self.q_min[i];
                dq[i] = (self.q_ready[i] - q[i]) / (0.5 * range);
            }
            qdot += n12 * dq * self.null_space_gain;
        }
        for i in n..MAX_JOINTS {
            qdot[i] = 0.0;
        }
        let mut flags = 0;

        // Joint velocity limits: scale the whole vector.
        let mut scale: f64 = 1.0;
        for i in 0..n {
            let a = qdot[i].abs();
            if a > self.v_max[i] {
                scale = scale.min(self.v_max[i] / a);
            }
        }
        if !qdot.iter().all(|x| x.is_finite()) {
            return self.bad();
        }
        if scale < 1.0 {
            qdot *= scale;
            flags |= VELOCITY_SATURATED;
        }

        // Joint position limits: no joint may move past (limit − margin); the
        // speed towards it is at most min(gain·d, √(2·a_max·d), d/dt) for a
        // remaining distance d, and a joint already inside the margin zone
        // may only move back out of it.
        for i in 0..n {
            let d_up = self.q_max[i] - self.margin - q[i];
            let d_lo = q[i] - (self.q_min[i] + self.margin);
            let upper = self.allowed_speed(d_up, i, dt);
            let lower = -self.allowed_speed(d_lo, i, dt);
            if qdot[i] > upper {
                qdot[i] = upper;
                flags |= JOINT_LIMIT;
            } else if qdot[i] < lower {
                qdot[i] = lower;
                flags |= JOINT_LIMIT;
            }
        }

        self.diagnostics = ControllerDiagnostics {
            position_sigma_min: p1.min_singular_value,
            axis_sigma_min: p2.min_singular_value,
            velocity_scale: scale,
        };
        ControlOutput {
            qdot,
            position_error: e_p.norm(),
            axis_error: angle,
            flags,
        }
    }

    /// Largest speed towards a limit that is `d` (rad) away.
    fn allowed_speed(&self, d: f64, i: usize, dt: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        // (The velocity limit is not part of this bound: it was applied by the
        // uniform scaling, and re-applying it per joint would flag JOINT_LIMIT
        // for a merely saturated joint.)
        (self.limit_gain * d).min((2.0 * self.a_max[i] * d).sqrt()).min(d / dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;

    #[test]
    fn secondary_term_leaves_the_tip_unchanged_to_first_order() {
        for desc in [hoap3(), pa10()] {
            let chain = KinematicChain::nominal(&desc, 0).unwrap();
            let mut rng = SplitMix64::new(21);
            let mut worst: f64 = 0.0;
            for _ in 0..200 {
                let q = random_q(&desc, &mut rng);
                let (jp, _) = chain.jacobian(&q);
                let p1 = PseudoInverse::<3>::new(&jp, desc.control.dls_damping, desc.control.dls_threshold);
                let n1 = p1.null_space_projector(&jp);
                let qd = JointVector::from_fn(|i, _| {
                    if i < desc.n_joints() {
                        rng.uniform(-1.0, 1.0)
                    } else {
                        0.0
                    }
                });
                let dq = n1 * qd;
                // Relative to what the same joint velocity would move the tip.
                let moved = (jp * qd).norm();
                worst = worst.max((jp * dq).norm() / moved.max(1e-9));
                // Integrated over a small step the tip moves only to second
                // order: far less than the same step of the unprojected qd.
                let h = 1e-4;
                let dp = (chain.tip(&(q + dq * h)).position - chain.tip(&q).position).norm();
                assert!(
                    dp < 1e-2 * moved * h,
                    "{}: tip moved {dp} for a null-space step of {h}",
                    desc.name
                );
            }
            println!("{}: max |J_p N qdot| / |J_p qdot| = {worst:.2e}", desc.name);
            assert!(worst < 1e-9, "{worst}");
        }
    }

    #[test]
    fn axis_task_moves_the_axis_without_moving_the_tip() {
        let desc = hoap3();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let mut ctl = TaskController::new(&desc, chain).unwrap();
        let q = ready_q(&desc);
        let tp = chain.tip(&q);
        // Ask for an axis 5° away (about a direction orthogonal to it), same position.
        let about = nalgebra::Unit::new_normalize(tp.axis.cross(&Vector3::new(0.3, -0.5, 0.1)));
        let tilt = nalgebra::UnitQuaternion::from_axis_angle(&about, 5f64.to_radians());
        let target = TaskTarget {
            position: tp.position,
            velocity: Vector3::zeros(),
            axis: tilt * tp.axis,
        };
        let out = ctl.update(&q, &target, 1e-3);
        assert!((out.axis_error - 5f64.to_radians()).abs() < 1e-9);
        assert!(out.position_error < 1e-12);
        let (jp, jw) = chain.jacobian(&q);
        let v_tip = jp * out.qdot;
        assert!(v_tip.norm() < 1e-9, "{v_tip}");
        // The axis turns towards the target at ≈ K_a·θ.
        println!(
            "{:?} flags {} qdot {}",
            ctl.diagnostics(),
            out.flags,
            out.qdot.transpose()
        );
        let w = jw * out.qdot;
        let adot = w.cross(&tp.axis);
        let (_, k) = shortest_arc(&tp.axis, &target.axis);
        let towards = k.cross(&tp.axis).normalize();
        let expected = 2.0 * desc.control.axis_gain * (2.5f64.to_radians()).sin();
        assert!(
            (adot.dot(&towards) - expected).abs() < 1e-6 * expected.max(1.0),
            "{} vs {expected}",
            adot.dot(&towards)
        );
    }

    #[test]
    fn velocity_limits_scale_the_whole_vector() {
        let desc = hoap3();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let mut ctl = TaskController::new(&desc, chain).unwrap();
        let q = ready_q(&desc);
        let tp = chain.tip(&q);
        let target = TaskTarget {
            position: tp.position,
            velocity: Vector3::new(5.0, 0.0, 0.0),
            axis: tp.axis,
        };
        let out = ctl.update(&q, &target, 1e-3);
        assert_ne!(out.flags & VELOCITY_SATURATED, 0);
        let vmax = desc.joints.iter().map(|j| j.max_velocity).collect::<Vec<_>>();
        let ratio = (0..5).map(|i| out.qdot[i].abs() / vmax[i]).fold(0.0, f64::max);
        assert!((ratio - 1.0).abs() < 1e-9, "{ratio}");
        // Direction preserved: the tip still moves along +x.
        let v = chain.jacobian(&q).0 * out.qdot;
        assert!(v.normalize().dot(&Vector3::x()) > 0.999, "{v}");
    }

    #[test]
    fn velocity_saturation_alone_does_not_flag_joint_limit() {
        // Regression: the joint-limit bound also contained the velocity limit,
        // so a joint scaled to exactly -max_velocity compared below it by
        // rounding and JOINT_LIMIT was raised far from any limit.
        for desc in [hoap3(), pa10()] {
            let chain = KinematicChain::nominal(&desc, 0).unwrap();
            let mut ctl = TaskController::new(&desc, chain).unwrap();
            let mut rng = SplitMix64::new(99);
            for k in 0..2000 {
                // Random configurations far enough inside every limit that the
                // slow-down zone allows the full joint speed.
                let mut q = JointVector::zeros();
                for (i, j) in desc.joints.iter().enumerate() {
                    let v = j.max_velocity;
                    let zone = (v / desc.control.joint_limit_gain).max(v * v / (2.0 * j.max_acceleration));
                    let m = (zone + desc.control.joint_limit_margin + 0.02).min(0.5 * (j.max - j.min));
                    q[i] = rng.uniform(j.min + m, j.max - m);
                }
                let tp = chain.tip(&q);
                let v = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)) * 20.0;
                let out = ctl.update(
                    &q,
                    &TaskTarget {
                        position: tp.position,
                        velocity: v,
                        axis: tp.axis,
                    },
                    1e-3,
                );
                assert_ne!(out.flags & VELOCITY_SATURATED, 0);
                assert_eq!(
                    out.flags & JOINT_LIMIT,
                    0,
                    "{} case {k}: flags {:#x}",
                    desc.name,
                    out.flags
                );
            }
        }
    }

    #[test]
    fn joint_at_its_limit_is_stopped() {
        let desc = hoap3();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let mut ctl = TaskController::new(&desc, chain).unwrap();
        let mut q = ready_q(&desc);
        let j = 3;
        q[j] = desc.joints[j].max - desc.control.joint_limit_margin;
        let tp = chain.tip(&q);
        for dir in [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
            -Vector3::z(),
        ] {
            let target = TaskTarget {
                position: tp.position,
                velocity: dir * 0.05,
                axis: tp.axis,
            };
            let out = ctl.update(&q, &target, 1e-3);
            assert!(out.qdot[j] <= 0.0, "{}", out.qdot[j]);
            if out.flags & JOINT_LIMIT != 0 {
                assert_eq!(out.qdot[j], 0.0);
            }
        }
    }

    #[test]
    fn bad_input_gives_zero_velocity_and_bad_state() {
        let desc = pa10();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let mut ctl = TaskController::new(&desc, chain).unwrap();
        let q = ready_q(&desc);
        let good = ctl.hold_target(&q, Vector3::z());
        let mut nan_q = q;
        nan_q[2] = f64::NAN;
        let zero_axis = TaskTarget {
            axis: Vector3::zeros(),
            ..good
        };
        let inf_pos = TaskTarget {
            position: Vector3::new(f64::INFINITY, 0.0, 0.0),
            ..good
        };
        for (q, t, dt) in [
            (nan_q, good, 1e-3),
            (q, zero_axis, 1e-3),
            (q, inf_pos, 1e-3),
            (q, good, 0.0),
            (q, good, f64::NAN),
        ] {
            let out = ctl.update(&q, &t, dt);
            assert_eq!(out.flags, BAD_STATE);
            assert_eq!(out.qdot, JointVector::zeros());
        }
    }

    #[test]
    fn wrong_joint_count_is_an_error() {
        let chain = KinematicChain::nominal(&pa10(), 0).unwrap();
        let e = TaskController::new(&hoap3(), chain).unwrap_err();
        assert_eq!(e.to_string(), "chain.n = 7: must equal the description's joint count 5");
    }
}
