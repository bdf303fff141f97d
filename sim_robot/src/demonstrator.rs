//! A scripted external pusher (simulation only): stands in for a human
//! demonstrator who pokes the object with a marked stick.
//!
//! The script (`sim_robot --demonstrator FILE`, example in
//! `config/demonstrator.toml`) gives the stick's radius, its marker and a list
//! of straight strokes. Each stroke waits `after_s` with the stick away from
//! the table, then sets the stick down at `start` and moves it at constant
//! `speed` for `length` along `direction_deg` (counter-clockwise from world
//! +x), then lifts it away again. The stick is a kinematic vertical cylinder
//! in the physics world (the same kind of body as the robot's pushers, so it
//! pushes the object with the same friction model) and, for the camera, an
//! occluder with a disc marker on its top at `marker_height`.
//!
//! [`DemonstratorSchedule`] precomputes the strokes as time intervals; its
//! [`stick_at`](DemonstratorSchedule::stick_at) is allocation-free, for the
//! 1 kHz loop.

use serde::Deserialize;
use std::path::Path;

/// Height of the stick's lower end above the table during a stroke, m (it
/// touches only the object's sides).
pub const STICK_TIP_Z: f64 = 0.001;
/// Largest number of strokes in a script.
pub const MAX_STROKES: usize = 1000;

/// One straight stroke of the stick.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stroke {
    /// Where the stick is set down, `world` x, y, m.
    pub start: [f64; 2],
    /// Direction of travel, degrees counter-clockwise from world +x.
    pub direction_deg: f64,
    /// Distance travelled, m.
    pub length: f64,
    /// Constant speed of travel, m/s.
    pub speed: f64,
    /// Idle time before the stroke (stick away from the table), s.
    pub after_s: f64,
}

/// A demonstrator script (the TOML file).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemonstratorScript {
    /// Radius of the stick, m.
    pub stick_radius: f64,
    /// Colour of the marker on the stick's top, RGB.
    pub marker_rgb: [u8; 3],
    /// Height of the marker (the stick's top) above the table, m.
    pub marker_height: f64,
    /// Radius of the marker disc, m.
    pub marker_radius: f64,
    /// The strokes, in order.
    #[serde(rename = "stroke")]
    pub strokes: Vec<Stroke>,
}

/// Why a demonstrator script was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemonstratorError {
    /// The file could not be read, or is not valid TOML for the format
    /// (toml's message names key and line).
    #[error("demonstrator script {0}")]
    File(#[from] poke_description::ConfigError),
    /// A value outside its allowed range.
    #[error("demonstrator script {field} = {value}: must be {allowed}")]
    Value {
        /// Field path, e.g. `stroke[2].speed`.
        field: String,
        /// The offending value.
        value: f64,
        /// The allowed range in words.
        allowed: &'static str,
    },
}


fn check(field: impl Into<String>, value: f64, ok: bool, allowed: &'static str) -> Result<(), DemonstratorError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(DemonstratorError::Value { field: field.into(), value, allowed })
    }
}

impl DemonstratorScript {
    /// Reads and validates a script file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, DemonstratorError> {
        let (text, origin) = poke_description::read_toml_text(path.as_ref())?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parses and validates a script from TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, DemonstratorError> {
        let s: DemonstratorScript = poke_description::parse_toml(text, origin)?;
        s.validate()?;
        Ok(s)
    }

    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), DemonstratorError> {
        let r = self.stick_radius;
        check("stick_radius", r, r > 0.0 && r <= 0.05, "in (0, 0.05] m")?;
        let h = self.marker_height;
        check("marker_height", h, h >= 0.01 && h <= 0.5, "in [0.01, 0.5] m")?;
        let mr = self.marker_radius;
        check("marker_radius", mr, mr > 0.0 && mr <= 0.05, "in (0, 0.05] m")?;
        let n = self.strokes.len();
        check("stroke.len", n as f64, (1..=MAX_STROKES).contains(&n), "in 1..=1000 strokes")?;
        for (i, s) in self.strokes.iter().enumerate() {
            for k in 0..2 {
                let v = s.start[k];
                check(format!("stroke[{i}].start[{k}]"), v, v.abs() <= 2.0, "finite, |v| <= 2 m")?;
            }
            let d = s.direction_deg;
            check(format!("stroke[{i}].direction_deg"), d, d.abs() <= 360.0, "in [-360, 360] deg")?;
            check(format!("stroke[{i}].length"), s.length, s.length > 0.0 && s.length <= 2.0, "in (0, 2] m")?;
            check(format!("stroke[{i}].speed"), s.speed, s.speed >= 0.001 && s.speed <= 1.0, "in [0.001, 1] m/s")?;
            check(format!("stroke[{i}].after_s"), s.after_s, s.after_s >= 0.0 && s.after_s <= 3600.0, "in [0, 3600] s")?;
        }
        Ok(())
    }

    /// Checks that every stroke starts and ends on a table of `size` (x, y, m)
    /// centred on the `world` origin.
    pub fn check_on_table(&self, size: [f64; 2]) -> Result<(), DemonstratorError> {
        let half = [size[0] * 0.5, size[1] * 0.5];
        for (i, s) in self.strokes.iter().enumerate() {
            let (sn, cs) = s.direction_deg.to_radians().sin_cos();
            let end = [s.start[0] + cs * s.length, s.start[1] + sn * s.length];
            for (what, p) in [("start", s.start), ("end", end)] {
                for k in 0..2 {
                    if p[k].abs() > half[k] {
                        let field = format!("stroke[{i}].{what}[{k}]");
                        return Err(DemonstratorError::Value {
                            field,
                            value: p[k],
                            allowed: "on the table (|v| <= half the table size of config/sim.toml)",
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

/// One stroke as a time interval.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    t0: f64,
    t1: f64,
    start: [f64; 2],
    velocity: [f64; 2],
}

/// The strokes of a script laid out in time (precomputed once).
#[derive(Debug, Clone, PartialEq)]
pub struct DemonstratorSchedule {
    segments: Vec<Segment>,
    cursor: usize,
}

impl DemonstratorSchedule {
    /// Lays out the strokes of a (validated) script, the first idle time
    /// counting from time 0.
    pub fn new(script: &DemonstratorScript) -> Self {
        let mut t = 0.0;
        let mut segments = Vec::with_capacity(script.strokes.len());
        for s in &script.strokes {
            let t0 = t + s.after_s;
            let t1 = t0 + s.length / s.speed;
            let (sn, cs) = s.direction_deg.to_radians().sin_cos();
            segments.push(Segment { t0, t1, start: s.start, velocity: [cs * s.speed, sn * s.speed] });
            t = t1;
        }
        DemonstratorSchedule { segments, cursor: 0 }
    }

    /// Where the stick stands on the table at time `t_s` (s since the start),
    /// or `None` while it is away (between strokes and after the last).
    /// Allocation-free; fastest for non-decreasing `t_s`.
    pub fn stick_at(&mut self, t_s: f64) -> Option<[f64; 2]> {
        if self.cursor > 0 && t_s <= self.segments[self.cursor - 1].t1 {
            // Time went back: search from the start.
            self.cursor = 0;
        }
        while self.segments.get(self.cursor).is_some_and(|s| t_s > s.t1) {
            self.cursor += 1;
        }
        let s = self.segments.get(self.cursor)?;
        if t_s < s.t0 || t_s > s.t1 {
            return None;
        }
        let dt = t_s - s.t0;
        Some([s.start[0] + s.velocity[0] * dt, s.start[1] + s.velocity[1] * dt])
    }

    /// Time at which the last stroke ends, s.
    pub fn end_s(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.t1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCRIPT: &str = r#"
stick_radius = 0.006
marker_rgb = [230, 200, 40]
marker_height = 0.06
marker_radius = 0.009
[[stroke]]
start = [-0.1, 0.0]
direction_deg = 0.0
length = 0.1
speed = 0.05
after_s = 1.0
[[stroke]]
start = [0.0, -0.1]
direction_deg = 90.0
length = 0.05
speed = 0.05
after_s = 0.5
"#;

    #[test]
    fn the_schedule_follows_the_strokes() {
        let s = DemonstratorScript::from_toml_str(SCRIPT, "test").unwrap();
        let mut d = DemonstratorSchedule::new(&s);
        assert_eq!(d.stick_at(0.5), None);
        let p = d.stick_at(2.0).unwrap();
        assert!((p[0] + 0.05).abs() < 1e-12 && p[1].abs() < 1e-12, "{p:?}");
        assert_eq!(d.stick_at(3.2), None); // between strokes (3.0 .. 3.5)
        let p = d.stick_at(4.0).unwrap();
        assert!(p[0].abs() < 1e-12 && (p[1] + 0.075).abs() < 1e-12, "{p:?}");
        assert_eq!(d.stick_at(4.6), None);
        assert!((d.end_s() - 4.5).abs() < 1e-12);
        // Going back in time works too.
        assert!(d.stick_at(1.5).is_some());
    }

    #[test]
    fn bad_scripts_name_field_value_and_range() {
        let bad = SCRIPT.replace("speed = 0.05\nafter_s = 0.5", "speed = -1.0\nafter_s = 0.5");
        let e = DemonstratorScript::from_toml_str(&bad, "x").unwrap_err();
        assert_eq!(e.to_string(), "demonstrator script stroke[1].speed = -1: must be in [0.001, 1] m/s");
        let bad = SCRIPT.replace("stick_radius = 0.006", "stick_radius = nan");
        let e = DemonstratorScript::from_toml_str(&bad, "x").unwrap_err();
        assert!(e.to_string().contains("stick_radius = NaN"), "{e}");
        let bad = SCRIPT.replace("marker_rgb = [230, 200, 40]", "marker_rgb = [230, 300, 40]");
        assert!(matches!(DemonstratorScript::from_toml_str(&bad, "x"), Err(DemonstratorError::File(poke_description::ConfigError::Parse { .. }))));
        let s = DemonstratorScript::from_toml_str(SCRIPT, "x").unwrap();
        let e = s.check_on_table([0.1, 0.8]).unwrap_err();
        assert!(e.to_string().starts_with("demonstrator script stroke[0].start[0] = -0.1: must be on the table"), "{e}");
        let repo = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/demonstrator.toml");
        DemonstratorScript::load(repo).unwrap_or_else(|e| panic!("{e}"));
    }
}
