//! [`push_travel`]: how far a poke's push has gone after a given time, the
//! rule both the poke executor (which moves the tip) and its clients (which
//! read where a cut push ended) follow.

use crate::polyline_trajectory::PolylineTrajectory;
use nalgebra::Vector3;

/// How far a push of `push_length` at `speed` has gone `seconds` after its
/// push phase began, m (the executor's trajectory: accelerating, cruising,
/// stopping). A client reads where a cut push ended from the push phase's
/// duration in its [`poke_contract::PokeStatus`].
pub fn push_travel(push_length: f64, speed: f64, seconds: f64) -> f64 {
    match PolylineTrajectory::new(Vector3::zeros(), &[Vector3::new(push_length, 0.0, 0.0)], speed) {
        Ok(t) => t.sample(seconds).0.x,
        Err(_) => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_push_starts_at_rest_and_ends_at_its_length() {
        assert_eq!(push_travel(0.04, 0.05, 0.0), 0.0);
        let mid = push_travel(0.04, 0.05, 0.4);
        assert!(mid > 0.0 && mid < 0.04, "{mid}");
        assert!((push_travel(0.04, 0.05, 10.0) - 0.04).abs() < 1e-12);
        // An invalid push (no length) goes nowhere.
        assert_eq!(push_travel(0.0, 0.05, 1.0), 0.0);
    }
}
