//! The pokeable region of the object's centre.

use poke_planning::PokeSetup;

/// Margin beyond the circumradius by which the reach box is shrunk to give
/// the pokeable region of the object's centre, m.
pub const POKEABLE_MARGIN: f64 = 0.015;

/// The union of the tools' reach boxes (x, y), shrunk by the object's
/// circumradius + margin: where the object's centre must be to be poked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// Lower corner (x, y), m.
    pub min: [f64; 2],
    /// Upper corner (x, y), m.
    pub max: [f64; 2],
}

impl Region {
    /// The region of `setups` (one per tool; at least one).
    pub fn new(setups: &[PokeSetup]) -> Self {
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for s in setups {
            for k in 0..2 {
                min[k] = min[k].min(s.reach_min[k]);
                max[k] = max[k].max(s.reach_max[k]);
            }
        }
        let m = setups[0].circumradius + POKEABLE_MARGIN;
        Region { min: [min[0] + m, min[1] + m], max: [max[0] - m, max[1] - m] }
    }
    /// Whether the region holds `p`.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
    /// The region's centre, where a reset puts the object.
    pub fn home(&self) -> [f64; 2] {
        [(self.min[0] + self.max[0]) * 0.5, (self.min[1] + self.max[1]) * 0.5]
    }
    /// Whether the region is not empty.
    pub fn is_empty(&self) -> bool {
        !(self.min[0] < self.max[0] && self.min[1] < self.max[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use poke_planning::PokeGeometryConfig;

    #[test]
    fn pokeable_region_is_the_reach_box_shrunk_by_the_circumradius() {
        let v = [[-0.045, -0.045], [0.045, -0.045], [0.045, 0.045], [-0.045, 0.045]];
        let s = PokeSetup::new(&v, 0.04, 0.005, [-0.2, -0.2, 0.005], [0.2, 0.2, 0.15], 0.015, PokeGeometryConfig::default())
            .unwrap();
        let r = Region::new(&[s]);
        let m = 0.2 - (0.045f64 * 2f64.sqrt() + POKEABLE_MARGIN);
        assert!((r.max[0] - m).abs() < 1e-12 && (r.min[1] + m).abs() < 1e-12);
        assert!(r.contains([0.0, 0.0]) && !r.contains([m + 0.001, 0.0]));
        assert_eq!(r.home(), [0.0, 0.0]);
        assert!(!r.is_empty());
    }
}
