//! The table's reference marks (`config/table.toml`): colour discs fixed on
//! the table top at known positions of the table frame (`world`). The robot
//! registers its own frame to the table with them: its camera calibration
//! maps the image into the frame of its nominal kinematics, which an arm's
//! kinematic error shifts against the table; seeing the marks through that
//! calibration measures the shift (`poke calibrate`, `[registration]`).
//!
//! # File format
//!
//! ```toml
//! marker_radius = 0.01          # m
//! marker_rgb = [40, 190, 210]   # what the simulator draws
//! marker_class = "table_mark"   # perception's colour class for them
//! marks = [[0.25, -0.18], [0.25, 0.18]]   # x, y in the table frame, m
//! ```

use crate::config_error::{parse_toml, read_toml_text, ConfigError};
use serde::Deserialize;
use std::path::Path;

/// Most marks a table can have.
pub const MAX_TABLE_MARKS: usize = 8;

/// The table's reference marks.
#[derive(Debug, Clone, PartialEq)]
pub struct TableDescription {
    /// Where the description came from, for messages.
    pub origin: String,
    /// Disc radius, m.
    pub marker_radius: f64,
    /// Disc colour, RGB.
    pub marker_rgb: [u8; 3],
    /// Perception's colour class of the discs.
    pub marker_class: String,
    /// Disc centres (x, y) on the table top, table frame, m.
    pub marks: Vec<[f64; 2]>,
}


#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTable {
    marker_radius: f64,
    marker_rgb: [u8; 3],
    marker_class: String,
    marks: Vec<[f64; 2]>,
}

impl TableDescription {
    /// Reads and checks a table description file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let (text, origin) = read_toml_text(path.as_ref())?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parses and checks a table description; `origin` names it in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let raw: RawTable = parse_toml(text, origin)?;
        let invalid = |field: &str, value: String, allowed: &str| {
            ConfigError::value(origin, field, value, format!("must be {allowed}"))
        };
        if !(raw.marker_radius.is_finite() && (0.002..=0.05).contains(&raw.marker_radius)) {
            return Err(invalid("marker_radius", format!("{} m", raw.marker_radius), "in 0.002..=0.05 m"));
        }
        if raw.marker_class.trim().is_empty() {
            return Err(invalid("marker_class", format!("{:?}", raw.marker_class), "a colour class name"));
        }
        if !(3..=MAX_TABLE_MARKS).contains(&raw.marks.len()) {
            return Err(invalid("marks.len()", raw.marks.len().to_string(), "in 3..=8 (a registration needs 3)"));
        }
        for (i, m) in raw.marks.iter().enumerate() {
            if !(m[0].is_finite() && m[1].is_finite()) {
                return Err(invalid(&format!("marks[{i}]"), format!("{m:?}"), "finite"));
            }
            for (j, n) in raw.marks.iter().enumerate().take(i) {
                let d = (m[0] - n[0]).hypot(m[1] - n[1]);
                if d < 0.1 {
                    return Err(invalid(
                        &format!("marks[{i}]"),
                        format!("{m:?} ({:.3} m from marks[{j}])", d),
                        "at least 0.1 m from every other mark",
                    ));
                }
            }
        }
        Ok(TableDescription {
            origin: origin.to_string(),
            marker_radius: raw.marker_radius,
            marker_rgb: raw.marker_rgb,
            marker_class: raw.marker_class,
            marks: raw.marks,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "marker_radius = 0.01\nmarker_rgb = [40, 190, 210]\nmarker_class = \"table_mark\"\nmarks = [[0.25, -0.18], [0.25, 0.18], [0.0, 0.24]]\n";

    #[test]
    fn parses_and_names_bad_fields() {
        let t = TableDescription::from_toml_str(TEXT, "t.toml").unwrap();
        assert_eq!(t.marks.len(), 3);
        let e = TableDescription::from_toml_str(&TEXT.replace("[0.0, 0.24]", "[0.25, 0.2]"), "t.toml").unwrap_err();
        assert_eq!(e.to_string(), "t.toml: marks[2] = [0.25, 0.2] (0.020 m from marks[1]): must be at least 0.1 m from every other mark");
        let e = TableDescription::from_toml_str(&TEXT.replace(", [0.0, 0.24]", ""), "t.toml").unwrap_err();
        assert_eq!(e.to_string(), "t.toml: marks.len() = 2: must be in 3..=8 (a registration needs 3)");
        let e = TableDescription::from_toml_str(&TEXT.replace("0.01\n", "0.5\n"), "t.toml").unwrap_err();
        assert!(e.to_string().contains("marker_radius = 0.5 m"), "{e}");
    }

    #[test]
    fn the_repository_table_loads() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        TableDescription::load(root.join("config/table.toml")).unwrap();
    }
}
