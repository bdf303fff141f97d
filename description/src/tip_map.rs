//! Where another tool's tip is while one tool works.
//!
//! Tools mounted on the same hand move together: while one tool's tip
//! (the *active* one) is at a point of its reach box, each other tool's tip
//! is somewhere else, fixed by the arm's configuration there. On the Hoap-3
//! the two sticks hang at the same height, so the idle stick can sweep the
//! object while the active one is routed around it. A [`TipMap`] tabulates
//! that companion tip over the active tool's reach box (computed from the
//! robot's kinematics by `poke_kinematics::companion_tip_map`), so planar route
//! planning can keep every tip clear of the object.

use core::fmt;

/// The other tool's tip offset (companion − active tip, `world` x, y, z, m)
/// on a regular grid over the active tool's reach box (x, y), at the
/// pushing height with the pusher axis vertical.
#[derive(Debug, Clone, PartialEq)]
pub struct TipMap {
    /// Index of the other tool in the robot description.
    pub tool: usize,
    /// Grid's lower corner (x, y), m.
    pub min: [f64; 2],
    /// Grid's upper corner (x, y), m.
    pub max: [f64; 2],
    /// Grid points along x and y (each >= 2).
    pub n: [usize; 2],
    /// Offsets, x index fastest: `offsets[iy * n[0] + ix]`.
    pub offsets: Vec<[f64; 3]>,
}

/// An inconsistent [`TipMap`].
#[derive(Debug, Clone, PartialEq)]
pub struct TipMapError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

impl fmt::Display for TipMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "tip map {} = {}: must be {}", self.field, self.value, self.allowed)
    }
}

impl std::error::Error for TipMapError {}

impl TipMap {
    /// Checks the grid's shape and values.
    pub fn new(tool: usize, min: [f64; 2], max: [f64; 2], n: [usize; 2], offsets: Vec<[f64; 3]>) -> Result<TipMap, TipMapError> {
        let err = |field, value: String, allowed: String| Err(TipMapError { field, value, allowed });
        for k in 0..2 {
            if !(min[k].is_finite() && max[k].is_finite() && min[k] < max[k]) {
                return err("max", format!("{max:?}"), format!("finite and > min {min:?} on both axes"));
            }
            if n[k] < 2 {
                return err("n", format!("{n:?}"), ">= 2 points on both axes".to_string());
            }
        }
        if offsets.len() != n[0] * n[1] {
            return err("offsets.len()", offsets.len().to_string(), format!("n[0] * n[1] = {}", n[0] * n[1]));
        }
        if let Some(i) = offsets.iter().position(|o| !o.iter().all(|v| v.is_finite())) {
            return err("offsets", format!("[{i}] = {:?}", offsets[i]), "finite".to_string());
        }
        Ok(TipMap { tool, min, max, n, offsets })
    }

    /// The offset (companion − active tip, m) with the active tip at `xy`:
    /// bilinear between the grid points, clamped to the grid at its edges.
    pub fn offset(&self, xy: [f64; 2]) -> [f64; 3] {
        let mut idx = [0usize; 2];
        let mut frac = [0.0f64; 2];
        for k in 0..2 {
            let cells = (self.n[k] - 1) as f64;
            let u = ((xy[k] - self.min[k]) / (self.max[k] - self.min[k]) * cells).clamp(0.0, cells);
            let i = (u.floor() as usize).min(self.n[k] - 2);
            idx[k] = i;
            frac[k] = u - i as f64;
        }
        let at = |ix: usize, iy: usize| self.offsets[iy * self.n[0] + ix];
        let (a, b, c, d) = (at(idx[0], idx[1]), at(idx[0] + 1, idx[1]), at(idx[0], idx[1] + 1), at(idx[0] + 1, idx[1] + 1));
        let mut out = [0.0; 3];
        for k in 0..3 {
            let lo = a[k] + (b[k] - a[k]) * frac[0];
            let hi = c[k] + (d[k] - c[k]) * frac[0];
            out[k] = lo + (hi - lo) * frac[1];
        }
        out
    }

    /// The companion tip (x, y) with the active tip at `xy`.
    pub fn companion_xy(&self, xy: [f64; 2]) -> [f64; 2] {
        let o = self.offset(xy);
        [xy[0] + o[0], xy[1] + o[1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_lookup_matches_a_linear_field_and_clamps_outside() {
        // offset = (0.1 + x, -0.05 + 2 y, 0.001): bilinear interpolation is exact.
        let (min, max, n) = ([-0.2, -0.1], [0.0, 0.1], [5, 3]);
        let mut offsets = Vec::new();
        for iy in 0..n[1] {
            for ix in 0..n[0] {
                let x = min[0] + (max[0] - min[0]) * ix as f64 / (n[0] - 1) as f64;
                let y = min[1] + (max[1] - min[1]) * iy as f64 / (n[1] - 1) as f64;
                offsets.push([0.1 + x, -0.05 + 2.0 * y, 0.001]);
            }
        }
        let m = TipMap::new(1, min, max, n, offsets).unwrap();
        let o = m.offset([-0.13, 0.037]);
        assert!((o[0] - (0.1 - 0.13)).abs() < 1e-12 && (o[1] - (-0.05 + 0.074)).abs() < 1e-12, "{o:?}");
        let c = m.companion_xy([-0.13, 0.037]);
        assert!((c[0] - (-0.13 + 0.1 - 0.13)).abs() < 1e-12, "{c:?}");
        // Outside the grid: the edge value.
        assert_eq!(m.offset([0.5, 0.5]), m.offset([0.0, 0.1]));
    }

    #[test]
    fn inconsistent_maps_are_refused_naming_the_field() {
        let e = TipMap::new(1, [0.0, 0.0], [1.0, 1.0], [2, 2], vec![[0.0; 3]; 3]).unwrap_err();
        assert_eq!(e.to_string(), "tip map offsets.len() = 3: must be n[0] * n[1] = 4");
        let e = TipMap::new(1, [0.0, 0.0], [1.0, 1.0], [1, 2], vec![[0.0; 3]; 2]).unwrap_err();
        assert_eq!(e.field, "n");
        let e = TipMap::new(1, [0.0, 0.0], [1.0, 1.0], [2, 2], vec![[0.0, f64::NAN, 0.0]; 4]).unwrap_err();
        assert_eq!(e.field, "offsets");
    }
}
