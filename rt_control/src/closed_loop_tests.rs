//! Closed-loop kinematic tests of the controller with the robot files, and
//! (ignored) exploration tools used to design the Hoap-3 tools.

use poke_kinematics::{JointVector, KinematicChain};
use poke_kinematics::PolylineTrajectory;
use poke_kinematics::{TaskController, TaskTarget};
use crate::test_support::*;
use nalgebra::Vector3;
use poke_contract::controller_faults::{JOINT_LIMIT, VELOCITY_SATURATED};
use poke_description::RobotDescription;

/// A kinematic servo model: first-order velocity lag with the description's
/// time constant, and encoders quantized to its pulses per degree.
struct ServoModel {
    q: JointVector,
    v: JointVector,
    alpha: f64,
    pulses_per_rad: f64,
}

impl ServoModel {
    fn new(desc: &RobotDescription, q: JointVector, dt: f64) -> Self {
        ServoModel {
            q,
            v: JointVector::zeros(),
            alpha: 1.0 - (-dt / desc.servo.time_constant).exp(),
            pulses_per_rad: desc.servo.pulses_per_degree * 180.0 / std::f64::consts::PI,
        }
    }
    fn measured(&self) -> JointVector {
        self.q.map(|x| (x * self.pulses_per_rad).round() / self.pulses_per_rad)
    }
    fn step(&mut self, cmd: &JointVector, dt: f64) {
        let v0 = self.v;
        self.v += (cmd - self.v) * self.alpha;
        self.q += (v0 + self.v) * (0.5 * dt);
    }
}

/// Tracking statistics of one measured trajectory.
#[derive(Debug, Default)]
struct Tracking {
    rms_error: f64,
    max_error: f64,
    max_axis_tilt_deg: f64,
    max_true_offset: f64,
    flags: u32,
    samples: usize,
    final_q: JointVector,
    min_sigma_pos: f64,
    min_sigma_axis: f64,
    max_speed_fraction: f64,
    min_limit_distance_deg: f64,
}

/// Runs the controller against the servo model along `points` from the
/// current tip position at `speed`, holding the axis vertical, then `settle`
/// seconds more. Errors are taken against the nominal model; `truth` (the
/// perturbed chain) only reports how far the simulator's tip would be off.
fn run(
    desc: &RobotDescription,
    ctl: &mut TaskController,
    servo: &mut ServoModel,
    truth: &KinematicChain,
    points: &[Vector3<f64>],
    speed: f64,
    settle: f64,
) -> Tracking {
    let dt = 1e-3;
    let chain = *ctl.chain();
    let start = chain.tip(&servo.q).position;
    let traj = PolylineTrajectory::new(start, points, speed).unwrap();
    let n_ticks = ((traj.duration() + settle) / dt).ceil() as usize;
    let mut st = Tracking {
        min_sigma_pos: f64::INFINITY,
        min_sigma_axis: f64::INFINITY,
        min_limit_distance_deg: f64::INFINITY,
        ..Tracking::default()
    };
    let mut sum_sq = 0.0;
    for k in 0..n_ticks {
        let t = k as f64 * dt;
        let (p, v, _) = traj.sample(t);
        let out = ctl.update(
            &servo.measured(),
            &TaskTarget {
                position: p,
                velocity: v,
                axis: Vector3::z(),
            },
            dt,
        );
        st.flags |= out.flags;
        let d = ctl.diagnostics();
        st.min_sigma_pos = st.min_sigma_pos.min(d.position_sigma_min);
        st.min_sigma_axis = st.min_sigma_axis.min(d.axis_sigma_min);
        for (i, j) in desc.joints.iter().enumerate() {
            st.max_speed_fraction = st.max_speed_fraction.max(out.qdot[i].abs() / j.max_velocity);
            let dist = (servo.q[i] - j.min).min(j.max - servo.q[i]).to_degrees();
            st.min_limit_distance_deg = st.min_limit_distance_deg.min(dist);
        }
        servo.step(&out.qdot, dt);
        // Compare the target of this tick with where the arm is after it.
        let (p_next, _, _) = traj.sample(t + dt);
        let tip = chain.tip(&servo.q);
        let e = (p_next - tip.position).norm();
        sum_sq += e * e;
        st.max_error = st.max_error.max(e);
        st.max_axis_tilt_deg = st.max_axis_tilt_deg.max(tip.axis.angle(&Vector3::z()).to_degrees());
        st.max_true_offset = st
            .max_true_offset
            .max((truth.tip(&servo.q).position - tip.position).norm());
        st.samples += 1;
    }
    st.rms_error = (sum_sq / st.samples as f64).sqrt();
    st.final_q = servo.q;
    st
}

/// From the ready pose: approach `line[0]` (not measured), settle, then
/// follow the line at 5 cm/s (measured).
fn line_test(desc: &RobotDescription, tool: usize, line: &[Vector3<f64>]) -> Tracking {
    let (_chain, mut ctl) = controller(desc, tool);
    let truth = KinematicChain::perturbed(desc, tool).unwrap();
    let mut servo = ServoModel::new(desc, ready_q(desc), 1e-3);
    let approach = run(desc, &mut ctl, &mut servo, &truth, &line[..1], 0.03, 1.0);
    assert!(approach.max_error.is_finite());
    let st = run(desc, &mut ctl, &mut servo, &truth, &line[1..], 0.05, 0.3);
    let q = st.final_q;
    let qd: Vec<String> = (0..desc.n_joints())
        .map(|i| format!("{:.1}", q[i].to_degrees()))
        .collect();
    println!(
        "{} tool {tool} ({}): {:?} -> {:?} ({} points): RMS error {:.3} mm, max {:.3} mm, max axis tilt {:.2} deg, \
         flags {:#x}, min sigma_pos {:.3} m, min sigma_axis {:.2}, max |qdot|/limit {:.2}, \
         min distance to a joint limit {:.1} deg, |true - nominal tip| up to {:.1} mm; final q_deg [{}]",
        desc.name,
        desc.tools[tool].name,
        line[0].as_slice(),
        line[line.len() - 1].as_slice(),
        line.len(),
        st.rms_error * 1e3,
        st.max_error * 1e3,
        st.max_axis_tilt_deg,
        st.flags,
        st.min_sigma_pos,
        st.min_sigma_axis,
        st.max_speed_fraction,
        st.min_limit_distance_deg,
        st.max_true_offset * 1e3,
        qd.join(", ")
    );
    st
}

fn assert_tracking(st: &Tracking) {
    assert!(
        st.rms_error < 0.5e-3,
        "RMS tracking error {:.3} mm >= 0.5 mm",
        st.rms_error * 1e3
    );
    assert!(
        st.max_axis_tilt_deg < 2.0,
        "axis tilt {:.2} deg >= 2 deg",
        st.max_axis_tilt_deg
    );
    assert_eq!(
        st.flags & (JOINT_LIMIT | VELOCITY_SATURATED),
        0,
        "limits hit: flags {:#x}",
        st.flags
    );
}

/// A point of a tool's reachable box at pushing height: fractions (fx, fy) of the box.
fn box_point(desc: &RobotDescription, tool: usize, fx: f64, fy: f64) -> Vector3<f64> {
    let t = &desc.tools[tool];
    Vector3::new(
        t.reach_min[0] + fx * (t.reach_max[0] - t.reach_min[0]),
        t.reach_min[1] + fy * (t.reach_max[1] - t.reach_min[1]),
        desc.control.pushing_height,
    )
}

#[test]
fn hoap3_near_tool_tracks_a_10cm_line_at_5cm_per_s() {
    let desc = hoap3();
    let a = box_point(&desc, 0, 0.5, 0.2);
    let line = [a, a + Vector3::new(0.0, 0.10, 0.0)];
    assert_tracking(&line_test(&desc, 0, &line));
}

#[test]
fn hoap3_far_tool_tracks_a_10cm_line_at_5cm_per_s() {
    let desc = hoap3();
    let a = box_point(&desc, 1, 0.5, 0.2);
    let line = [a, a + Vector3::new(0.0, 0.10, 0.0)];
    assert_tracking(&line_test(&desc, 1, &line));
}

#[test]
fn hoap3_tools_track_10cm_lines_across_their_boxes() {
    let desc = hoap3();
    for tool in 0..2 {
        // Diagonal and along x, at pushing height.
        let a = box_point(&desc, tool, 0.1, 0.1);
        let b = box_point(&desc, tool, 0.9, 0.9);
        let d = (b - a).normalize() * 0.10;
        let c = 0.5 * (a + b);
        assert_tracking(&line_test(&desc, tool, &[c - d * 0.5, c + d * 0.5]));
        let c = box_point(&desc, tool, 0.5, 0.5);
        let w = (desc.tools[tool].reach_max[0] - desc.tools[tool].reach_min[0]) * 0.9;
        let l = w.min(0.10);
        assert_tracking(&line_test(
            &desc,
            tool,
            &[c - Vector3::new(l * 0.5, 0.0, 0.0), c + Vector3::new(l * 0.5, 0.0, 0.0)],
        ));
    }
}

#[test]
fn pa10_tracks_the_sides_of_the_30cm_square() {
    let desc = pa10();
    let h = desc.control.pushing_height;
    let c = [
        Vector3::new(-0.15, -0.15, h),
        Vector3::new(0.15, -0.15, h),
        Vector3::new(0.15, 0.15, h),
        Vector3::new(-0.15, 0.15, h),
        Vector3::new(-0.15, -0.15, h),
    ];
    // One side, as the requirement asks, then the whole square.
    assert_tracking(&line_test(&desc, 0, &c[..2]));
    assert_tracking(&line_test(&desc, 0, &c));
}

/// A serpentine over a box: rows along y at 4 values of x, at the bottom
/// (`z_lo`) and then back at the top (`z_hi`).
fn serpentine(lo: [f64; 3], hi: [f64; 3], z_lo: f64, z_hi: f64) -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    for (level, z) in [z_lo, z_hi].into_iter().enumerate() {
        for r in 0..4 {
            let r = if level == 0 { r } else { 3 - r };
            let x = lo[0] + (hi[0] - lo[0]) * r as f64 / 3.0;
            let (y0, y1) = if (r + level) % 2 == 0 {
                (lo[1], hi[1])
            } else {
                (hi[1], lo[1])
            };
            pts.push(Vector3::new(x, y0, z));
            pts.push(Vector3::new(x, y1, z));
        }
    }
    pts
}

/// Sweeps each tool's whole reachable box (pushing height, then the box's
/// top) continuously from the ready pose, at 5 cm/s.
fn sweep_boxes(desc: &RobotDescription) {
    for tool in 0..desc.tools.len() {
        let t = &desc.tools[tool];
        let lo = [
            t.reach_min[0].max(desc.control.workspace_min[0]),
            t.reach_min[1].max(desc.control.workspace_min[1]),
            0.0,
        ];
        let hi = [
            t.reach_max[0].min(desc.control.workspace_max[0]),
            t.reach_max[1].min(desc.control.workspace_max[1]),
            0.0,
        ];
        for (z_lo, z_hi) in [
            (desc.control.pushing_height, t.reach_max[2]),
            (t.reach_min[2], desc.control.pushing_height),
        ] {
            let pts = serpentine(lo, hi, z_lo, z_hi);
            let st = line_test(desc, tool, &pts);
            assert_tracking(&st);
        }
    }
}

#[test]
fn hoap3_sweeps_both_tool_boxes() {
    sweep_boxes(&hoap3());
}

#[test]
fn pa10_sweeps_its_tool_box() {
    sweep_boxes(&pa10());
}

#[test]
fn real_time_functions_do_not_allocate() {
    let desc = pa10();
    let (chain, mut ctl) = controller(&desc, 0);
    let q = ready_q(&desc);
    let start = chain.tip(&q).position;
    let mut goal = poke_contract::PusherGoal {
        kind: 0,
        n_points: 2,
        speed: 0.05,
        ..Default::default()
    };
    goal.points[0] = [0.0, 0.0, 0.015];
    goal.points[1] = [0.1, 0.0, 0.015];
    let pts = [Vector3::new(0.0, 0.0, 0.015), Vector3::new(0.1, 0.0, 0.015)];
    let mut estimate = poke_kinematics::JointErrorEstimate::new(poke_kinematics::JointErrorConfig::default());
    let before = allocations();
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    let n = 2000;
    for k in 0..n {
        let traj = PolylineTrajectory::new(start, &pts, 0.05).unwrap();
        let (p, v, _) = traj.sample(k as f64 * 1e-3);
        let out = ctl.update(
            &q,
            &TaskTarget {
                position: p,
                velocity: v,
                axis: Vector3::z(),
            },
            1e-3,
        );
        let (jp, _) = chain.jacobian(&q);
        acc += out.qdot[0] + jp[(0, 0)] + chain.joint_positions(&q).points[3].x;
        acc += crate::validate_goal(&desc, &goal).is_ok() as u8 as f64;
        if k % 33 == 0 {
            // A vision sample (30 Hz): the joint-error estimate and its correction.
            acc += estimate.add_and_correct(&chain, &q, [0.001, -0.0005], [0.2, -0.1]).x;
        }
    }
    let elapsed = t0.elapsed();
    let after = allocations();
    println!("{n} cycles (trajectory + update + jacobian + joint_positions + validate_goal, a joint-error sample every 33): {:.1} us each (test profile), {acc:.1}",
        elapsed.as_secs_f64() * 1e6 / n as f64);
    assert_eq!(after - before, 0, "allocations in the real-time path");
}

#[test]
fn joints_stay_inside_their_limits_when_the_target_is_unreachable() {
    for desc in [hoap3(), pa10()] {
        let mut any_limit = false;
        for far in [
            Vector3::new(0.8, -0.6, 0.3),
            Vector3::new(-0.3, 0.6, 0.0),
            Vector3::new(-0.3, -0.1, -0.6),
            Vector3::new(-1.0, -0.1, 0.3),
        ] {
            let (_chain, mut ctl) = controller(&desc, 0);
            let mut servo = ServoModel::new(&desc, ready_q(&desc), 1e-3);
            let mut flags = 0;
            let mut worst: f64 = f64::INFINITY;
            for _ in 0..4000 {
                let out = ctl.update(
                    &servo.measured(),
                    &TaskTarget {
                        position: far,
                        velocity: Vector3::zeros(),
                        axis: Vector3::z(),
                    },
                    1e-3,
                );
                flags |= out.flags;
                servo.step(&out.qdot, 1e-3);
                for (i, j) in desc.joints.iter().enumerate() {
                    worst = worst.min((servo.q[i] - j.min).min(j.max - servo.q[i]).to_degrees());
                }
            }
            println!(
                "{}: unreachable target {:?}: closest approach to a joint limit {:.2} deg (margin {:.1} deg), flags {:#x}",
                desc.name,
                far.as_slice(),
                worst,
                desc.control.joint_limit_margin.to_degrees(),
                flags
            );
            any_limit |= flags & JOINT_LIMIT != 0;
            assert!(worst > desc.control.joint_limit_margin.to_degrees() - 0.5, "{worst}");
        }
        assert!(any_limit, "no target drove a joint into its limit zone");
    }
}
