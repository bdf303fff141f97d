//! `config/perception.toml`: colour classes, tracker thresholds, pose, blend
//! and velocity-filter settings. Parsed with serde + toml, validated with
//! errors that name the field, the value and the allowed range.

use serde::Deserialize;
use std::path::Path;

/// The only configuration file version this build reads.
pub const PERCEPTION_CONFIG_VERSION: u32 = 1;

/// A colour class: an HSV box. Hue in degrees 0..360 (the range wraps through
/// 0 when `hue[0] > hue[1]`), saturation and value in 0..1 (value = max(R,G,B)/255).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColourClass {
    /// Class name; the tracker uses `object_a`, `object_b`, `pusher` and
    /// (optionally) `occluder`.
    pub name: String,
    /// Hue range `[min, max]`, degrees.
    pub hue: [f64; 2],
    /// Saturation range `[min, max]`, 0..1.
    pub sat: [f64; 2],
    /// Value range `[min, max]`, 0..1.
    pub val: [f64; 2],
}

/// Image size the tracker accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageConfig {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// Capacities of the segmenter (all storage is allocated once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmenterConfig {
    /// Most runs (row segments of one class) per frame; more sets `overflow`.
    pub max_runs: usize,
    /// Most connected components per frame; more sets `overflow`.
    pub max_blobs: usize,
    /// Pixel connectivity, 4 or 8.
    pub connectivity: u32,
}

/// Marker acceptance thresholds of the tracker.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerConfig {
    /// Blobs smaller than this are ignored, pixels.
    pub min_area_px: u32,
    /// A second blob of the same class at least this fraction of the largest
    /// one's area makes the marker ambiguous (0..1).
    pub ambiguity_ratio: f64,
    /// Smallest accepted fill: blob area / area of the ellipse with the same
    /// second moments (1 for a whole ellipse).
    pub min_fill: f64,
    /// Accepted range of measured / expected area (expected area needs a
    /// calibration and the marker geometry).
    pub area_ratio: [f64; 2],
    /// A blob with a pixel of an occluder blob within this many pixels is `Occluded`.
    pub occluder_margin_px: u32,
    /// Occluder blobs smaller than this are ignored, pixels (colour fringes
    /// between complementary colours can look grey).
    pub occluder_min_area_px: u32,
    /// Apply the occluder check to the object markers.
    pub occluder_check_object: bool,
    /// Apply the occluder check to the pusher marker (off by default: the stick
    /// is attached to the pusher and always touches its marker in the image).
    pub occluder_check_pusher: bool,
}

/// Object pose estimation settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    /// Standard deviation of a marker centroid, pixels (from the noise level).
    pub centroid_sigma_px: f64,
    /// Largest accepted difference between the measured and the known marker
    /// distance, m; a larger one means a wrong blob: the pose is refused.
    pub max_distance_error: f64,
}

/// Vision/kinematics blend of the pusher position.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlendConfig {
    /// At or below this height above the calibrated plane vision has weight 1, m.
    pub full_vision_below: f64,
    /// At or above this height above the calibrated plane vision has weight 0, m.
    pub zero_vision_above: f64,
}

/// Velocity filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityConfig {
    /// Samples in the fit window (order + 1 ..= 32).
    pub window: usize,
    /// Polynomial order of the local fit, 1 or 2.
    pub order: usize,
    /// A gap longer than this restarts the filter, ms.
    pub max_gap_ms: u64,
}

/// The demonstrator's stick marker (`[demonstrator]`, optional): someone
/// else's pusher, whose table-plane position perception publishes on
/// `poke/perception/demonstrator`. Its colour box becomes the colour class
/// `demonstrator` (after the `[[class]]` ones).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemonstratorConfig {
    /// Hue range `[min, max]` of the marker, degrees (wraps as for a class).
    pub hue: [f64; 2],
    /// Saturation range `[min, max]`, 0..1.
    pub sat: [f64; 2],
    /// Value range `[min, max]`, 0..1.
    pub val: [f64; 2],
    /// Height of the marker's plane above the table, m.
    pub marker_height: f64,
    /// Radius of the marker disc, m.
    pub marker_radius: f64,
    /// Radius of the stick at the table, m (the learner's contact distance).
    pub stick_radius: f64,
}

/// Name of the colour class made from [`DemonstratorConfig`].
pub const DEMONSTRATOR_CLASS: &str = "demonstrator";

impl DemonstratorConfig {
    /// The colour class of the marker.
    pub fn class(&self) -> ColourClass {
        ColourClass { name: DEMONSTRATOR_CLASS.into(), hue: self.hue, sat: self.sat, val: self.val }
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for k in 0..2 {
            check(format!("demonstrator.hue[{k}]"), self.hue[k], (0.0..=360.0).contains(&self.hue[k]), "in 0..=360 deg")?;
            check(format!("demonstrator.sat[{k}]"), self.sat[k], (0.0..=1.0).contains(&self.sat[k]), "in 0..=1")?;
            check(format!("demonstrator.val[{k}]"), self.val[k], (0.0..=1.0).contains(&self.val[k]), "in 0..=1")?;
        }
        check("demonstrator.sat[1]", self.sat[1], self.sat[1] >= self.sat[0], ">= demonstrator.sat[0]")?;
        check("demonstrator.val[1]", self.val[1], self.val[1] >= self.val[0], ">= demonstrator.val[0]")?;
        let h = self.marker_height;
        check("demonstrator.marker_height", h, (0.0..=0.5).contains(&h), "in [0, 0.5] m")?;
        let r = self.marker_radius;
        check("demonstrator.marker_radius", r, r > 0.0 && r <= 0.05, "in (0, 0.05] m")?;
        let s = self.stick_radius;
        check("demonstrator.stick_radius", s, s > 0.0 && s <= 0.05, "in (0, 0.05] m")?;
        Ok(())
    }
}

/// The whole perception configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionConfig {
    /// File format version ([`PERCEPTION_CONFIG_VERSION`]).
    pub version: u32,
    /// Image size.
    pub image: ImageConfig,
    /// Segmenter capacities.
    pub segmenter: SegmenterConfig,
    /// Colour classes.
    #[serde(rename = "class")]
    pub classes: Vec<ColourClass>,
    /// Tracker thresholds.
    pub tracker: TrackerConfig,
    /// Pose settings.
    pub pose: PoseConfig,
    /// Pusher blend settings.
    pub blend: BlendConfig,
    /// Velocity filter settings.
    pub velocity: VelocityConfig,
    /// The demonstrator's stick marker, if perception is to track one.
    #[serde(default)]
    pub demonstrator: Option<DemonstratorConfig>,
}

/// How the text of a perception configuration is named in errors when it
/// did not come from a file.
const PERCEPTION_CONFIG_ORIGIN: &str = "perception config";

/// Why a perception configuration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read, its text is not valid TOML for this schema
    /// (toml's message names key and line), or its `version` is not
    /// [`PERCEPTION_CONFIG_VERSION`].
    #[error(transparent)]
    File(#[from] poke_description::ConfigError),
    /// A value outside its allowed range.
    #[error("perception config {field} = {value}: must be {allowed}")]
    Value {
        /// Field path, e.g. `class[2].hue[0]` or `tracker.min_fill`.
        field: String,
        /// The offending value.
        value: f64,
        /// The allowed range in words.
        allowed: &'static str,
    },
    /// A colour class the tracker needs is missing.
    #[error("perception config: colour class {name:?} is missing ([[class]] name = {name:?})")]
    MissingClass {
        /// Its name.
        name: &'static str,
    },
    /// Two colour classes have the same name.
    #[error("perception config: colour class {name:?} is defined twice")]
    DuplicateClass {
        /// The name.
        name: String,
    },
}

pub(crate) fn check(field: impl Into<String>, value: f64, ok: bool, allowed: &'static str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Value { field: field.into(), value, allowed })
    }
}

/// Largest number of colour classes.
pub const MAX_CLASSES: usize = 15;

impl ColourClass {
    /// Checks the ranges; `i` is the class's index for error messages.
    pub fn validate(&self, i: usize) -> Result<(), ConfigError> {
        for k in 0..2 {
            check(format!("class[{i}].hue[{k}]"), self.hue[k], (0.0..=360.0).contains(&self.hue[k]), "in 0..=360 deg")?;
            check(format!("class[{i}].sat[{k}]"), self.sat[k], (0.0..=1.0).contains(&self.sat[k]), "in 0..=1")?;
            check(format!("class[{i}].val[{k}]"), self.val[k], (0.0..=1.0).contains(&self.val[k]), "in 0..=1")?;
        }
        check(format!("class[{i}].sat[1]"), self.sat[1], self.sat[1] >= self.sat[0], ">= sat[0]")?;
        check(format!("class[{i}].val[1]"), self.val[1], self.val[1] >= self.val[0], ">= val[0]")?;
        Ok(())
    }

    /// True if the colour (0..255 per channel, as f64) is in the class.
    pub fn contains(&self, r: f64, g: f64, b: f64) -> bool {
        let (h, s, v) = hsv(r, g, b);
        let hue_ok = if self.hue[0] <= self.hue[1] {
            h >= self.hue[0] && h <= self.hue[1]
        } else {
            h >= self.hue[0] || h <= self.hue[1]
        };
        hue_ok && s >= self.sat[0] && s <= self.sat[1] && v >= self.val[0] && v <= self.val[1]
    }
}

/// RGB (0..255) → (hue degrees 0..360, saturation 0..1, value 0..1).
pub fn hsv(r: f64, g: f64, b: f64) -> (f64, f64, f64) {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let v = max / 255.0;
    if max <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let d = max - min;
    let s = d / max;
    if d <= 0.0 {
        return (0.0, s, v);
    }
    let mut h = if max == r {
        60.0 * ((g - b) / d)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    if h < 0.0 {
        h += 360.0;
    }
    (h, s, v)
}

impl PerceptionConfig {
    /// Reads and validates a configuration file.
    pub fn load(path: impl AsRef<Path>) -> Result<PerceptionConfig, ConfigError> {
        let (text, origin) = poke_description::read_toml_text(path.as_ref())?;
        Self::parse(&text, &origin)
    }

    /// Parses and validates a configuration (the format of `config/perception.toml`).
    pub fn from_toml_str(text: &str) -> Result<PerceptionConfig, ConfigError> {
        Self::parse(text, PERCEPTION_CONFIG_ORIGIN)
    }

    /// Parses and validates the text; `origin` names it in errors of the file.
    fn parse(text: &str, origin: &str) -> Result<PerceptionConfig, ConfigError> {
        let cfg: PerceptionConfig = poke_description::parse_toml(text, origin)?;
        poke_description::check_version(origin, cfg.version, PERCEPTION_CONFIG_VERSION)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every value (and the version).
    pub fn validate(&self) -> Result<(), ConfigError> {
        poke_description::check_version(PERCEPTION_CONFIG_ORIGIN, self.version, PERCEPTION_CONFIG_VERSION)?;
        let im = &self.image;
        check("image.width", im.width as f64, (16..=8192).contains(&im.width), "in 16..=8192 px")?;
        check("image.height", im.height as f64, (16..=8192).contains(&im.height), "in 16..=8192 px")?;
        let s = &self.segmenter;
        check("segmenter.max_runs", s.max_runs as f64, (16..=4_000_000).contains(&s.max_runs), "in 16..=4000000")?;
        check("segmenter.max_blobs", s.max_blobs as f64, (4..=s.max_runs).contains(&s.max_blobs), "in 4..=segmenter.max_runs")?;
        check("segmenter.connectivity", s.connectivity as f64, s.connectivity == 4 || s.connectivity == 8, "4 or 8")?;
        check("class.len", self.classes.len() as f64, (1..=MAX_CLASSES).contains(&self.classes.len()), "in 1..=15 classes")?;
        for (i, c) in self.classes.iter().enumerate() {
            c.validate(i)?;
            if self.classes[..i].iter().any(|o| o.name == c.name) {
                return Err(ConfigError::DuplicateClass { name: c.name.clone() });
            }
        }
        if let Some(d) = &self.demonstrator {
            d.validate()?;
            if self.classes.iter().any(|c| c.name == DEMONSTRATOR_CLASS) {
                return Err(ConfigError::DuplicateClass { name: DEMONSTRATOR_CLASS.into() });
            }
            let n = self.classes.len() + 1;
            check("class.len", n as f64, n <= MAX_CLASSES, "in 1..=14 classes with [demonstrator]")?;
        }
        for name in ["object_a", "object_b", "pusher"] {
            if !self.classes.iter().any(|c| c.name == name) {
                return Err(ConfigError::MissingClass { name });
            }
        }
        let t = &self.tracker;
        check("tracker.min_area_px", t.min_area_px as f64, t.min_area_px >= 1, ">= 1 px")?;
        check("tracker.ambiguity_ratio", t.ambiguity_ratio, t.ambiguity_ratio > 0.0 && t.ambiguity_ratio <= 1.0, "in (0, 1]")?;
        check("tracker.min_fill", t.min_fill, (0.0..1.0).contains(&t.min_fill), "in [0, 1)")?;
        check("tracker.area_ratio[0]", t.area_ratio[0], t.area_ratio[0] > 0.0 && t.area_ratio[0] < 1.0, "in (0, 1)")?;
        check("tracker.area_ratio[1]", t.area_ratio[1], t.area_ratio[1] > 1.0 && t.area_ratio[1] < 10.0, "in (1, 10)")?;
        check("tracker.occluder_margin_px", t.occluder_margin_px as f64, t.occluder_margin_px <= 16, "in 0..=16 px")?;
        check("tracker.occluder_min_area_px", t.occluder_min_area_px as f64, t.occluder_min_area_px >= 1, ">= 1 px")?;
        let p = &self.pose;
        check("pose.centroid_sigma_px", p.centroid_sigma_px, p.centroid_sigma_px > 0.0 && p.centroid_sigma_px < 100.0, "in (0, 100) px")?;
        check("pose.max_distance_error", p.max_distance_error, p.max_distance_error > 0.0 && p.max_distance_error < 1.0, "in (0, 1) m")?;
        let b = &self.blend;
        check("blend.full_vision_below", b.full_vision_below, b.full_vision_below >= 0.0 && b.full_vision_below < 1.0, "in [0, 1) m")?;
        check(
            "blend.zero_vision_above",
            b.zero_vision_above,
            b.zero_vision_above > b.full_vision_below && b.zero_vision_above < 1.0,
            "in (blend.full_vision_below, 1) m",
        )?;
        let v = &self.velocity;
        check("velocity.order", v.order as f64, v.order == 1 || v.order == 2, "1 or 2")?;
        check("velocity.window", v.window as f64, v.window > v.order && v.window <= crate::velocity::MAX_WINDOW, "in order+1..=32 samples")?;
        check("velocity.max_gap_ms", v.max_gap_ms as f64, (1..=10_000).contains(&v.max_gap_ms), "in 1..=10000 ms")?;
        Ok(())
    }
}
