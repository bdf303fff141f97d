//! Lens distortion model of the calibration, in pixel space.
//!
//! An ideal (undistorted) pixel `p'` becomes the observed pixel
//! `p = c + s·d(q)` with `q = (p' − c)/s`, `r² = |q|²` and the Brown–Conrady
//! polynomial `d(q) = q(1 + k1 r² + k2 r⁴) + [2 p1 qx qy + p2 (r² + 2qx²),
//! p1 (r² + 2qy²) + 2 p2 qx qy]`. `c` is the distortion centre, `s` a fixed
//! scale (half the larger image side), so the coefficients are O(0.1) for a
//! typical lens. All-zero coefficients are the identity.

/// Radial + tangential lens distortion in pixel space (see module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensDistortion {
    /// Distortion centre, pixels.
    pub centre: [f64; 2],
    /// Normalization scale, pixels (> 0).
    pub scale: f64,
    /// Radial coefficient of r².
    pub k1: f64,
    /// Radial coefficient of r⁴.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
}

impl LensDistortion {
    /// No distortion for an image of `width` × `height`: centre in the middle,
    /// scale = half the larger side.
    pub fn identity(width: u32, height: u32) -> LensDistortion {
        LensDistortion {
            centre: [(width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0],
            scale: width.max(height) as f64 / 2.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        }
    }

    /// True if all coefficients are zero.
    pub fn is_identity(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0 && self.p1 == 0.0 && self.p2 == 0.0
    }

    fn d(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Ideal pixel → observed pixel.
    pub fn distort(&self, p: [f64; 2]) -> [f64; 2] {
        let (x, y) = ((p[0] - self.centre[0]) / self.scale, (p[1] - self.centre[1]) / self.scale);
        let (xd, yd) = self.d(x, y);
        [self.centre[0] + self.scale * xd, self.centre[1] + self.scale * yd]
    }

    /// Observed pixel → ideal pixel (Newton, at most 20 iterations, no
    /// allocation); `None` if it does not converge to 1e-9 px, which happens
    /// only far outside the region the model was fitted on.
    pub fn undistort(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        if self.is_identity() {
            return Some(p);
        }
        let (xd, yd) = ((p[0] - self.centre[0]) / self.scale, (p[1] - self.centre[1]) / self.scale);
        let (mut x, mut y) = (xd, yd);
        let tol = 1e-9 / self.scale;
        for _ in 0..20 {
            let (fx, fy) = self.d(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < tol && ey.abs() < tol {
                return Some([self.centre[0] + self.scale * x, self.centre[1] + self.scale * y]);
            }
            let r2 = x * x + y * y;
            let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
            let dr = 2.0 * self.k1 + 4.0 * self.k2 * r2;
            let j11 = radial + dr * x * x + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
            let j12 = dr * x * y + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
            let j21 = dr * x * y + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
            let j22 = radial + dr * y * y + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
            let det = j11 * j22 - j12 * j21;
            if det.abs() <= 1e-9 || det.is_nan() {
                return None;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        None
    }

    /// Checks the values are finite and the scale positive.
    pub fn is_valid(&self) -> bool {
        self.scale.is_finite()
            && self.scale > 0.0
            && [self.centre[0], self.centre[1], self.k1, self.k2, self.p1, self.p2].iter().all(|v| v.is_finite())
    }
}
