//! Angle helpers for the poke conventions (`phi` in `[0, 2π)`, `alpha` in `(-π, π]`).

use core::f64::consts::{PI, TAU};

/// Wraps an angle into `[0, 2π)`. Non-finite input is returned unchanged.
pub fn wrap_2pi(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let r = a.rem_euclid(TAU);
    // rem_euclid can return exactly TAU for tiny negative inputs.
    if r >= TAU {
        0.0
    } else {
        r
    }
}

/// Wraps an angle into `(-π, π]`. Non-finite input is returned unchanged.
pub fn wrap_pi(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let r = wrap_2pi(a);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// Smallest absolute difference between two angles, in `[0, π]`.
pub fn angle_distance(a: f64, b: f64) -> f64 {
    wrap_pi(a - b).abs()
}

/// Wraps an angle into `(-π, π]` with one `%` and one correction: the form
/// the measurements, the pose estimator and the poke geometry use (its last
/// bit can differ from [`wrap_pi`]'s, and recorded data sets depend on it).
pub fn wrap_angle(a: f64) -> f64 {
    let mut x = a % TAU;
    if x > PI {
        x -= TAU;
    } else if x <= -PI {
        x += TAU;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_into_the_documented_ranges() {
        assert_eq!(wrap_2pi(-1e-300), 0.0);
        assert!((wrap_2pi(-0.5) - (TAU - 0.5)).abs() < 1e-15);
        assert!((wrap_2pi(7.0) - (7.0 - TAU)).abs() < 1e-15);
        assert_eq!(wrap_pi(PI), PI);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-15);
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert!((angle_distance(0.1, TAU - 0.1) - 0.2).abs() < 1e-12);
    }
}
