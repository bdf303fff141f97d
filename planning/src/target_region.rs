//! Where a task's targets (its start and waypoints) may lie, checked before
//! the set starts: on the table, within the reach of the allowed tools, in
//! the camera's view.

/// An axis-aligned box of the table plane, named for messages.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetRegion {
    /// What the box is ("the table (object fully on it)", ...).
    pub name: String,
    /// Lower corner (x, y), m.
    pub min: [f64; 2],
    /// Upper corner (x, y), m.
    pub max: [f64; 2],
}

/// A task target outside where it may lie.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetError {
    /// Outside a box region.
    #[error(
        "task {target} = [{:.3}, {:.3}] m is outside {region}: x in [{:.3}, {:.3}], y in [{:.3}, {:.3}] m",
        value[0], value[1], min[0], max[0], min[1], max[1]
    )]
    Outside {
        /// The target ("start", "waypoints[2]").
        target: String,
        /// Its value (x, y), m.
        value: [f64; 2],
        /// The region's name.
        region: String,
        /// The region's lower corner, m.
        min: [f64; 2],
        /// The region's upper corner, m.
        max: [f64; 2],
    },
    /// Not in the camera's image.
    #[error("task {target} = [{:.3}, {:.3}] m is outside the camera's view: {why}", value[0], value[1])]
    OutOfView {
        /// The target.
        target: String,
        /// Its value (x, y), m.
        value: [f64; 2],
        /// Where it is seen instead.
        why: String,
    },
}

impl TargetRegion {
    /// A named box.
    pub fn new(name: impl Into<String>, min: [f64; 2], max: [f64; 2]) -> Self {
        TargetRegion { name: name.into(), min, max }
    }

    /// The box grown by `by` on every side (shrunk if negative).
    pub fn grown(mut self, by: f64) -> Self {
        for k in 0..2 {
            self.min[k] -= by;
            self.max[k] += by;
        }
        self
    }

    /// Ok if the box holds `value` (finite), else the error naming `target`.
    pub fn check(&self, target: &str, value: [f64; 2]) -> Result<(), TargetError> {
        if (0..2).all(|k| value[k] >= self.min[k] && value[k] <= self.max[k]) {
            return Ok(());
        }
        Err(TargetError::Outside { target: target.into(), value, region: self.name.clone(), min: self.min, max: self.max })
    }
}

/// The distance from the footprint's origin (the object's centre) to its
/// nearest edge, m: how far beyond the pusher's reach the centre of an
/// object may be with its near side still within reach.
pub fn inradius(vertices: &[[f64; 2]]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = dx.hypot(dy);
            if len > 0.0 { (dx * a[1] - dy * a[0]).abs() / len } else { a[0].hypot(a[1]) }
        })
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_target_outside_the_box_is_named_with_its_value_and_the_box() {
        let table = TargetRegion::new("the table (object fully on it)", [-0.236, -0.336], [0.236, 0.336]);
        assert_eq!(table.check("start", [0.02, 0.0]), Ok(()));
        let e = table.check("waypoints[1]", [0.45, 0.0]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "task waypoints[1] = [0.450, 0.000] m is outside the table (object fully on it): x in [-0.236, 0.236], y in [-0.336, 0.336] m"
        );
        assert!(table.check("w", [f64::NAN, 0.0]).is_err(), "NaN is nowhere");
        let grown = TargetRegion::new("r", [0.0, 0.0], [1.0, 1.0]).grown(0.5);
        assert_eq!((grown.min, grown.max), ([-0.5, -0.5], [1.5, 1.5]));
    }

    #[test]
    fn the_inradius_of_a_square_is_its_half_width() {
        let v = [[-0.045, -0.045], [0.045, -0.045], [0.045, 0.045], [-0.045, 0.045]];
        assert!((inradius(&v) - 0.045).abs() < 1e-12);
        let off = [[0.0, -0.01], [0.1, -0.01], [0.1, 0.1], [0.0, 0.1]];
        assert!((inradius(&off) - 0.0).abs() < 1e-12);
    }
}
