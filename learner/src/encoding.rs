//! How a poke `(phi, alpha)` is presented to the networks.

use crate::angles::{wrap_2pi, wrap_pi};
use crate::footprint::boundary_point;
use core::fmt;

/// The network input encoding of a poke.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// Two inputs: `phi` wrapped into `[0, 2π)` and `alpha` wrapped into
    /// `(-π, π]`, as in the paper. `phi = 0` and `phi = 2π` are far apart for
    /// the network although they are the same contact point.
    Raw,
    /// Four inputs: `sin phi, cos phi, sin alpha, cos alpha`: periodic in both
    /// angles, so `0` and `2π` coincide.
    Periodic,
    /// Four inputs: the contact point `(x, y)` on the object's footprint and
    /// the unit pushing direction `(dx, dy)`, both in the object frame: where
    /// and which way the pusher moves (the poke's geometry, no physics). Needs
    /// the footprint ([`Encoding::encode_on`]); without one (or when the ray
    /// at `phi` misses it) the footprint is taken as the unit circle.
    Contact,
}

/// An encoded input vector (at most 4 values, no heap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncodedInput {
    values: [f64; 4],
    len: usize,
}

impl EncodedInput {
    /// The encoded values.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

impl Encoding {
    /// Number of network inputs of this encoding.
    pub fn n_inputs(self) -> usize {
        match self {
            Encoding::Raw => 2,
            Encoding::Periodic | Encoding::Contact => 4,
        }
    }

    /// Encodes a poke; angles outside the conventional ranges are wrapped.
    /// [`Encoding::Contact`] takes the footprint as the unit circle here.
    pub fn encode(self, phi: f64, alpha: f64) -> EncodedInput {
        self.encode_on(&[], phi, alpha)
    }

    /// Encodes a poke of an object of footprint `vertices` (object frame;
    /// used by [`Encoding::Contact`] only). No heap allocation.
    pub fn encode_on(self, vertices: &[[f64; 2]], phi: f64, alpha: f64) -> EncodedInput {
        match self {
            Encoding::Contact => {
                let (point, normal) = match boundary_point(vertices, phi) {
                    Some(b) => (b.point, b.inward_normal),
                    None => ([phi.cos(), phi.sin()], [-phi.cos(), -phi.sin()]),
                };
                let (sa, ca) = alpha.sin_cos();
                let d = [ca * normal[0] - sa * normal[1], sa * normal[0] + ca * normal[1]];
                EncodedInput { values: [point[0], point[1], d[0], d[1]], len: 4 }
            }
            Encoding::Raw => EncodedInput { values: [wrap_2pi(phi), wrap_pi(alpha), 0.0, 0.0], len: 2 },
            Encoding::Periodic => {
                let (sp, cp) = phi.sin_cos();
                let (sa, ca) = alpha.sin_cos();
                EncodedInput { values: [sp, cp, sa, ca], len: 4 }
            }
        }
    }

    /// The file spelling: `raw`, `periodic` or `contact`.
    pub fn as_str(self) -> &'static str {
        match self {
            Encoding::Raw => "raw",
            Encoding::Periodic => "periodic",
            Encoding::Contact => "contact",
        }
    }

    /// Parses the file spelling.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "raw" => Some(Encoding::Raw),
            "periodic" => Some(Encoding::Periodic),
            "contact" => Some(Encoding::Contact),
            _ => None,
        }
    }
}

impl fmt::Display for Encoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::TAU;

    #[test]
    fn periodic_encoding_makes_zero_and_two_pi_coincide() {
        let a = Encoding::Periodic.encode(0.0, 0.3);
        let b = Encoding::Periodic.encode(TAU, 0.3);
        for (x, y) in a.as_slice().iter().zip(b.as_slice()) {
            assert!((x - y).abs() < 1e-12);
        }
        let r = Encoding::Raw.encode(TAU + 0.5, -4.0);
        assert!((r.as_slice()[0] - 0.5).abs() < 1e-12);
        assert!((r.as_slice()[1] - (TAU - 4.0)).abs() < 1e-12);
        assert_eq!(Encoding::parse("periodic"), Some(Encoding::Periodic));
        assert_eq!(Encoding::parse("sin"), None);
    }
}
