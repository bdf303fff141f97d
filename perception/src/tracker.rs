//! The marker tracker: validates a camera frame, segments it and picks the
//! two object markers and the pusher marker, each with a status saying
//! whether its centroid can be trusted.

use crate::calibration::Calibration;
use crate::config::{ConfigError, PerceptionConfig, TrackerConfig};
use crate::segmenter::{Blob, Segmenter};
use poke_contract::{FrameHeader, PixelFormat};

/// What became of one marker in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerStatus {
    /// Found and whole: the centroid is trustworthy.
    Ok,
    /// No blob of the marker's colour (at least `min_area_px`).
    NotFound,
    /// The blob touches the image border (cut off).
    AtImageBorder,
    /// Two blobs of comparable size (e.g. a marker split by an occluder).
    Ambiguous,
    /// Area much smaller than expected (partly hidden).
    TooSmall,
    /// Area much larger than expected (merged with something of its colour).
    TooLarge,
    /// The shape is not an ellipse (notched, merged).
    BadShape,
    /// An occluder (arm, stick) touches the blob: it may hide part of it.
    Occluded,
}

impl MarkerStatus {
    /// A short lower-case name, for logs and heartbeat details.
    pub fn name(self) -> &'static str {
        match self {
            MarkerStatus::Ok => "ok",
            MarkerStatus::NotFound => "not found",
            MarkerStatus::AtImageBorder => "at image border",
            MarkerStatus::Ambiguous => "ambiguous",
            MarkerStatus::TooSmall => "too small",
            MarkerStatus::TooLarge => "too large",
            MarkerStatus::BadShape => "bad shape",
            MarkerStatus::Occluded => "occluded",
        }
    }
}

/// One marker as seen in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerObservation {
    /// Verdict; the centroid is to be used only if `Ok`.
    pub status: MarkerStatus,
    /// Centroid (u, v) of the chosen blob, pixels (pixel centres at integers).
    pub centroid: [f64; 2],
    /// Area of the chosen blob, pixels.
    pub area: u32,
    /// Area the marker should have at `centroid` (from the calibration and
    /// the marker geometry), pixels; 0 if unknown.
    pub expected_area: f64,
    /// Ellipse fill of the blob (see [`Blob::fill`]).
    pub fill: f64,
    /// Confidence 0..1 (area agreement, shape; reduced for every doubt).
    pub confidence: f64,
    /// Number of blobs of the marker's colour above `min_area_px`.
    pub candidates: u32,
}

impl MarkerObservation {
    /// A marker that was not found.
    pub const NOT_FOUND: MarkerObservation = MarkerObservation {
        status: MarkerStatus::NotFound,
        centroid: [0.0, 0.0],
        area: 0,
        expected_area: 0.0,
        fill: 0.0,
        confidence: 0.0,
        candidates: 0,
    };

    /// True if the status is `Ok`.
    pub fn is_valid(&self) -> bool {
        self.status == MarkerStatus::Ok
    }

    /// True if a blob was found at all (whatever its status).
    pub fn is_found(&self) -> bool {
        self.status != MarkerStatus::NotFound
    }
}

/// The markers of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Object marker A (`object_a` colour).
    pub object_a: MarkerObservation,
    /// Object marker B (`object_b` colour).
    pub object_b: MarkerObservation,
    /// The pusher marker.
    pub pusher: MarkerObservation,
    /// The demonstrator's stick marker (`NOT_FOUND` unless `[demonstrator]`
    /// is configured).
    pub demonstrator: MarkerObservation,
    /// The segmenter ran out of capacity: blobs may be missing.
    pub overflow: bool,
}

impl Observation {
    /// Number of object markers found (any status): 0, 1 or 2.
    pub fn object_markers_found(&self) -> u32 {
        self.object_a.is_found() as u32 + self.object_b.is_found() as u32
    }
}

/// A frame the tracker refuses.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// `format` is not the `Rgb8` code.
    #[error("frame.format = {value}: expected {} (Rgb8)", PixelFormat::Rgb8.code())]
    Format {
        /// The code found.
        value: u32,
    },
    /// `width` differs from the configured width.
    #[error("frame.width = {value} px: expected {expected}")]
    Width {
        /// Width found.
        value: u32,
        /// Width expected.
        expected: u32,
    },
    /// `height` differs from the configured height.
    #[error("frame.height = {value} px: expected {expected}")]
    Height {
        /// Height found.
        value: u32,
        /// Height expected.
        expected: u32,
    },
    /// `stride` < width × 3.
    #[error("frame.stride = {value} bytes: must be >= {min}")]
    Stride {
        /// Stride found, bytes.
        value: u32,
        /// Smallest stride accepted, bytes.
        min: u32,
    },
    /// Fewer pixel bytes than stride × (height − 1) + width × 3.
    #[error("frame pixels = {len} bytes: expected >= {required} (truncated)")]
    Truncated {
        /// Bytes given.
        len: usize,
        /// Bytes needed.
        required: usize,
    },
}

/// Radius and plane height of a marker, for its expected image area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerGeometry {
    /// Marker radius, m.
    pub radius: f64,
    /// Height of the marker's plane above the table, m.
    pub height: f64,
}

/// The marker tracker (owns the segmenter; no allocation per frame).
pub struct Tracker {
    seg: Segmenter,
    cfg: TrackerConfig,
    width: u32,
    height: u32,
    label_a: u8,
    label_b: u8,
    /// The active tool's pusher marker class (default: `pusher`).
    label_pusher: u8,
    label_occluder: Option<u8>,
    /// Every marker class (all classes but the occluder): a blob touching
    /// another marker's blob may be partly hidden by it.
    marker_labels: heapless::Vec<u8, 32>,
    /// The demonstrator's marker class and geometry, if configured.
    demonstrator: Option<(u8, MarkerGeometry)>,
    calibration: Option<Calibration>,
    object_geometry: Option<MarkerGeometry>,
    pusher_geometry: Option<MarkerGeometry>,
}

impl Tracker {
    /// Builds a tracker from a (validated) configuration.
    pub fn new(cfg: &PerceptionConfig) -> Result<Tracker, ConfigError> {
        cfg.validate()?;
        let mut classes = cfg.classes.clone();
        if let Some(d) = &cfg.demonstrator {
            classes.push(d.class());
        }
        let seg = Segmenter::new(&classes, &cfg.segmenter, cfg.image.width as usize, cfg.image.height as usize);
        let label = |name: &'static str| seg.label_of(name).ok_or(ConfigError::MissingClass { name });
        let demonstrator = match &cfg.demonstrator {
            Some(d) => Some((
                label(crate::config::DEMONSTRATOR_CLASS)?,
                MarkerGeometry { radius: d.marker_radius, height: d.marker_height },
            )),
            None => None,
        };
        let label_occluder = seg.label_of("occluder");
        let marker_labels = (1..=classes.len().min(32) as u8).filter(|l| Some(*l) != label_occluder).collect();
        Ok(Tracker {
            label_a: label("object_a")?,
            label_b: label("object_b")?,
            label_pusher: label("pusher")?,
            label_occluder,
            marker_labels,
            demonstrator,
            seg,
            cfg: cfg.tracker,
            width: cfg.image.width,
            height: cfg.image.height,
            calibration: None,
            object_geometry: None,
            pusher_geometry: None,
        })
    }

    /// Sets (or clears) the calibration used to predict marker areas.
    pub fn set_calibration(&mut self, calibration: Option<Calibration>) {
        self.calibration = calibration;
    }

    /// The calibration in use.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// Sets the object markers' radius and plane height (the object's top).
    pub fn set_object_marker_geometry(&mut self, geometry: Option<MarkerGeometry>) {
        self.object_geometry = geometry;
    }

    /// The segmenter label of colour class `name`, if the configuration has it.
    pub fn class_label(&self, name: &str) -> Option<u8> {
        self.seg.label_of(name)
    }

    /// Chooses the colour class (a [`Tracker::class_label`]) of the pusher
    /// marker to track: the active tool's. Markers of other classes (the
    /// other tools') are never taken for it.
    pub fn set_pusher_label(&mut self, label: u8) {
        self.label_pusher = label;
    }

    /// Sets the pusher marker's radius and current height (from kinematics).
    pub fn set_pusher_marker_geometry(&mut self, geometry: Option<MarkerGeometry>) {
        self.pusher_geometry = geometry;
    }

    /// The segmenter (for its blobs and runs of the last frame).
    pub fn segmenter(&self) -> &Segmenter {
        &self.seg
    }

    /// Validates the frame and finds the markers. No allocation.
    pub fn process(&mut self, header: &FrameHeader, pixels: &[u8]) -> Result<Observation, FrameError> {
        if PixelFormat::from_code(header.format) != Some(PixelFormat::Rgb8) {
            return Err(FrameError::Format { value: header.format });
        }
        if header.width != self.width {
            return Err(FrameError::Width { value: header.width, expected: self.width });
        }
        if header.height != self.height {
            return Err(FrameError::Height { value: header.height, expected: self.height });
        }
        let min_stride = self.width * 3;
        if header.stride < min_stride {
            return Err(FrameError::Stride { value: header.stride, min: min_stride });
        }
        let (w, h, s) = (self.width as usize, self.height as usize, header.stride as usize);
        let required = s * (h - 1) + w * 3;
        if pixels.len() < required {
            return Err(FrameError::Truncated { len: pixels.len(), required });
        }
        self.seg
            .segment(w, h, s, pixels)
            .map_err(|_| FrameError::Truncated { len: pixels.len(), required })?;
        let a = self.marker(self.label_a, self.object_geometry, self.cfg.occluder_check_object);
        let b = self.marker(self.label_b, self.object_geometry, self.cfg.occluder_check_object);
        let p = self.marker(self.label_pusher, self.pusher_geometry, self.cfg.occluder_check_pusher);
        let d = match self.demonstrator {
            Some((label, g)) => self.marker(label, Some(g), self.cfg.occluder_check_pusher),
            None => MarkerObservation::NOT_FOUND,
        };
        Ok(Observation { object_a: a, object_b: b, pusher: p, demonstrator: d, overflow: self.seg.overflowed() })
    }

    fn marker(&self, label: u8, geometry: Option<MarkerGeometry>, occluder_check: bool) -> MarkerObservation {
        let cfg = &self.cfg;
        let mut best: Option<(usize, &Blob)> = None;
        let mut second_area = 0u32;
        let mut candidates = 0u32;
        for (i, b) in self.seg.blobs().iter().enumerate() {
            if b.label != label || b.area < cfg.min_area_px {
                continue;
            }
            candidates += 1;
            match best {
                Some((_, cur)) if cur.area >= b.area => second_area = second_area.max(b.area),
                Some((_, cur)) => {
                    second_area = second_area.max(cur.area);
                    best = Some((i, b));
                }
                None => best = Some((i, b)),
            }
        }
        let Some((index, blob)) = best else {
            return MarkerObservation { candidates, ..MarkerObservation::NOT_FOUND };
        };
        let expected_area = match (geometry, &self.calibration) {
            (Some(g), Some(cal)) => cal
                .image_to_plane_jacobian(blob.centroid, g.height)
                .ok()
                .map(|j| j.determinant().abs())
                .filter(|d| *d > 0.0 && d.is_finite())
                .map_or(0.0, |d| core::f64::consts::PI * g.radius * g.radius / d),
            _ => 0.0,
        };
        // Confidence factors.
        let mut confidence = 1.0f64;
        let fill_short = (1.0 - blob.fill).max(0.0);
        confidence *= (1.0 - fill_short / (1.0 - cfg.min_fill).max(1e-9)).clamp(0.0, 1.0);
        let ratio = if expected_area > 0.0 { blob.area as f64 / expected_area } else { 1.0 };
        if expected_area > 0.0 {
            let dev = if ratio < 1.0 {
                (1.0 - ratio) / (1.0 - cfg.area_ratio[0])
            } else {
                (ratio - 1.0) / (cfg.area_ratio[1] - 1.0)
            };
            confidence *= (1.0 - dev * dev).clamp(0.0, 1.0);
        }
        let ambiguous = second_area as f64 >= cfg.ambiguity_ratio * blob.area as f64;
        if second_area > 0 {
            confidence *= (1.0 - second_area as f64 / blob.area as f64).clamp(0.0, 1.0);
        }
        // Touching an occluder (arm, stick) or another marker (the pusher
        // marker over an object marker, say) means part of the marker may be
        // hidden: its centroid is then biased.
        let near = |l: u8| self.seg.blob_near_label(index, l, cfg.occluder_min_area_px, cfg.occluder_margin_px);
        let occluded = (occluder_check && self.label_occluder.is_some_and(near))
            || self.marker_labels.iter().any(|&l| l != label && near(l));
        if occluded {
            confidence *= 0.5;
        }
        let status = if blob.touches_border {
            confidence = 0.0;
            MarkerStatus::AtImageBorder
        } else if ambiguous {
            MarkerStatus::Ambiguous
        } else if expected_area > 0.0 && ratio < cfg.area_ratio[0] {
            MarkerStatus::TooSmall
        } else if expected_area > 0.0 && ratio > cfg.area_ratio[1] {
            MarkerStatus::TooLarge
        } else if blob.fill < cfg.min_fill {
            MarkerStatus::BadShape
        } else if occluded {
            MarkerStatus::Occluded
        } else {
            MarkerStatus::Ok
        };
        MarkerObservation {
            status,
            centroid: blob.centroid,
            area: blob.area,
            expected_area,
            fill: blob.fill,
            confidence,
            candidates,
        }
    }
}
