//! One poke of the data set: what was done and how the object responded.

use core::f64::consts::{PI, TAU};

/// Bits of [`PokeRecord::flags`].
pub mod quality {
    /// The poke is usable for learning: the pose was tracked through the push
    /// and the response is finite. Pokes that point away from the object and
    /// leave it still are VALID with a zero response.
    pub const VALID: u32 = 1 << 0;
    /// An object marker was lost during the push.
    pub const MARKER_LOST: u32 = 1 << 1;
    /// The pusher never reached the planned contact point (the object was not
    /// where expected, or the push was cut short before contact).
    pub const NO_CONTACT: u32 = 1 << 2;
    /// The contact point or the push path was outside the tool's reach.
    pub const OUT_OF_REACH: u32 = 1 << 3;
    /// The controller aborted the push (fault, timeout).
    pub const ABORTED: u32 = 1 << 4;
    /// Every bit this build knows.
    pub const ALL: u32 = VALID | MARKER_LOST | NO_CONTACT | OUT_OF_REACH | ABORTED;
}

/// Where `phi` and `alpha` of a record come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// The values the planner commanded.
    Commanded,
    /// The values measured from the tracked pusher and object (what really happened).
    Observed,
}

impl Source {
    /// The data-set spelling: `commanded` or `observed`.
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Commanded => "commanded",
            Source::Observed => "observed",
        }
    }

    /// Parses the data-set spelling.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "commanded" => Some(Source::Commanded),
            "observed" => Some(Source::Observed),
            _ => None,
        }
    }
}

/// One poke and the object's response (see the crate docs for the conventions).
#[derive(Debug, Clone, PartialEq)]
pub struct PokeRecord {
    /// Name of the object (its description's name); no `,`, `"` or line breaks.
    pub object: String,
    /// Point of contact, rad, `[0, 2π)`.
    pub phi: f64,
    /// Angle of contact from the inward normal, rad, `(-π, π]`.
    pub alpha: f64,
    /// Pusher speed, m/s, `> 0`.
    pub speed: f64,
    /// Pusher travel after contact, m, `> 0`.
    pub push_length: f64,
    /// Object-centre velocity along the object x axis (frame at push start) / speed.
    pub vx: f64,
    /// Object-centre velocity along the object y axis (frame at push start) / speed.
    pub vy: f64,
    /// Object angular velocity / speed, rad/m.
    pub omega: f64,
    /// Bit set of [`quality`] flags.
    pub flags: u32,
    /// Robot time of the start of the push, ns.
    pub t_start_ns: u64,
    /// Robot time of the end of the push, ns (`>= t_start_ns`).
    pub t_end_ns: u64,
    /// Whether `phi`/`alpha` are commanded or observed values.
    pub source: Source,
}

/// Why a [`PokeRecord`] is not acceptable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {allowed}")]
pub struct RecordError {
    /// The field name (as in the CSV header).
    pub field: &'static str,
    /// The offending value, printed.
    pub value: String,
    /// What is allowed.
    pub allowed: &'static str,
}


impl PokeRecord {
    /// The poke's identity: a 64-bit hash of the object's name, the robot
    /// times of the push and the commanded `phi`, `alpha`. It does not depend
    /// on the row's position in a data set, so a split by it (cross-validation
    /// folds) is stable when rows are added or dropped.
    pub fn id(&self) -> u64 {
        let mut h: u64 = 0xCBF2_9CE4_8422_2325; // FNV-1a over the name
        for b in self.object.bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3);
        }
        let path = [self.t_start_ns, self.t_end_ns, self.phi.to_bits(), self.alpha.to_bits()];
        poke_numeric::SplitMix64::derived(h, &path).next_u64()
    }

    /// True if the VALID flag is set and the response is finite.
    pub fn is_valid(&self) -> bool {
        self.flags & quality::VALID != 0
            && self.vx.is_finite()
            && self.vy.is_finite()
            && self.omega.is_finite()
    }

    /// The response `[vx, vy, omega]`.
    pub fn response(&self) -> [f64; 3] {
        [self.vx, self.vy, self.omega]
    }

    /// Checks every field against its documented range. The response may be
    /// NaN only when the VALID flag is not set.
    pub fn validate(&self) -> Result<(), RecordError> {
        let err = |field, value: String, allowed| Err(RecordError { field, value, allowed });
        if self.object.is_empty()
            || self.object.len() > 64
            || self.object.chars().any(|c| c == ',' || c == '"' || c.is_control())
        {
            return err(
                "object",
                format!("{:?}", self.object),
                "must be 1..=64 characters without ',', '\"' or control characters",
            );
        }
        if !(self.phi.is_finite() && (0.0..TAU).contains(&self.phi)) {
            return err("phi", format!("{} rad", self.phi), "must be in [0, 2pi) rad");
        }
        if !(self.alpha.is_finite() && self.alpha > -PI && self.alpha <= PI) {
            return err("alpha", format!("{} rad", self.alpha), "must be in (-pi, pi] rad");
        }
        if !(self.speed.is_finite() && self.speed > 0.0) {
            return err("speed", format!("{} m/s", self.speed), "must be finite and > 0");
        }
        if !(self.push_length.is_finite() && self.push_length > 0.0) {
            return err("push_length", format!("{} m", self.push_length), "must be finite and > 0");
        }
        for (field, v) in [("vx", self.vx), ("vy", self.vy), ("omega", self.omega)] {
            if v.is_infinite() || (v.is_nan() && self.flags & quality::VALID != 0) {
                return err(
                    field,
                    format!("{v}"),
                    "must be finite (NaN only allowed without the VALID flag)",
                );
            }
        }
        if self.flags & !quality::ALL != 0 {
            return err("flags", format!("{:#x}", self.flags), "unknown bits (known: 0x1f)");
        }
        if self.t_end_ns < self.t_start_ns {
            return err("t_end_ns", format!("{}", self.t_end_ns), "must be >= t_start_ns");
        }
        Ok(())
    }
}
