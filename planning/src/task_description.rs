//! Task files: where an object should go (`tasks/*.toml`).
//!
//! A task names the robot, the tools it may use, the object, the waypoints
//! of the object's centre, the tolerance at which a waypoint counts as
//! reached, and the planner's weights `W`. A user writes a new task without
//! touching code:
//!
//! ```toml
//! name = "square"
//! robot = "pa10"                 # robots/pa10.toml, or a path
//! tools = []                     # tool names the planner may use; empty: all
//! object = "square"              # objects/square.toml, or a path
//! start = [0.0, 0.0, 0.0]        # x, y (m), heading (deg): where the object is put
//! waypoints = [[0.15, 0.15], [0.15, -0.15]]
//! tolerance = 0.008              # m
//! # lookahead = 0.05             # m: aim this far ahead on the segment (0: at the waypoint)
//! # corridor = 0.02              # m: a push ends early when the object strays this far (+ 3 mm) from the path
//! # headings = [0.0, 90.0]       # optional, degrees: also turn the object (needs weights[2] > 0)
//! # heading_tolerance = 10.0     # degrees
//! max_pokes = 200                # the task fails beyond this many pokes
//! weights = [1.0, 1.0, 0.0]      # W for (vx, vy, omega); omega weight in m
//! speed = 0.05                   # pusher speed during a push, m/s
//! online_update = false          # observed pokes update the model during the task
//! local_correction = false       # the residuals of the task's pokes correct the model near them
//!
//! [planner]                      # optional: any key of PlannerConfig
//! push_max = 0.03
//! ```
//!
//! `start` is where the object is put before the task begins: in the
//! simulation the simulator places it there; on the real robot a person does.
//! The controller never reads it: it sees the object through perception only.

use crate::planner::{PlannerConfig, PlannerConfigError};
use core::fmt;
use serde::Deserialize;
use std::path::Path;

/// Most waypoints a task file may hold (object-centre waypoints, poked to
/// one by one; unrelated to the points of a `PusherGoal` polyline,
/// `poke_contract::MAX_WAYPOINTS`).
pub const MAX_TASK_WAYPOINTS: usize = 64;

/// A parsed, validated task file.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskDescription {
    /// Task name (used in reports and file names).
    pub name: String,
    /// Robot: a name under `robots/` or a file path.
    pub robot: String,
    /// Tool names the planner may choose from; empty: all tools of the robot.
    pub tools: Vec<String>,
    /// Object: a name under `objects/` or a file path.
    pub object: String,
    /// Where the object is put at the start: `[x, y, heading]`, m, m, rad.
    pub start: [f64; 3],
    /// Waypoints of the object's centre, `world`, m.
    pub waypoints: Vec<[f64; 2]>,
    /// Optional heading per waypoint, rad (`headings` in the file, degrees):
    /// with headings the planner also turns the object (weight `weights[2]`).
    pub headings: Option<Vec<f64>>,
    /// Distance at which a waypoint counts as reached, m.
    pub tolerance: f64,
    /// The planner aims at the point this far ahead, along the segment to the
    /// current waypoint, of the object's projection on it (see
    /// [`crate::aim_point`]), m; 0 aims at the waypoint itself.
    pub lookahead: f64,
    /// Heading error at which a waypoint with a heading counts as reached, rad.
    pub heading_tolerance: f64,
    /// If set, m: a push is ended early when the object strays farther than
    /// this from the segment it follows (see [`crate::PushWatch`]).
    pub corridor: Option<f64>,
    /// The task fails after this many pokes.
    pub max_pokes: usize,
    /// Pusher speed during a push, m/s.
    pub speed: f64,
    /// Whether observed pokes update the model during the task.
    pub online_update: bool,
    /// Whether the residuals of the task's pokes correct the model's
    /// predictions near them ([`crate::local_correction`]).
    pub local_correction: bool,
    /// The planner (its `weights` are the task's `W`).
    pub planner: PlannerConfig,
}

/// Why a task file could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// The file could not be read.
    #[error("cannot read task file {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The system's message.
        message: String,
    },
    /// The TOML does not parse or has unknown or missing keys.
    #[error("task file: {message}")]
    Parse {
        /// The parser's message (names the key and line).
        message: String,
    },
    /// A value is out of range.
    #[error("task {field} = {value}: {allowed}")]
    Field {
        /// The field (`waypoints[2][0]`).
        field: String,
        /// The value as written.
        value: String,
        /// The allowed range.
        allowed: String,
    },
    /// The `[planner]` table is invalid.
    #[error("task [planner]: {0}")]
    Planner(PlannerConfigError),
}


#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskFile {
    name: String,
    robot: String,
    #[serde(default)]
    tools: Vec<String>,
    object: String,
    start: [f64; 3],
    waypoints: Vec<[f64; 2]>,
    #[serde(default)]
    headings: Option<Vec<f64>>,
    tolerance: f64,
    #[serde(default = "default_lookahead")]
    lookahead: f64,
    #[serde(default = "default_heading_tolerance")]
    heading_tolerance: f64,
    #[serde(default)]
    corridor: Option<f64>,
    #[serde(default = "default_max_pokes")]
    max_pokes: usize,
    #[serde(default = "default_weights")]
    weights: [f64; 3],
    #[serde(default = "default_speed")]
    speed: f64,
    #[serde(default)]
    online_update: bool,
    #[serde(default)]
    local_correction: bool,
    #[serde(default)]
    planner: Option<toml::Value>,
}

fn default_lookahead() -> f64 {
    0.05
}
fn default_heading_tolerance() -> f64 {
    10.0
}
fn default_max_pokes() -> usize {
    200
}
fn default_weights() -> [f64; 3] {
    [1.0, 1.0, 0.0]
}
fn default_speed() -> f64 {
    0.05
}

fn field(field: impl Into<String>, value: impl fmt::Display, allowed: &str) -> TaskError {
    TaskError::Field { field: field.into(), value: value.to_string(), allowed: allowed.into() }
}

impl TaskDescription {
    /// Reads and validates a task file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, TaskError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| TaskError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_toml_str(&text)
    }

    /// Parses and validates the text of a task file.
    pub fn from_toml_str(text: &str) -> Result<Self, TaskError> {
        let f: TaskFile = toml::from_str(text).map_err(|e| TaskError::Parse { message: e.to_string() })?;
        let planner = match f.planner {
            None => PlannerConfig::default(),
            Some(v) => {
                let table = toml::to_string(&v).map_err(|e| TaskError::Parse { message: e.to_string() })?;
                let c: PlannerConfig =
                    toml::from_str(&table).map_err(|e| TaskError::Parse { message: format!("[planner]: {e}") })?;
                c
            }
        };
        let mut t = TaskDescription {
            name: f.name,
            robot: f.robot,
            tools: f.tools,
            object: f.object,
            start: [f.start[0], f.start[1], f.start[2].to_radians()],
            waypoints: f.waypoints,
            headings: f.headings.map(|h| h.iter().map(|d| d.to_radians()).collect()),
            tolerance: f.tolerance,
            lookahead: f.lookahead,
            heading_tolerance: f.heading_tolerance.to_radians(),
            corridor: f.corridor,
            max_pokes: f.max_pokes,
            speed: f.speed,
            online_update: f.online_update,
            local_correction: f.local_correction,
            planner,
        };
        t.planner.weights = f.weights;
        t.validate()?;
        Ok(t)
    }

    /// Checks every field (see the module docs for the ranges).
    pub fn validate(&self) -> Result<(), TaskError> {
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(field("name", format!("{:?}", self.name), "must be non-empty: letters, digits, _ and -"));
        }
        for (name, v) in [("robot", &self.robot), ("object", &self.object)] {
            if v.is_empty() {
                return Err(field(name, "\"\"", "must name a description"));
            }
        }
        for (i, v) in self.start.iter().enumerate() {
            if !v.is_finite() || (i < 2 && v.abs() > 5.0) {
                return Err(field(format!("start[{i}]"), v, "must be finite (positions within 5 m)"));
            }
        }
        if self.waypoints.is_empty() || self.waypoints.len() > MAX_TASK_WAYPOINTS {
            return Err(field("waypoints", format!("{} points", self.waypoints.len()), &format!("must hold 1..={MAX_TASK_WAYPOINTS} points")));
        }
        for (i, p) in self.waypoints.iter().enumerate() {
            for (k, v) in p.iter().enumerate() {
                if !v.is_finite() || v.abs() > 5.0 {
                    return Err(field(format!("waypoints[{i}][{k}]"), v, "must be finite, within 5 m of the table centre"));
                }
            }
        }
        if let Some(h) = &self.headings {
            if h.len() != self.waypoints.len() {
                return Err(field("headings", format!("{} values", h.len()), &format!("must hold one heading per waypoint ({})", self.waypoints.len())));
            }
            if let Some((i, v)) = h.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(field(format!("headings[{i}]"), v, "must be finite (degrees)"));
            }
            if self.planner.weights[2] == 0.0 {
                return Err(field("weights[2]", 0.0, "must be > 0 when the waypoints have headings (else the rotation is not controlled)"));
            }
        }
        if !(self.heading_tolerance.is_finite() && self.heading_tolerance > 0.0 && self.heading_tolerance <= core::f64::consts::PI) {
            return Err(field("heading_tolerance", self.heading_tolerance.to_degrees(), "must be in (0, 180] degrees"));
        }
        if !(self.lookahead.is_finite() && (0.0..=0.5).contains(&self.lookahead)) {
            return Err(field("lookahead", self.lookahead, "must be in [0, 0.5] m"));
        }
        if let Some(c) = self.corridor {
            if !(c.is_finite() && c > 0.0 && c <= 0.5) {
                return Err(field("corridor", c, "must be in (0, 0.5] m"));
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance <= 0.5) {
            return Err(field("tolerance", self.tolerance, "must be in (0, 0.5] m"));
        }
        if !(1..=100_000).contains(&self.max_pokes) {
            return Err(field("max_pokes", self.max_pokes, "must be in 1..=100000"));
        }
        if !(self.speed.is_finite() && self.speed > 0.0 && self.speed <= 0.5) {
            return Err(field("speed", self.speed, "must be in (0, 0.5] m/s"));
        }
        self.planner.validate().map_err(TaskError::Planner)
    }

    /// The polyline the object's centre should follow: the start position,
    /// then every waypoint.
    pub fn polyline(&self) -> Vec<[f64; 2]> {
        let mut v = vec![[self.start[0], self.start[1]]];
        v.extend_from_slice(&self.waypoints);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "square"
robot = "pa10"
object = "square"
start = [0.0, 0.0, 90.0]
waypoints = [[0.15, 0.15], [0.15, -0.15]]
tolerance = 0.008
weights = [1.0, 1.0, 0.02]
[planner]
push_max = 0.02
"#;

    #[test]
    fn parses_a_task_with_planner_overrides() {
        let t = TaskDescription::from_toml_str(GOOD).unwrap();
        assert_eq!(t.waypoints.len(), 2);
        assert!((t.start[2] - core::f64::consts::FRAC_PI_2).abs() < 1e-12, "heading is given in degrees");
        assert_eq!(t.planner.weights, [1.0, 1.0, 0.02]);
        assert_eq!(t.planner.push_max, 0.02);
        assert_eq!(t.max_pokes, 200);
        assert_eq!(t.polyline(), vec![[0.0, 0.0], [0.15, 0.15], [0.15, -0.15]]);
    }

    #[test]
    fn bad_values_name_the_field_the_value_and_the_range() {
        let e = TaskDescription::from_toml_str(&GOOD.replace("tolerance = 0.008", "tolerance = -1.0")).unwrap_err();
        assert_eq!(e.to_string(), "task tolerance = -1: must be in (0, 0.5] m");
        let e = TaskDescription::from_toml_str(&GOOD.replace("[0.15, -0.15]]", "[0.15, nan]]")).unwrap_err();
        assert!(e.to_string().starts_with("task waypoints[1][1] = NaN"), "{e}");
        let e = TaskDescription::from_toml_str(&GOOD.replace("push_max = 0.02", "push_max = 0.0001")).unwrap_err();
        assert!(e.to_string().contains("push_max"), "{e}");
        let e = TaskDescription::from_toml_str(&GOOD.replace("weights = [1.0, 1.0, 0.02]", "weights = [0.0, 0.0, 0.0]"))
            .unwrap_err();
        assert!(e.to_string().contains("weights"), "{e}");
    }

    #[test]
    fn headings_need_one_per_waypoint_and_a_rotation_weight() {
        let with = GOOD.replace("tolerance = 0.008", "tolerance = 0.008\nheadings = [0.0, 45.0]");
        let t = TaskDescription::from_toml_str(&with).unwrap();
        assert!((t.headings.unwrap()[1] - core::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let e = TaskDescription::from_toml_str(&with.replace("[0.0, 45.0]", "[0.0]")).unwrap_err();
        assert!(e.to_string().starts_with("task headings = 1 values"), "{e}");
        let e = TaskDescription::from_toml_str(&with.replace("weights = [1.0, 1.0, 0.02]", "weights = [1.0, 1.0, 0.0]")).unwrap_err();
        assert!(e.to_string().contains("weights[2]"), "{e}");
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = TaskDescription::from_toml_str(&format!("colour = 1\n{GOOD}")).unwrap_err();
        assert!(matches!(e, TaskError::Parse { .. }), "{e}");
        let e = TaskDescription::from_toml_str(&GOOD.replace("push_max", "push_maxx")).unwrap_err();
        assert!(e.to_string().contains("push_maxx"), "{e}");
    }

    #[test]
    fn corridor_and_lookahead_are_checked() {
        let e = TaskDescription::from_toml_str(&GOOD.replace("tolerance = 0.008", "tolerance = 0.008\ncorridor = 0.0")).unwrap_err();
        assert!(e.to_string().contains("corridor"), "{e}");
        let t = TaskDescription::from_toml_str(&GOOD.replace("tolerance = 0.008", "tolerance = 0.008\ncorridor = 0.02")).unwrap();
        assert_eq!(t.corridor, Some(0.02));
        assert_eq!(TaskDescription::from_toml_str(GOOD).unwrap().corridor, None);
        let e = TaskDescription::from_toml_str(&GOOD.replace("tolerance = 0.008", "tolerance = 0.008\nlookahead = -0.1")).unwrap_err();
        assert!(e.to_string().contains("lookahead"), "{e}");
    }
}
