//! Forward kinematics and Jacobians of a robot description's DH chain with
//! one of its tools, in fixed-size storage (no heap allocation per call).

use nalgebra::{Isometry3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};
use poke_contract::MAX_JOINTS;
use poke_description::{DhConvention, DhRow, RobotDescription};

/// The joint positions of a [`poke_contract::JointState`] as a [`JointVector`]
/// (joints beyond `n_joints` zero).
pub fn joint_vector(state: &poke_contract::JointState) -> JointVector {
    let mut q = JointVector::zeros();
    for i in 0..(state.n_joints as usize).min(MAX_JOINTS) {
        q[i] = state.position[i];
    }
    q
}

/// Joint positions or velocities; entries at and beyond the chain's `n()` are unused (0).
pub type JointVector = SVector<f64, MAX_JOINTS>;

/// A 3 × [`MAX_JOINTS`] Jacobian block; columns at and beyond `n()` are zero.
pub type Jacobian3 = SMatrix<f64, 3, MAX_JOINTS>;

/// Number of points returned by [`KinematicChain::joint_positions`] at most.
pub const MAX_ARM_POINTS: usize = MAX_JOINTS + 3;

/// Pose of the pusher tip in `world`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipPose {
    /// Tip position (centre of the cylinder's lower end face), m.
    pub position: Vector3<f64>,
    /// Unit cylinder axis, pointing from the tip up the cylinder.
    pub axis: Vector3<f64>,
    /// Orientation of the tip frame in `world`.
    pub rotation: UnitQuaternion<f64>,
}

/// Points along the arm in `world`, for drawing and occlusion tests.
///
/// `points[0]` is the base pose's origin, `points[1]` the chain's frame 0
/// (after `base.fixed_dh`), `points[1 + i]` the origin of DH frame *i*
/// (i = 1..=n; the last one is the flange), `points[n + 2]` the pusher tip.
/// Consecutive points are joined by rigid links (some links have length 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPoints {
    /// The points; entries at and beyond `count` repeat the tip.
    pub points: [Vector3<f64>; MAX_ARM_POINTS],
    /// Number of valid points, `n + 3`.
    pub count: usize,
}

impl ArmPoints {
    /// The valid points.
    pub fn as_slice(&self) -> &[Vector3<f64>] {
        &self.points[..self.count]
    }
}

/// A kinematic chain could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ChainError {
    /// The tool index is not a tool of the description.
    #[error("tool = {index}: must be < {count} (the number of tools of the description)")]
    Tool {
        /// The requested index.
        index: usize,
        /// Number of tools of the description.
        count: usize,
    },
    /// The description has no joint or more than [`MAX_JOINTS`].
    #[error("joints = {count}: must be in 1..={MAX_JOINTS}")]
    JointCount {
        /// The description's joint count.
        count: usize,
    },
}

/// The DH transform of one row.
fn dh_transform(convention: DhConvention, a: f64, alpha: f64, d: f64, theta: f64) -> Isometry3<f64> {
    let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha);
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
    match convention {
        // RotX(alpha) · TransX(a) · RotZ(theta) · TransZ(d)
        DhConvention::Modified => {
            let r = rx * rz;
            let t = Vector3::new(a, 0.0, 0.0) + r * Vector3::new(0.0, 0.0, d);
            Isometry3::from_parts(Translation3::from(t), r)
        }
        // RotZ(theta) · TransZ(d) · TransX(a) · RotX(alpha)
        DhConvention::Standard => {
            let (s, c) = theta.sin_cos();
            Isometry3::from_parts(Translation3::new(a * c, a * s, d), rz * rx)
        }
    }
}

/// A joint axis in `world`: a point on it and its unit direction.
#[derive(Debug, Clone, Copy)]
struct Axis {
    point: Vector3<f64>,
    dir: Vector3<f64>,
}

/// A serial revolute chain with one tool, built from a [`RobotDescription`].
///
/// Plain `Copy` data: 7 joint slots plus a count. All methods are
/// allocation-free and suitable for the 1 kHz loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicChain {
    n: usize,
    convention: DhConvention,
    base: Isometry3<f64>,
    base_dh: Isometry3<f64>,
    a: [f64; MAX_JOINTS],
    alpha: [f64; MAX_JOINTS],
    d: [f64; MAX_JOINTS],
    theta_offset: [f64; MAX_JOINTS],
    tool: Isometry3<f64>,
    tool_axis: Vector3<f64>,
    marker_height: f64,
    tool_index: usize,
}

impl KinematicChain {
    /// The nominal chain (the controller's model) with tool `tool`.
    pub fn nominal(desc: &RobotDescription, tool: usize) -> Result<Self, ChainError> {
        Self::build(desc, tool, false)
    }

    /// The simulator's "true" chain: the nominal one with `sim_error` added to
    /// every joint's `a`, `d` and theta offset. Equals the nominal chain when
    /// `sim_error.enabled` is false.
    pub fn perturbed(desc: &RobotDescription, tool: usize) -> Result<Self, ChainError> {
        Self::build(desc, tool, desc.sim_error.enabled)
    }

    fn build(desc: &RobotDescription, tool: usize, perturb: bool) -> Result<Self, ChainError> {
        let n = desc.joints.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(ChainError::JointCount { count: n });
        }
        let t = desc.tools.get(tool).ok_or(ChainError::Tool {
            index: tool,
            count: desc.tools.len(),
        })?;
        let mut a = [0.0; MAX_JOINTS];
        let mut alpha = [0.0; MAX_JOINTS];
        let mut d = [0.0; MAX_JOINTS];
        let mut theta_offset = [0.0; MAX_JOINTS];
        for (i, j) in desc.joints.iter().enumerate() {
            let e = |v: &Vec<f64>| if perturb { v.get(i).copied().unwrap_or(0.0) } else { 0.0 };
            a[i] = j.a + e(&desc.sim_error.delta_a);
            alpha[i] = j.alpha;
            d[i] = j.d + e(&desc.sim_error.delta_d);
            theta_offset[i] = j.theta_offset + e(&desc.sim_error.delta_theta);
        }
        let base_dh = match desc.base_dh {
            None => Isometry3::identity(),
            Some(DhRow { a, alpha, d, theta }) => dh_transform(desc.convention, a, alpha, d, theta),
        };
        let ax = Vector3::new(t.axis[0], t.axis[1], t.axis[2]);
        Ok(KinematicChain {
            n,
            convention: desc.convention,
            base: desc.base.isometry(),
            base_dh,
            a,
            alpha,
            d,
            theta_offset,
            tool: t.tip.isometry(),
            tool_axis: ax / ax.norm(),
            marker_height: t.marker_height,
            tool_index: tool,
        })
    }

    /// Number of joints.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Index of the tool in the description.
    pub fn tool_index(&self) -> usize {
        self.tool_index
    }

    /// The same arm with another tool of `desc` (keeps this chain's joint
    /// parameters, so a perturbed chain stays perturbed).
    pub fn with_tool(&self, desc: &RobotDescription, tool: usize) -> Result<Self, ChainError> {
        let t = desc.tools.get(tool).ok_or(ChainError::Tool {
            index: tool,
            count: desc.tools.len(),
        })?;
        let ax = Vector3::new(t.axis[0], t.axis[1], t.axis[2]);
        Ok(KinematicChain {
            tool: t.tip.isometry(),
            tool_axis: ax / ax.norm(),
            marker_height: t.marker_height,
            tool_index: tool,
            ..*self
        })
    }

    /// Walks the chain: fills the joint axes and returns the flange pose.
    fn walk(
        &self,
        q: &JointVector,
        axes: &mut [Axis; MAX_JOINTS],
        origins: &mut [Vector3<f64>; MAX_JOINTS],
    ) -> Isometry3<f64> {
        let mut t = self.base * self.base_dh;
        for i in 0..self.n {
            let theta = q[i] + self.theta_offset[i];
            let step = dh_transform(self.convention, self.a[i], self.alpha[i], self.d[i], theta);
            match self.convention {
                DhConvention::Modified => {
                    // Joint i turns about z of frame i; RotX·TransX come first,
                    // so the frame's origin before TransZ(d) lies on the axis.
                    t *= step;
                    axes[i] = Axis {
                        point: t.translation.vector,
                        dir: t.rotation * Vector3::z(),
                    };
                }
                DhConvention::Standard => {
                    // Joint i turns about z of frame i-1.
                    axes[i] = Axis {
                        point: t.translation.vector,
                        dir: t.rotation * Vector3::z(),
                    };
                    t *= step;
                }
            }
            origins[i] = t.translation.vector;
        }
        t
    }

    /// This chain with `delta` added to one of its parameters: joint `k`'s
    /// theta offset (rad) for `k < n()`, joint `k - n()`'s DH `d` (m) for
    /// `k < 2 n()`, joint `k - 2 n()`'s DH `a` (m) for `k < 3 n()`, the
    /// order of [`crate::JointErrorEstimate`]'s parameters. Unchanged for
    /// any other `k`.
    pub fn with_error(&self, k: usize, delta: f64) -> Self {
        let mut c = *self;
        let n = self.n;
        if k < n {
            c.theta_offset[k] += delta;
        } else if k < 2 * n {
            c.d[k - n] += delta;
        } else if k < 3 * n {
            c.a[k - 2 * n] += delta;
        }
        c
    }

    /// Pose of the last DH frame (the flange, where tools are mounted) in `world`.
    pub fn flange(&self, q: &JointVector) -> Isometry3<f64> {
        let mut axes = [Axis {
            point: Vector3::zeros(),
            dir: Vector3::zeros(),
        }; MAX_JOINTS];
        let mut origins = [Vector3::zeros(); MAX_JOINTS];
        self.walk(q, &mut axes, &mut origins)
    }

    /// Pose of the pusher tip frame in `world`.
    pub fn tip_isometry(&self, q: &JointVector) -> Isometry3<f64> {
        self.flange(q) * self.tool
    }

    /// Pusher tip position, cylinder axis and orientation in `world`.
    pub fn tip(&self, q: &JointVector) -> TipPose {
        let t = self.tip_isometry(q);
        TipPose {
            position: t.translation.vector,
            axis: t.rotation * self.tool_axis,
            rotation: t.rotation,
        }
    }

    /// Position of the pusher's colour marker in `world`: `tip + axis × marker_height`.
    pub fn marker_position(&self, q: &JointVector) -> Vector3<f64> {
        self.tip_and_marker(q).1
    }

    /// Tip and marker positions in `world`, from one walk of the chain.
    pub fn tip_and_marker(&self, q: &JointVector) -> (Vector3<f64>, Vector3<f64>) {
        let tp = self.tip(q);
        (tp.position, tp.position + tp.axis * self.marker_height)
    }

    /// Geometric Jacobian of the tip: (linear velocity, angular velocity) per
    /// joint velocity, in `world`. Columns at and beyond `n()` are zero.
    pub fn jacobian(&self, q: &JointVector) -> (Jacobian3, Jacobian3) {
        let mut axes = [Axis {
            point: Vector3::zeros(),
            dir: Vector3::zeros(),
        }; MAX_JOINTS];
        let mut origins = [Vector3::zeros(); MAX_JOINTS];
        let tip = (self.walk(q, &mut axes, &mut origins) * self.tool).translation.vector;
        let mut jp = Jacobian3::zeros();
        let mut jw = Jacobian3::zeros();
        for (i, ax) in axes.iter().enumerate().take(self.n) {
            jp.set_column(i, &ax.dir.cross(&(tip - ax.point)));
            jw.set_column(i, &ax.dir);
        }
        (jp, jw)
    }

    /// Tip pose and Jacobian in one walk of the chain.
    pub fn tip_and_jacobian(&self, q: &JointVector) -> (TipPose, Jacobian3, Jacobian3) {
        let mut axes = [Axis {
            point: Vector3::zeros(),
            dir: Vector3::zeros(),
        }; MAX_JOINTS];
        let mut origins = [Vector3::zeros(); MAX_JOINTS];
        let t = self.walk(q, &mut axes, &mut origins) * self.tool;
        let tip = t.translation.vector;
        let mut jp = Jacobian3::zeros();
        let mut jw = Jacobian3::zeros();
        for (i, ax) in axes.iter().enumerate().take(self.n) {
            jp.set_column(i, &ax.dir.cross(&(tip - ax.point)));
            jw.set_column(i, &ax.dir);
        }
        (
            TipPose {
                position: tip,
                axis: t.rotation * self.tool_axis,
                rotation: t.rotation,
            },
            jp,
            jw,
        )
    }

    /// Points along the arm (see [`ArmPoints`]).
    pub fn joint_positions(&self, q: &JointVector) -> ArmPoints {
        let mut axes = [Axis {
            point: Vector3::zeros(),
            dir: Vector3::zeros(),
        }; MAX_JOINTS];
        let mut origins = [Vector3::zeros(); MAX_JOINTS];
        let flange = self.walk(q, &mut axes, &mut origins);
        let tip = (flange * self.tool).translation.vector;
        let mut points = [tip; MAX_ARM_POINTS];
        points[0] = self.base.translation.vector;
        points[1] = (self.base * self.base_dh).translation.vector;
        points[2..(self.n + 2)].copy_from_slice(&origins[..self.n]);
        ArmPoints {
            points,
            count: self.n + 3,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;
    use nalgebra::{Matrix3, Rotation3};

    fn rx(a: f64) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::x_axis(), a)
    }
    fn rz(a: f64) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), a)
    }

    /// Hoap-3 right arm written by hand as a product of elementary rotations
    /// and translations (independent of the DH code): in the body frame
    /// (x forward, y left, z up) the shoulder sits at y = -0.111; q1 pitches
    /// about +y, q2 rolls, q3 twists about the upper arm, q4 bends the elbow,
    /// q5 twists about the forearm. At q = 0 the arm points forward (+x).
    fn hoap3_by_hand(desc: &RobotDescription, tool: usize, q: &[f64; 5]) -> (Vector3<f64>, Vector3<f64>) {
        let base = desc.base.isometry();
        let rb = base.rotation.to_rotation_matrix();
        let pb = base.translation.vector;
        // Frame 0 of the manual's table: RotX(-90°), then d = -0.111 m along
        // its z axis (= body +y), i.e. 0.111 m to the right.
        let r0 = rb * rx(-std::f64::consts::FRAC_PI_2);
        let shoulder = pb + r0 * Vector3::new(0.0, 0.0, -0.111);
        // Joint frames by hand. Manual: frame1 = RotZ(q1); frame2 = RotX(90) RotZ(q2+90);
        // frame3 = RotX(90) RotZ(q3+90) TransZ(0.111); frame4 = RotX(90) RotZ(q4);
        // completion: frame5 = RotX(-90) RotZ(q5) TransZ(0.171).
        let h = std::f64::consts::FRAC_PI_2;
        let r1 = r0 * rz(q[0]);
        let r2 = r1 * rx(h) * rz(q[1] + h);
        let r3 = r2 * rx(h) * rz(q[2] + h);
        let elbow = shoulder + r3 * Vector3::new(0.0, 0.0, 0.111);
        let r4 = r3 * rx(h) * rz(q[3]);
        let r5 = r4 * rx(-h) * rz(q[4]);
        let hand = elbow + r5 * Vector3::new(0.0, 0.0, 0.171);
        let t = &desc.tools[tool];
        let rt = r5 * Rotation3::from_euler_angles(t.tip.rpy[0], t.tip.rpy[1], t.tip.rpy[2]);
        let tip = hand + r5 * Vector3::new(t.tip.xyz[0], t.tip.xyz[1], t.tip.xyz[2]);
        (tip, rt * Vector3::new(t.axis[0], t.axis[1], t.axis[2]))
    }

    #[test]
    fn hoap3_forward_kinematics_matches_hand_written_product() {
        let desc = hoap3();
        let mut rng = SplitMix64::new(11);
        for tool in 0..desc.tools.len() {
            let chain = KinematicChain::nominal(&desc, tool).unwrap();
            for _ in 0..50 {
                let q = random_q(&desc, &mut rng);
                let (p, a) = hoap3_by_hand(&desc, tool, &[q[0], q[1], q[2], q[3], q[4]]);
                let tp = chain.tip(&q);
                assert!(
                    (tp.position - p).norm() < 1e-12,
                    "tool {tool} q {q:?}: {} vs {}",
                    tp.position,
                    p
                );
                assert!((tp.axis - a).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn hoap3_zero_pose_points_the_arm_forward_from_the_right_shoulder() {
        // Independent numbers: at q = 0 the arm is straight along body +x,
        // shoulder at body y = -0.111, length 0.111 + 0.171 = 0.282 m.
        let desc = hoap3();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let pts = chain.joint_positions(&JointVector::zeros());
        let body = desc.base.isometry();
        let inv = body.inverse();
        let shoulder = inv * nalgebra::Point3::from(pts.points[1]);
        let hand = inv * nalgebra::Point3::from(pts.points[6]);
        assert!(
            (shoulder.coords - Vector3::new(0.0, -0.111, 0.0)).norm() < 1e-12,
            "{shoulder}"
        );
        assert!(
            (hand.coords - Vector3::new(0.282, -0.111, 0.0)).norm() < 1e-12,
            "{hand}"
        );
        assert_eq!(pts.count, 8);
        let hand_at = |q: [f64; 5]| {
            let q = JointVector::from_iterator(q.iter().map(|d| d.to_radians()).chain([0.0, 0.0]));
            (inv * nalgebra::Point3::from(chain.joint_positions(&q).points[6])).coords
        };
        // Shoulder pitch +90°: the arm hangs down.
        let p = hand_at([90.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((p - Vector3::new(0.0, -0.111, -0.282)).norm() < 1e-12, "{p}");
        // ... and the elbow bent by -90° points the forearm forward.
        let p = hand_at([90.0, 0.0, 0.0, -90.0, 0.0]);
        assert!((p - Vector3::new(0.171, -0.111, -0.111)).norm() < 1e-12, "{p}");
        // Shoulder roll -90° from the forward pose: the arm points to the right.
        let p = hand_at([0.0, -90.0, 0.0, 0.0, 0.0]);
        assert!((p - Vector3::new(0.0, -0.111 - 0.282, 0.0)).norm() < 1e-12, "{p}");
        // Hand torsion does not move the hand end point.
        let p = hand_at([30.0, -20.0, 10.0, -40.0, 70.0]);
        let p0 = hand_at([30.0, -20.0, 10.0, -40.0, 0.0]);
        assert!((p - p0).norm() < 1e-12);
    }

    #[test]
    fn pa10_known_poses() {
        // Standard DH, all a = 0. At q = 0 the PA-10 stands straight up:
        // flange at base + (0, 0, 0.317 + 0.45 + 0.48 + 0.07).
        let desc = pa10();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let base = desc.base.isometry();
        let f0 = base.inverse() * chain.flange(&JointVector::zeros());
        assert!(
            (f0.translation.vector - Vector3::new(0.0, 0.0, 1.317)).norm() < 1e-12,
            "{}",
            f0.translation.vector
        );
        assert!((f0.rotation.to_rotation_matrix().matrix() - Matrix3::identity()).norm() < 1e-12);
        // q2 = +90°: with standard DH (alpha1 = -90°) the arm above the
        // shoulder swings about the shoulder pitch axis, which is -y after
        // RotX(-90°) of frame 1 ... compute: shoulder at z = 0.317, the rest of
        // the arm (1.0 m) then points along +x.
        let mut q = JointVector::zeros();
        q[1] = std::f64::consts::FRAC_PI_2;
        let f = base.inverse() * chain.flange(&q);
        assert!(
            (f.translation.vector - Vector3::new(1.0, 0.0, 0.317)).norm() < 1e-12,
            "{}",
            f.translation.vector
        );
        // q1 = 90° on top of that turns the horizontal arm to +y.
        q[0] = std::f64::consts::FRAC_PI_2;
        let f = base.inverse() * chain.flange(&q);
        assert!(
            (f.translation.vector - Vector3::new(0.0, 1.0, 0.317)).norm() < 1e-12,
            "{}",
            f.translation.vector
        );
        // Elbow at 90° (q4) from straight up: forearm + wrist (0.55 m) horizontal.
        let mut q = JointVector::zeros();
        q[3] = std::f64::consts::FRAC_PI_2;
        let f = base.inverse() * chain.flange(&q);
        let p = f.translation.vector;
        assert!(
            (p.z - 0.767).abs() < 1e-12 && ((p.x * p.x + p.y * p.y).sqrt() - 0.55).abs() < 1e-12,
            "{p}"
        );
    }

    #[test]
    fn pa10_matches_hand_written_standard_dh_product() {
        // Independent standard-DH product with rotation matrices:
        // T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha).
        let desc = pa10();
        let chain = KinematicChain::nominal(&desc, 0).unwrap();
        let mut rng = SplitMix64::new(5);
        for _ in 0..50 {
            let q = random_q(&desc, &mut rng);
            let base = desc.base.isometry();
            let mut r = base.rotation.to_rotation_matrix();
            let mut p = base.translation.vector;
            for (i, j) in desc.joints.iter().enumerate() {
                let th = q[i] + j.theta_offset;
                p += r * (Vector3::new(0.0, 0.0, j.d) + rz(th) * Vector3::new(j.a, 0.0, 0.0));
                r = r * rz(th) * rx(j.alpha);
            }
            let t = &desc.tools[0];
            let tip = p + r * Vector3::new(t.tip.xyz[0], t.tip.xyz[1], t.tip.xyz[2]);
            assert!((chain.tip(&q).position - tip).norm() < 1e-12);
        }
    }

    fn check_jacobian(desc: &RobotDescription, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        for tool in 0..desc.tools.len() {
            let chain = KinematicChain::nominal(desc, tool).unwrap();
            for _ in 0..30 {
                let q = random_q(desc, &mut rng);
                let (jp, jw) = chain.jacobian(&q);
                let h = 1e-6;
                for i in 0..MAX_JOINTS {
                    let mut qp = q;
                    let mut qm = q;
                    qp[i] += h;
                    qm[i] -= h;
                    let (tp, tm) = (chain.tip(&qp), chain.tip(&qm));
                    let dp = (tp.position - tm.position) / (2.0 * h);
                    // Angular velocity from the rotation difference.
                    let dr = tp.rotation * tm.rotation.inverse();
                    let w = dr.scaled_axis() / (2.0 * h);
                    if i >= chain.n() {
                        assert_eq!(jp.column(i).norm() + jw.column(i).norm(), 0.0);
                        assert!(dp.norm() < 1e-12);
                        continue;
                    }
                    assert!(
                        (jp.column(i) - dp).norm() < 1e-7,
                        "{} joint {i}: {} vs {}",
                        desc.name,
                        jp.column(i),
                        dp
                    );
                    assert!(
                        (jw.column(i) - w).norm() < 1e-7,
                        "{} joint {i}: {} vs {}",
                        desc.name,
                        jw.column(i),
                        w
                    );
                }
                let (tp, jp2, jw2) = chain.tip_and_jacobian(&q);
                assert_eq!(tp, chain.tip(&q));
                assert_eq!((jp2, jw2), (jp, jw));
            }
        }
    }

    #[test]
    fn hoap3_jacobian_matches_finite_differences() {
        check_jacobian(&hoap3(), 1);
    }

    #[test]
    fn pa10_jacobian_matches_finite_differences() {
        check_jacobian(&pa10(), 2);
    }

    #[test]
    fn perturbed_chain_differs_by_millimetres() {
        for desc in [hoap3(), pa10()] {
            let nom = KinematicChain::nominal(&desc, 0).unwrap();
            let per = KinematicChain::perturbed(&desc, 0).unwrap();
            let q = JointVector::from_iterator(desc.control.ready.iter().copied().chain(std::iter::repeat(0.0)));
            let d = (nom.tip(&q).position - per.tip(&q).position).norm();
            println!(
                "{}: |tip(nominal) - tip(perturbed)| at ready = {:.2} mm",
                desc.name,
                d * 1e3
            );
            assert!(d > 0.5e-3 && d < 30e-3, "{d}");
            let mut off = desc.clone();
            off.sim_error.enabled = false;
            assert_eq!(
                KinematicChain::perturbed(&off, 0).unwrap(),
                KinematicChain::nominal(&off, 0).unwrap()
            );
        }
    }

    #[test]
    fn bad_tool_index_is_an_error() {
        let desc = hoap3();
        let e = KinematicChain::nominal(&desc, 5).unwrap_err();
        assert_eq!(e, ChainError::Tool { index: 5, count: 2 });
        assert_eq!(
            e.to_string(),
            "tool = 5: must be < 2 (the number of tools of the description)"
        );
    }

    #[test]
    fn with_tool_equals_a_fresh_chain() {
        let desc = hoap3();
        let c0 = KinematicChain::perturbed(&desc, 0).unwrap();
        assert_eq!(
            c0.with_tool(&desc, 1).unwrap(),
            KinematicChain::perturbed(&desc, 1).unwrap()
        );
    }

    #[test]
    fn marker_is_above_the_tip_along_the_axis() {
        let desc = hoap3();
        let chain = KinematicChain::nominal(&desc, 1).unwrap();
        let q = random_q(&desc, &mut SplitMix64::new(3));
        let tp = chain.tip(&q);
        let m = chain.marker_position(&q);
        assert!(((m - tp.position) - tp.axis * desc.tools[1].marker_height).norm() < 1e-15);
    }
}
