//! Robot descriptions: the `robots/*.toml` files.
//!
//! A robot description is the single source of truth about one arm: its
//! Denavit–Hartenberg chain (either Craig's *modified* convention or the
//! *standard* one, so that a manufacturer's table can be copied as printed),
//! where its base stands in `world`, its joint limits, the tools (stick +
//! cylinder pushers) it can hold, its servo characteristics, the deliberate
//! error of the simulator's "true" arm, and the controller's parameters.
//!
//! Units in the file: metres, seconds, and **degrees** for every field whose
//! name ends in `_deg` (angles), `_deg_s` (deg/s) or `_deg_s2` (deg/s²).
//! The parsed [`RobotDescription`] stores SI units only (m, rad, rad/s, rad/s²).
//!
//! Rotations given as `rpy_deg = [roll, pitch, yaw]` mean
//! `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (fixed-axis x-y-z), the same as
//! `nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw)`.
//!
//! Denavit–Hartenberg rows (`[[joint]]` and `base.fixed_dh`) hold
//! `a`, `alpha_deg`, `d` and a constant `theta` (offset):
//! - `convention = "modified"` (Craig): the row of joint *i* is
//!   `(a_{i-1}, alpha_{i-1}, d_i, theta_i)` and
//!   `T_{i-1,i} = RotX(alpha_{i-1}) · TransX(a_{i-1}) · RotZ(theta_i) · TransZ(d_i)`;
//!   joint *i* turns about `z_i`.
//! - `convention = "standard"`: the row of joint *i* is `(a_i, alpha_i, d_i, theta_i)` and
//!   `T_{i-1,i} = RotZ(theta_i) · TransZ(d_i) · TransX(a_i) · RotX(alpha_i)`;
//!   joint *i* turns about `z_{i-1}`.
//!
//! In both, `theta_i = q_i + theta_offset_i`. The chain is
//! `T_world_tip = Base(xyz, rpy) · FixedDH · T_01(q1) ⋯ T_{n-1,n}(qn) · Tool(xyz, rpy)`.

use crate::config_error::{parse_toml, read_toml_text, ConfigError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use poke_contract::MAX_JOINTS;
use serde::Deserialize;
use std::fmt;
use std::path::Path;

/// Most tools one hand can hold (the simulator draws this many markers).
pub const MAX_TOOLS: usize = 4;

/// Largest accepted |delta| of a simulated link-length error, m.
pub const MAX_SIM_LENGTH_ERROR: f64 = 0.02;
/// Largest accepted |delta| of a simulated joint-zero error, degrees.
pub const MAX_SIM_ANGLE_ERROR_DEG: f64 = 10.0;


/// Which Denavit–Hartenberg convention the rows of a description use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DhConvention {
    /// Craig's modified DH: row *i* = `(a_{i-1}, alpha_{i-1}, d_i, theta_i)`.
    Modified,
    /// Standard (distal) DH: row *i* = `(a_i, alpha_i, d_i, theta_i)`.
    Standard,
}

/// A rigid pose: translation (m) and roll-pitch-yaw (rad), see the module doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Translation, m.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, rad: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub rpy: [f64; 3],
}

impl Pose {
    /// The pose as an isometry (rotation then translation: `p' = R p + t`).
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]),
        )
    }
}

/// One constant Denavit–Hartenberg row (in the description's convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Link length `a`, m.
    pub a: f64,
    /// Link twist `alpha`, rad.
    pub alpha: f64,
    /// Link offset `d`, m.
    pub d: f64,
    /// Joint angle `theta`, rad (constant for a fixed row).
    pub theta: f64,
}

/// One revolute joint: its DH row, limits and home position.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name, e.g. `shoulder_pitch`.
    pub name: String,
    /// DH `a` (modified: `a_{i-1}`), m.
    pub a: f64,
    /// DH `alpha` (modified: `alpha_{i-1}`), rad.
    pub alpha: f64,
    /// DH `d_i`, m.
    pub d: f64,
    /// Constant added to the joint position: `theta_i = q_i + theta_offset`, rad.
    pub theta_offset: f64,
    /// Lower joint limit, rad.
    pub min: f64,
    /// Upper joint limit, rad.
    pub max: f64,
    /// Largest joint speed, rad/s (file: `max_velocity_deg_s`).
    pub max_velocity: f64,
    /// Largest joint acceleration, rad/s² (file: `max_acceleration_deg_s2`).
    pub max_acceleration: f64,
    /// Home (power-on / rest) position, rad.
    pub home: f64,
}

/// A tool held in the hand: a stick ending in a cylinder pusher.
#[derive(Debug, Clone, PartialEq)]
pub struct Tool {
    /// Name, e.g. `near_stick`.
    pub name: String,
    /// Pose of the pusher tip frame in the last (flange) frame of the chain.
    /// The tip is the centre of the cylinder's lower end face.
    pub tip: Pose,
    /// Unit cylinder axis in the tip frame, pointing from the tip up the cylinder.
    pub axis: [f64; 3],
    /// Cylinder radius, m.
    pub radius: f64,
    /// Cylinder length, m.
    pub length: f64,
    /// Height of the pusher's colour marker above the tip, along the axis, m.
    pub marker_height: f64,
    /// Radius of the marker disc, m (default 0.008).
    pub marker_radius: f64,
    /// Colour of the marker disc, RGB (default green `[40, 200, 60]`): what
    /// the simulator draws.
    pub marker_rgb: [u8; 3],
    /// Perception's colour class for this marker (a `[[class]]` name in
    /// `config/perception.toml`; default `pusher`). Tools mounted together
    /// need distinct classes, or the camera cannot tell their markers apart.
    pub marker_class: String,
    /// Lower corner of the box (in `world`) where this tool's tip is
    /// reachable with a vertical cylinder axis, m.
    pub reach_min: [f64; 3],
    /// Upper corner of that box, m.
    pub reach_max: [f64; 3],
}

/// The servo (hardware) characteristics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo {
    /// First-order time constant of the joint velocity response, s.
    pub time_constant: f64,
    /// Encoder resolution, pulses per degree (209 for the Hoap-3).
    pub pulses_per_degree: f64,
    /// The controller's stale-state limit, ticks: more consecutive cycles
    /// than this without a joint state carrying a new tick fault the
    /// controller (`servo.stale_state_ticks`, optional, default the
    /// contract's `STALE_STATE_TICKS`, allowed [`STALE_STATE_TICKS_RANGE`]).
    /// Command age and the command watchdog are not configurable: they are
    /// the contract's `COMMAND_MAX_AGE_TICKS` and `COMMAND_WATCHDOG_TICKS`.
    pub stale_state_ticks: u32,
}

/// The allowed values of `servo.stale_state_ticks`: at least one cycle, at
/// most 100 (100 ms, the heartbeat period: hardware silent for longer than
/// that is a fault, not a gap).
pub const STALE_STATE_TICKS_RANGE: core::ops::RangeInclusive<i64> = 1..=100;

fn default_stale_state_ticks() -> i64 {
    poke_contract::timing::STALE_STATE_TICKS as i64
}

/// The deliberate difference between the simulator's "true" arm and the
/// nominal model, per joint (index = joint index).
#[derive(Debug, Clone, PartialEq)]
pub struct SimError {
    /// Whether the simulator applies the deltas.
    pub enabled: bool,
    /// Added to each joint's DH `a`, m.
    pub delta_a: Vec<f64>,
    /// Added to each joint's DH `d`, m.
    pub delta_d: Vec<f64>,
    /// Added to each joint's theta offset (joint zero error), rad (file: `delta_theta_deg`).
    pub delta_theta: Vec<f64>,
}

/// Parameters of the velocity task controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Control {
    /// Position feedback gain `Kp` of the tip task, 1/s.
    pub position_gain: f64,
    /// Quaternion (axis direction) feedback gain, 1/s.
    pub axis_gain: f64,
    /// Largest damping `lambda` of the damped least-squares inverses (m for
    /// the position task, rad for the axis task); 0 disables damping.
    pub dls_damping: f64,
    /// Smallest singular value below which damping is applied (same units).
    pub dls_threshold: f64,
    /// Gain of the posture term (towards `ready`) in the null space of both
    /// tasks, 1/s; only has an effect on redundant arms (n > 5).
    pub null_space_gain: f64,
    /// Largest tip speed of a goal, m/s; the position feedback is also capped to it.
    pub max_tip_speed: f64,
    /// Tip speed of the moves between pushes (approach, descent, retraction,
    /// parking), m/s, at most `max_tip_speed`; the file's optional
    /// `travel_speed`, default `min(max_tip_speed, 0.08)`.
    pub travel_speed: f64,
    /// Largest commanded rotation rate of the cylinder axis, rad/s (file: `max_axis_rate_deg_s`).
    pub max_axis_rate: f64,
    /// Distance from each joint limit where joints are stopped, rad (file: `joint_limit_margin_deg`).
    pub joint_limit_margin: f64,
    /// Gain of the joint-limit slow-down zone, 1/s: the speed towards a limit is
    /// at most `gain × distance to (limit − margin)`.
    pub joint_limit_gain: f64,
    /// Lower corner of the box (in `world`) goals must lie in, m.
    pub workspace_min: [f64; 3],
    /// Upper corner of that box, m.
    pub workspace_max: [f64; 3],
    /// z of the pusher tip while pushing, `world`, m.
    pub pushing_height: f64,
    /// The "ready" joint configuration, rad (file: `ready_deg`), one per joint.
    pub ready: Vec<f64>,
    /// Realtime: consecutive late cycles (each started after its deadline)
    /// that put the controller into its overrun hold; the file's optional
    /// `overrun_hold_cycles`, default [`DEFAULT_OVERRUN_HOLD_CYCLES`].
    pub overrun_hold_cycles: u32,
}

/// A validated robot description (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotDescription {
    /// Where the description came from (file path or a label), for messages.
    pub origin: String,
    /// Robot name.
    pub name: String,
    /// DH convention of `base.fixed_dh` and of every joint row.
    pub convention: DhConvention,
    /// Pose of the chain's base frame in `world`.
    pub base: Pose,
    /// Optional constant DH row between the base frame and the first joint
    /// (e.g. the Hoap-3 manual's "shoulder base" row); `None` = identity.
    pub base_dh: Option<DhRow>,
    /// The joints, 1..=[`MAX_JOINTS`].
    pub joints: Vec<Joint>,
    /// The tools, at least one.
    pub tools: Vec<Tool>,
    /// Servo characteristics.
    pub servo: Servo,
    /// The simulator's kinematic error.
    pub sim_error: SimError,
    /// Controller parameters.
    pub control: Control,
    /// Where the arm waits out of the camera's view of the object; `None`:
    /// at a corner of the active tool's reach box on the robot's side.
    pub park: Option<Park>,
}

/// Where the arm waits while the camera looks at the object (after the
/// object was put back, or when the arm hides it): the tip of one tool at
/// one of a few points, at the approach height. A property of the robot and
/// its camera: from there the camera sees the whole pokeable region and no
/// tip of the hand stands on it (the Hoap-3's park is checked so by
/// sim_robot's `park_view` test).
#[derive(Debug, Clone, PartialEq)]
pub struct Park {
    /// Index of the tool that parks.
    pub tool: usize,
    /// Tip positions (x, y), m, `world`, inside that tool's reach box; tried
    /// in turn when the object is still hidden.
    pub points: Vec<[f64; 2]>,
}

// ---------------------------------------------------------------------------
// Raw (file) form.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: String,
    convention: String,
    base: RawBase,
    joint: Vec<RawJoint>,
    tool: Vec<RawTool>,
    servo: RawServo,
    sim_error: RawSimError,
    control: RawControl,
    park: Option<RawPark>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPark {
    tool: String,
    points: Vec<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBase {
    xyz: [f64; 3],
    rpy_deg: [f64; 3],
    fixed_dh: Option<RawDh>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDh {
    a: f64,
    alpha_deg: f64,
    d: f64,
    theta_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    name: String,
    a: f64,
    alpha_deg: f64,
    d: f64,
    theta_offset_deg: f64,
    min_deg: f64,
    max_deg: f64,
    max_velocity_deg_s: f64,
    max_acceleration_deg_s2: f64,
    home_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    xyz: [f64; 3],
    rpy_deg: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTool {
    name: String,
    tip: RawPose,
    axis: [f64; 3],
    radius: f64,
    length: f64,
    marker_height: f64,
    #[serde(default = "default_marker_radius")]
    marker_radius: f64,
    #[serde(default = "default_marker_rgb")]
    marker_rgb: [u8; 3],
    #[serde(default = "default_marker_class")]
    marker_class: String,
    reach_min: [f64; 3],
    reach_max: [f64; 3],
}

fn default_marker_radius() -> f64 {
    0.008
}

fn default_marker_rgb() -> [u8; 3] {
    [40, 200, 60]
}

fn default_marker_class() -> String {
    "pusher".to_string()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawServo {
    time_constant: f64,
    pulses_per_degree: f64,
    #[serde(default = "default_stale_state_ticks")]
    stale_state_ticks: i64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSimError {
    enabled: bool,
    delta_a: Vec<f64>,
    delta_d: Vec<f64>,
    delta_theta_deg: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawControl {
    position_gain: f64,
    axis_gain: f64,
    dls_damping: f64,
    dls_threshold: f64,
    null_space_gain: f64,
    max_tip_speed: f64,
    #[serde(default)]
    travel_speed: Option<f64>,
    max_axis_rate_deg_s: f64,
    joint_limit_margin_deg: f64,
    joint_limit_gain: f64,
    workspace_min: [f64; 3],
    workspace_max: [f64; 3],
    pushing_height: f64,
    ready_deg: Vec<f64>,
    #[serde(default)]
    overrun_hold_cycles: Option<u32>,
}

/// Default of `control.travel_speed` (capped by `max_tip_speed`), m/s.
pub const DEFAULT_TRAVEL_SPEED: f64 = 0.08;

/// Default of `control.overrun_hold_cycles`: 10 consecutive late cycles,
/// half the hardware's command watchdog (`COMMAND_WATCHDOG_TICKS`).
pub const DEFAULT_OVERRUN_HOLD_CYCLES: u32 = 10;

// ---------------------------------------------------------------------------
// Validation helpers.

struct Checker<'a> {
    origin: &'a str,
}

impl Checker<'_> {
    fn invalid(&self, field: &str, value: impl fmt::Display, allowed: impl fmt::Display) -> ConfigError {
        ConfigError::value(self.origin, field, value, allowed.to_string())
    }

    fn finite(&self, field: &str, v: f64) -> Result<f64, ConfigError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.invalid(field, v, "must be a finite number"))
        }
    }

    fn finite3(&self, field: &str, v: [f64; 3]) -> Result<[f64; 3], ConfigError> {
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), *x)?;
        }
        Ok(v)
    }

    fn positive(&self, field: &str, v: f64) -> Result<f64, ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(field, v, "must be a finite number > 0"))
        }
    }

    fn non_negative(&self, field: &str, v: f64) -> Result<f64, ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(field, v, "must be a finite number >= 0"))
        }
    }

    fn within(&self, field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, ConfigError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(v)
        } else {
            Err(self.invalid(field, format!("{v}{unit}"), format!("must be in {lo}..={hi}{unit}")))
        }
    }

    fn box3(&self, field_min: &str, field_max: &str, lo: [f64; 3], hi: [f64; 3]) -> Result<(), ConfigError> {
        self.finite3(field_min, lo)?;
        self.finite3(field_max, hi)?;
        for i in 0..3 {
            if lo[i] >= hi[i] {
                return Err(self.invalid(
                    &format!("{field_min}[{i}]"),
                    format!("{} m", lo[i]),
                    format!("must be < {field_max}[{i}] = {} m", hi[i]),
                ));
            }
        }
        Ok(())
    }

    fn name(&self, field: &str, v: &str) -> Result<String, ConfigError> {
        if v.trim().is_empty() {
            Err(self.invalid(field, format!("{v:?}"), "must not be empty"))
        } else {
            Ok(v.to_string())
        }
    }

    fn per_joint(&self, field: &str, len: usize, n: usize) -> Result<(), ConfigError> {
        if len == n {
            Ok(())
        } else {
            Err(self.invalid(
                &format!("{field}.len()"),
                len,
                format!("must equal the number of joints, {n}"),
            ))
        }
    }
}

fn pose_from(c: &Checker, field: &str, xyz: [f64; 3], rpy_deg: [f64; 3]) -> Result<Pose, ConfigError> {
    let xyz = c.finite3(&format!("{field}.xyz"), xyz)?;
    let rpy_deg = c.finite3(&format!("{field}.rpy_deg"), rpy_deg)?;
    Ok(Pose {
        xyz,
        rpy: rpy_deg.map(f64::to_radians),
    })
}

impl RobotDescription {
    /// Reads and validates a robot description file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let (text, origin) = read_toml_text(path)?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parses and validates a description from TOML text; `origin` names the
    /// text's source in error messages (and is kept in [`RobotDescription::origin`]).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let raw: RawRobot = parse_toml(text, origin)?;
        Self::from_raw(raw, origin)
    }

    fn from_raw(raw: RawRobot, origin: &str) -> Result<Self, ConfigError> {
        let c = Checker { origin };
        let name = c.name("name", &raw.name)?;
        let convention = match raw.convention.as_str() {
            "modified" => DhConvention::Modified,
            "standard" => DhConvention::Standard,
            other => {
                return Err(c.invalid(
                    "convention",
                    format!("{other:?}"),
                    "must be \"modified\" or \"standard\"",
                ))
            }
        };
        let base = pose_from(&c, "base", raw.base.xyz, raw.base.rpy_deg)?;
        let base_dh = match raw.base.fixed_dh {
            None => None,
            Some(r) => Some(DhRow {
                a: c.finite("base.fixed_dh.a", r.a)?,
                alpha: c.finite("base.fixed_dh.alpha_deg", r.alpha_deg)?.to_radians(),
                d: c.finite("base.fixed_dh.d", r.d)?,
                theta: c.finite("base.fixed_dh.theta_deg", r.theta_deg)?.to_radians(),
            }),
        };

        let n = raw.joint.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(c.invalid("joint.len()", n, format!("must be in 1..={MAX_JOINTS}")));
        }
        let mut joints = Vec::with_capacity(n);
        for (i, j) in raw.joint.iter().enumerate() {
            let f = |s: &str| format!("joint[{i}].{s}");
            let min_deg = c.finite(&f("min_deg"), j.min_deg)?;
            let max_deg = c.finite(&f("max_deg"), j.max_deg)?;
            if min_deg >= max_deg {
                return Err(c.invalid(
                    &f("min_deg"),
                    format!("{min_deg} deg"),
                    format!("must be < max_deg = {max_deg} deg"),
                ));
            }
            let home_deg = c.within(&f("home_deg"), j.home_deg, min_deg, max_deg, " deg")?;
            joints.push(Joint {
                name: c.name(&f("name"), &j.name)?,
                a: c.finite(&f("a"), j.a)?,
                alpha: c.finite(&f("alpha_deg"), j.alpha_deg)?.to_radians(),
                d: c.finite(&f("d"), j.d)?,
                theta_offset: c.finite(&f("theta_offset_deg"), j.theta_offset_deg)?.to_radians(),
                min: min_deg.to_radians(),
                max: max_deg.to_radians(),
                max_velocity: c.positive(&f("max_velocity_deg_s"), j.max_velocity_deg_s)?.to_radians(),
                max_acceleration: c
                    .positive(&f("max_acceleration_deg_s2"), j.max_acceleration_deg_s2)?
                    .to_radians(),
                home: home_deg.to_radians(),
            });
        }

        if raw.tool.is_empty() || raw.tool.len() > MAX_TOOLS {
            return Err(c.invalid("tool.len()", raw.tool.len(), format!("must be in 1..={MAX_TOOLS} ([[tool]] tables)")));
        }
        // The camera tells the tools apart by their marker's colour.
        for (i, t) in raw.tool.iter().enumerate() {
            if let Some(j) = raw.tool[..i].iter().position(|u| u.marker_class == t.marker_class) {
                return Err(c.invalid(
                    &format!("tool[{i}].marker_class"),
                    format!("{:?}", t.marker_class),
                    format!("must differ from tool[{j}].marker_class (the camera tells the tools apart by their marker's colour class)"),
                ));
            }
        }
        let mut tools = Vec::with_capacity(raw.tool.len());
        for (i, t) in raw.tool.iter().enumerate() {
            let f = |s: &str| format!("tool[{i}].{s}");
            let axis = c.finite3(&f("axis"), t.axis)?;
            let norm = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
            if !(0.9..=1.1).contains(&norm) {
                return Err(c.invalid(
                    &f("axis"),
                    format!("{axis:?} (norm {norm})"),
                    "must have a norm in 0.9..=1.1",
                ));
            }
            c.box3(&f("reach_min"), &f("reach_max"), t.reach_min, t.reach_max)?;
            tools.push(Tool {
                name: c.name(&f("name"), &t.name)?,
                tip: pose_from(&c, &f("tip"), t.tip.xyz, t.tip.rpy_deg)?,
                axis: axis.map(|x| x / norm),
                radius: c.positive(&f("radius"), t.radius)?,
                length: c.positive(&f("length"), t.length)?,
                marker_height: c.non_negative(&f("marker_height"), t.marker_height)?,
                marker_radius: c.within(&f("marker_radius"), t.marker_radius, 0.002, 0.05, " m")?,
                marker_rgb: t.marker_rgb,
                marker_class: c.name(&f("marker_class"), &t.marker_class)?,
                reach_min: t.reach_min,
                reach_max: t.reach_max,
            });
        }

        let servo = Servo {
            time_constant: c.within("servo.time_constant", raw.servo.time_constant, 1e-4, 1.0, " s")?,
            pulses_per_degree: c.positive("servo.pulses_per_degree", raw.servo.pulses_per_degree)?,
            stale_state_ticks: if STALE_STATE_TICKS_RANGE.contains(&raw.servo.stale_state_ticks) {
                raw.servo.stale_state_ticks as u32
            } else {
                return Err(c.invalid(
                    "servo.stale_state_ticks",
                    raw.servo.stale_state_ticks,
                    format_args!(
                        "must be in {}..={} ticks",
                        STALE_STATE_TICKS_RANGE.start(),
                        STALE_STATE_TICKS_RANGE.end()
                    ),
                ));
            },
        };

        let se = &raw.sim_error;
        c.per_joint("sim_error.delta_a", se.delta_a.len(), n)?;
        c.per_joint("sim_error.delta_d", se.delta_d.len(), n)?;
        c.per_joint("sim_error.delta_theta_deg", se.delta_theta_deg.len(), n)?;
        for i in 0..n {
            let (lim, ang) = (MAX_SIM_LENGTH_ERROR, MAX_SIM_ANGLE_ERROR_DEG);
            c.within(&format!("sim_error.delta_a[{i}]"), se.delta_a[i], -lim, lim, " m")?;
            c.within(&format!("sim_error.delta_d[{i}]"), se.delta_d[i], -lim, lim, " m")?;
            c.within(
                &format!("sim_error.delta_theta_deg[{i}]"),
                se.delta_theta_deg[i],
                -ang,
                ang,
                " deg",
            )?;
        }
        let sim_error = SimError {
            enabled: se.enabled,
            delta_a: se.delta_a.clone(),
            delta_d: se.delta_d.clone(),
            delta_theta: se.delta_theta_deg.iter().map(|d| d.to_radians()).collect(),
        };

        let rc = &raw.control;
        c.box3(
            "control.workspace_min",
            "control.workspace_max",
            rc.workspace_min,
            rc.workspace_max,
        )?;
        let pushing_height = c.within(
            "control.pushing_height",
            rc.pushing_height,
            rc.workspace_min[2],
            rc.workspace_max[2],
            " m",
        )?;
        let margin_deg = c.non_negative("control.joint_limit_margin_deg", rc.joint_limit_margin_deg)?;
        for (i, j) in joints.iter().enumerate() {
            let half_range_deg = (j.max - j.min).to_degrees() / 2.0;
            if margin_deg >= half_range_deg {
                return Err(c.invalid(
                    "control.joint_limit_margin_deg",
                    format!("{margin_deg} deg"),
                    format!("must be < half the range of joint[{i}] ({half_range_deg} deg)"),
                ));
            }
        }
        c.per_joint("control.ready_deg", rc.ready_deg.len(), n)?;
        let mut ready = Vec::with_capacity(n);
        for (i, j) in joints.iter().enumerate() {
            let lo = j.min.to_degrees();
            let hi = j.max.to_degrees();
            ready.push(
                c.within(&format!("control.ready_deg[{i}]"), rc.ready_deg[i], lo, hi, " deg")?
                    .to_radians(),
            );
        }
        let control = Control {
            position_gain: c.positive("control.position_gain", rc.position_gain)?,
            axis_gain: c.positive("control.axis_gain", rc.axis_gain)?,
            dls_damping: c.non_negative("control.dls_damping", rc.dls_damping)?,
            dls_threshold: c.positive("control.dls_threshold", rc.dls_threshold)?,
            null_space_gain: c.non_negative("control.null_space_gain", rc.null_space_gain)?,
            max_tip_speed: c.positive("control.max_tip_speed", rc.max_tip_speed)?,
            travel_speed: match rc.travel_speed {
                None => rc.max_tip_speed.min(DEFAULT_TRAVEL_SPEED),
                Some(v) => c.within("control.travel_speed", v, 1e-6, rc.max_tip_speed, " m/s")?,
            },
            max_axis_rate: c
                .positive("control.max_axis_rate_deg_s", rc.max_axis_rate_deg_s)?
                .to_radians(),
            joint_limit_margin: margin_deg.to_radians(),
            joint_limit_gain: c.positive("control.joint_limit_gain", rc.joint_limit_gain)?,
            workspace_min: rc.workspace_min,
            workspace_max: rc.workspace_max,
            pushing_height,
            ready,
            overrun_hold_cycles: match rc.overrun_hold_cycles {
                None => DEFAULT_OVERRUN_HOLD_CYCLES,
                Some(v @ 1..=10_000) => v,
                Some(v) => return Err(c.invalid("control.overrun_hold_cycles", v, "must be in 1..=10000")),
            },
        };

        let park = match &raw.park {
            None => None,
            Some(rp) => {
                let Some(tool) = tools.iter().position(|t| t.name == rp.tool) else {
                    return Err(c.invalid(
                        "park.tool",
                        format!("{:?}", rp.tool),
                        format!("must name a [[tool]] ({})", tools.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")),
                    ));
                };
                if rp.points.is_empty() {
                    return Err(c.invalid("park.points.len()", 0, "must be >= 1"));
                }
                let t = &tools[tool];
                for (i, p) in rp.points.iter().enumerate() {
                    if !(0..2).all(|k| p[k].is_finite() && p[k] >= t.reach_min[k] && p[k] <= t.reach_max[k]) {
                        return Err(c.invalid(
                            &format!("park.points[{i}]"),
                            format!("{p:?}"),
                            format!(
                                "must lie in tool {}'s reach box x {}..={}, y {}..={} m",
                                t.name, t.reach_min[0], t.reach_max[0], t.reach_min[1], t.reach_max[1]
                            ),
                        ));
                    }
                }
                Some(Park { tool, points: rp.points.clone() })
            }
        };
        Ok(RobotDescription {
            origin: origin.to_string(),
            name,
            convention,
            base,
            base_dh,
            joints,
            tools,
            servo,
            sim_error,
            control,
            park,
        })
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// The tool of that index, or `None` for an index out of range.
    pub fn tool(&self, index: usize) -> Option<&Tool> {
        self.tools.get(index)
    }

    /// The base pose as an isometry `T_world_base` (without `base_dh`).
    pub fn base_isometry(&self) -> Isometry3<f64> {
        self.base.isometry()
    }

    /// The unit cylinder axis of `tool` in its tip frame, as a vector.
    pub fn tool_axis(tool: &Tool) -> Vector3<f64> {
        Vector3::new(tool.axis[0], tool.axis[1], tool.axis[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small valid 2-joint description used to provoke errors.
    fn text() -> String {
        r#"
name = "test"
convention = "standard"
[base]
xyz = [0.0, 0.0, 0.0]
rpy_deg = [0.0, 0.0, 90.0]
[[joint]]
name = "j1"
a = 0.3
alpha_deg = 0.0
d = 0.0
theta_offset_deg = 0.0
min_deg = -90.0
max_deg = 90.0
max_velocity_deg_s = 60.0
max_acceleration_deg_s2 = 600.0
home_deg = 0.0
[[joint]]
name = "j2"
a = 0.2
alpha_deg = 0.0
d = 0.0
theta_offset_deg = 0.0
min_deg = -90.0
max_deg = 90.0
max_velocity_deg_s = 60.0
max_acceleration_deg_s2 = 600.0
home_deg = 0.0
[[tool]]
name = "t"
tip = { xyz = [0.1, 0.0, 0.0], rpy_deg = [0.0, 0.0, 0.0] }
axis = [0.0, 0.0, 1.0]
radius = 0.005
length = 0.03
marker_height = 0.03
reach_min = [-0.1, -0.1, 0.0]
reach_max = [0.1, 0.1, 0.1]
[servo]
time_constant = 0.01
pulses_per_degree = 209.0
[sim_error]
enabled = true
delta_a = [0.001, 0.0]
delta_d = [0.0, 0.0]
delta_theta_deg = [1.0, -1.0]
[control]
position_gain = 20.0
axis_gain = 10.0
dls_damping = 0.01
dls_threshold = 0.02
null_space_gain = 1.0
max_tip_speed = 0.1
max_axis_rate_deg_s = 60.0
joint_limit_margin_deg = 2.0
joint_limit_gain = 5.0
workspace_min = [-0.2, -0.2, 0.0]
workspace_max = [0.2, 0.2, 0.1]
pushing_height = 0.015
ready_deg = [10.0, 20.0]
"#
        .to_string()
    }

    fn err_of(t: &str) -> ConfigError {
        RobotDescription::from_toml_str(t, "test.toml").unwrap_err()
    }

    #[test]
    fn valid_text_parses_into_si_units() {
        let d = RobotDescription::from_toml_str(&text(), "test.toml").unwrap();
        assert_eq!(d.convention, DhConvention::Standard);
        assert_eq!(d.joints.len(), 2);
        assert!((d.joints[0].max_velocity - 60f64.to_radians()).abs() < 1e-12);
        assert!((d.control.ready[1] - 20f64.to_radians()).abs() < 1e-12);
        assert!((d.base.rpy[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((d.sim_error.delta_theta[1] + 1f64.to_radians()).abs() < 1e-12);
        assert!(d.base_dh.is_none());
    }

    #[test]
    fn negative_max_velocity_names_field_value_and_range() {
        let e = err_of(&text().replacen("max_velocity_deg_s = 60.0", "max_velocity_deg_s = -1.0", 1));
        let msg = e.to_string();
        assert_eq!(
            msg,
            "test.toml: joint[0].max_velocity_deg_s = -1: must be a finite number > 0"
        );
    }

    #[test]
    fn inverted_limits_are_rejected() {
        let t = text().replacen("min_deg = -90.0", "min_deg = 95.0", 2);
        let msg = err_of(&t).to_string();
        assert!(
            msg.contains("joint[0].min_deg = 95 deg: must be < max_deg = 90 deg"),
            "{msg}"
        );
    }

    #[test]
    fn ready_outside_limits_is_rejected() {
        let msg = err_of(&text().replace("ready_deg = [10.0, 20.0]", "ready_deg = [10.0, 120.0]")).to_string();
        assert!(
            msg.contains("control.ready_deg[1] = 120 deg: must be in -90..=90 deg"),
            "{msg}"
        );
    }

    #[test]
    fn wrong_sim_error_length_is_rejected() {
        let msg = err_of(&text().replace("delta_d = [0.0, 0.0]", "delta_d = [0.0]")).to_string();
        assert!(
            msg.contains("sim_error.delta_d.len() = 1: must equal the number of joints, 2"),
            "{msg}"
        );
    }

    #[test]
    fn unknown_convention_is_rejected() {
        let msg = err_of(&text().replace("\"standard\"", "\"craig\"")).to_string();
        assert!(
            msg.contains("convention = \"craig\": must be \"modified\" or \"standard\""),
            "{msg}"
        );
    }

    #[test]
    fn stale_state_limit_defaults_to_the_contract_and_is_bounded() {
        let d = RobotDescription::from_toml_str(&text(), "test.toml").unwrap();
        assert_eq!(d.servo.stale_state_ticks as u64, poke_contract::timing::STALE_STATE_TICKS);
        let with = |v: &str| text().replace("pulses_per_degree = 209.0", &format!("pulses_per_degree = 209.0\nstale_state_ticks = {v}"));
        let d = RobotDescription::from_toml_str(&with("40"), "test.toml").unwrap();
        assert_eq!(d.servo.stale_state_ticks, 40);
        for bad in ["0", "101", "-3"] {
            let msg = err_of(&with(bad)).to_string();
            assert_eq!(msg, format!("test.toml: servo.stale_state_ticks = {bad}: must be in 1..=100 ticks"));
        }
    }

    #[test]
    fn the_command_rules_are_the_contracts_not_a_robot_files() {
        // One rule for stale commands and the watchdog: a robot file cannot set them.
        let t = text().replace("pulses_per_degree = 209.0", "pulses_per_degree = 209.0\ncommand_timeout_ticks = 20");
        let e = err_of(&t);
        assert!(matches!(e, ConfigError::Parse { .. }) && e.to_string().contains("command_timeout_ticks"), "{e}");
    }

    #[test]
    fn unknown_field_is_a_parse_error() {
        let e = err_of(&text().replace("radius = 0.005", "radius = 0.005\nradiuss = 1.0"));
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
        assert!(e.to_string().contains("radiuss"), "{e}");
    }

    #[test]
    fn empty_box_is_rejected() {
        let msg = err_of(&text().replace("reach_max = [0.1, 0.1, 0.1]", "reach_max = [0.1, -0.1, 0.1]")).to_string();
        assert!(
            msg.contains("tool[0].reach_min[1] = -0.1 m: must be < tool[0].reach_max[1] = -0.1 m"),
            "{msg}"
        );
    }

    #[test]
    fn too_many_joints_are_rejected() {
        let mut t = text();
        let joint = t[t.find("[[joint]]").unwrap()..t.find("[[tool]]").unwrap()].to_string();
        for _ in 0..3 {
            // `joint` holds both joints of the text: 2 + 3 × 2 = 8.
            t = t.replacen("[[tool]]", &format!("{joint}[[tool]]"), 1);
        }
        let msg = err_of(&t).to_string();
        assert!(msg.contains("joint.len() = 8: must be in 1..=7"), "{msg}");
    }

    #[test]
    fn non_finite_value_is_rejected() {
        let msg = err_of(&text().replace("a = 0.3", "a = nan")).to_string();
        assert!(msg.contains("joint[0].a = NaN: must be a finite number"), "{msg}");
    }

    #[test]
    fn missing_file_is_an_io_error() {
        let e = RobotDescription::load(Path::new("/nonexistent/robot.toml")).unwrap_err();
        assert!(matches!(e, ConfigError::Io { .. }));
        assert!(e.to_string().starts_with("/nonexistent/robot.toml: cannot read"));
    }

    #[test]
    fn park_names_a_tool_and_points_in_its_box() {
        let with = |park: &str| format!("{}\n{park}\n", text());
        let d = RobotDescription::from_toml_str(&with("[park]\ntool = \"t\"\npoints = [[-0.05, 0.05]]"), "test.toml").unwrap();
        assert_eq!(d.park, Some(Park { tool: 0, points: vec![[-0.05, 0.05]] }));
        assert!(RobotDescription::from_toml_str(&text(), "test.toml").unwrap().park.is_none());
        let msg = err_of(&with("[park]\ntool = \"hammer\"\npoints = [[0.0, 0.0]]")).to_string();
        assert_eq!(msg, "test.toml: park.tool = \"hammer\": must name a [[tool]] (t)");
        let msg = err_of(&with("[park]\ntool = \"t\"\npoints = [[0.0, 0.5]]")).to_string();
        assert_eq!(msg, "test.toml: park.points[0] = [0.0, 0.5]: must lie in tool t's reach box x -0.1..=0.1, y -0.1..=0.1 m");
        let msg = err_of(&with("[park]\ntool = \"t\"\npoints = []")).to_string();
        assert_eq!(msg, "test.toml: park.points.len() = 0: must be >= 1");
    }

    #[test]
    fn tools_on_one_hand_need_distinct_marker_classes() {
        let t = text();
        let i = t.find("[[tool]]").unwrap();
        let j = t[i + 1..].find("\n[").map(|k| i + 1 + k).unwrap();
        let tool = &t[i..j];
        let two = format!("{}{}\n{}{}", &t[..j], "", tool.replace("name = \"t\"", "name = \"u\""), &t[j..]);
        let msg = err_of(&two).to_string();
        assert_eq!(msg, "test.toml: tool[1].marker_class = \"pusher\": must differ from tool[0].marker_class (the camera tells the tools apart by their marker's colour class)");
        let ok = format!("{}\n{}\nmarker_class = \"pusher_far\"{}", &t[..j], tool.replace("name = \"t\"", "name = \"u\"").trim_end(), &t[j..]);
        assert_eq!(RobotDescription::from_toml_str(&ok, "test.toml").unwrap().tools.len(), 2);
    }
}
