//! A pusher-tip trajectory along a polyline: straight segments between
//! vertices, each with a trapezoidal speed profile that starts and ends at
//! rest (short acceleration and deceleration phases, then constant speed),
//! so neither the speed nor the direction of motion ever jumps.
//! Fixed capacity, no heap.

use nalgebra::Vector3;
use poke_contract::MAX_WAYPOINTS;

/// Capacity in points, including the start point.
pub const MAX_POLYLINE_POINTS: usize = MAX_WAYPOINTS + 1;

/// Duration of the acceleration (and of the deceleration) phase of a segment
/// long enough to reach the cruise speed, s.
pub const ACCELERATION_TIME: f64 = 0.1;

/// A trajectory could not be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// `points.len()` is 0 or above [`MAX_WAYPOINTS`].
    #[error("points.len() = {count}: must be in 1..={MAX_WAYPOINTS}")]
    PointCount {
        /// The number of points given.
        count: usize,
    },
    /// The start point has a NaN or infinite coordinate.
    #[error("start: must have finite coordinates")]
    StartNotFinite,
    /// A point has a NaN or infinite coordinate.
    #[error("points[{index}][{coordinate}] = {value}: must be finite")]
    PointNotFinite {
        /// Index in `points`.
        index: usize,
        /// Coordinate 0 (x), 1 (y) or 2 (z).
        coordinate: usize,
        /// The value.
        value: f64,
    },
    /// The speed is not a finite number > 0.
    #[error("speed = {value} m/s: must be a finite number > 0")]
    Speed {
        /// The value.
        value: f64,
    },
}


/// Speed profile of one segment.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Segment {
    length: f64,
    /// Peak speed (the cruise speed, or less for a short segment).
    peak: f64,
    /// Duration of each ramp.
    ramp: f64,
    /// Total duration.
    duration: f64,
    /// Start time of the segment.
    t0: f64,
}

impl Segment {
    fn new(length: f64, speed: f64, t0: f64) -> Self {
        let accel = speed / ACCELERATION_TIME;
        if length <= 0.0 {
            return Segment {
                length: 0.0,
                peak: 0.0,
                ramp: 0.0,
                duration: 0.0,
                t0,
            };
        }
        if length >= speed * ACCELERATION_TIME {
            // Trapezoid: the two ramps cover speed·T_acc together.
            Segment {
                length,
                peak: speed,
                ramp: ACCELERATION_TIME,
                duration: length / speed + ACCELERATION_TIME,
                t0,
            }
        } else {
            // Triangle.
            let peak = (accel * length).sqrt();
            let ramp = peak / accel;
            Segment {
                length,
                peak,
                ramp,
                duration: 2.0 * ramp,
                t0,
            }
        }
    }

    /// Distance travelled and speed at time `t` into the segment.
    fn at(&self, t: f64) -> (f64, f64) {
        if self.duration <= 0.0 {
            return (self.length, 0.0);
        }
        let t = t.clamp(0.0, self.duration);
        let a = if self.ramp > 0.0 { self.peak / self.ramp } else { 0.0 };
        let ramp_dist = 0.5 * self.peak * self.ramp;
        if t < self.ramp {
            (0.5 * a * t * t, a * t)
        } else if t <= self.duration - self.ramp {
            (ramp_dist + self.peak * (t - self.ramp), self.peak)
        } else {
            let r = self.duration - t;
            (self.length - 0.5 * a * r * r, a * r)
        }
    }
}

/// A polyline trajectory from a start point through up to [`MAX_WAYPOINTS`] points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolylineTrajectory {
    points: [Vector3<f64>; MAX_POLYLINE_POINTS],
    segments: [Segment; MAX_WAYPOINTS],
    count: usize,
    speed: f64,
    duration: f64,
}

impl PolylineTrajectory {
    /// A trajectory from `start` through `points` at cruise `speed` (m/s),
    /// stopping briefly at every vertex.
    pub fn new(start: Vector3<f64>, points: &[Vector3<f64>], speed: f64) -> Result<Self, TrajectoryError> {
        if points.is_empty() || points.len() > MAX_WAYPOINTS {
            return Err(TrajectoryError::PointCount { count: points.len() });
        }
        if !start.iter().all(|x| x.is_finite()) {
            return Err(TrajectoryError::StartNotFinite);
        }
        for (index, p) in points.iter().enumerate() {
            for coordinate in 0..3 {
                if !p[coordinate].is_finite() {
                    return Err(TrajectoryError::PointNotFinite {
                        index,
                        coordinate,
                        value: p[coordinate],
                    });
                }
            }
        }
        if !(speed.is_finite() && speed > 0.0) {
            return Err(TrajectoryError::Speed { value: speed });
        }
        let mut all = [start; MAX_POLYLINE_POINTS];
        all[1..=points.len()].copy_from_slice(points);
        let mut segments = [Segment::default(); MAX_WAYPOINTS];
        let mut t = 0.0;
        for i in 0..points.len() {
            segments[i] = Segment::new((all[i + 1] - all[i]).norm(), speed, t);
            t += segments[i].duration;
        }
        Ok(PolylineTrajectory {
            points: all,
            segments,
            count: points.len() + 1,
            speed,
            duration: t,
        })
    }

    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Cruise speed, m/s.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// All points, the start first.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points[..self.count]
    }

    /// The last point.
    pub fn end(&self) -> Vector3<f64> {
        self.points[self.count - 1]
    }

    /// Position and velocity at time `t` (s since the start) and whether the
    /// trajectory is finished (`t ≥ duration`). Before the start (and for a
    /// NaN `t`, taken as 0) it is at the start point, at rest.
    pub fn sample(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, bool) {
        if t.is_nan() || t <= 0.0 {
            return (self.points[0], Vector3::zeros(), self.duration <= 0.0);
        }
        if t >= self.duration {
            return (self.end(), Vector3::zeros(), true);
        }
        for i in 0..(self.count - 1) {
            let seg = &self.segments[i];
            if t < seg.t0 + seg.duration {
                let (s, v) = seg.at(t - seg.t0);
                let (a, b) = (self.points[i], self.points[i + 1]);
                let dir = if seg.length > 0.0 {
                    (b - a) / seg.length
                } else {
                    Vector3::zeros()
                };
                return (a + dir * s, dir * v, false);
            }
        }
        (self.end(), Vector3::zeros(), true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_profile_and_duration() {
        let start = Vector3::new(0.0, 0.0, 0.015);
        let end = Vector3::new(0.1, 0.0, 0.015);
        let tr = PolylineTrajectory::new(start, &[end], 0.05).unwrap();
        // 0.1 m at 0.05 m/s plus one ramp time.
        assert!((tr.duration() - (2.0 + ACCELERATION_TIME)).abs() < 1e-12);
        let (p, v, done) = tr.sample(1.0);
        assert!(!done);
        assert!((v - Vector3::new(0.05, 0.0, 0.0)).norm() < 1e-12);
        // At 1 s: ramp covered 0.5·0.05·0.1 = 2.5 mm, then 0.9 s at 5 cm/s.
        assert!((p.x - (0.0025 + 0.045)).abs() < 1e-12, "{p}");
        let (p, v, done) = tr.sample(10.0);
        assert!(done && v.norm() == 0.0 && (p - end).norm() == 0.0);
        let (p, v, done) = tr.sample(-1.0);
        assert!(!done && v.norm() == 0.0 && p == start);
    }

    #[test]
    fn velocity_is_continuous_and_integrates_to_the_position() {
        let start = Vector3::new(0.0, 0.0, 0.0);
        let pts = [
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(0.05, 0.002, 0.0),
            Vector3::new(0.0, 0.05, 0.03),
        ];
        let tr = PolylineTrajectory::new(start, &pts, 0.05).unwrap();
        let dt = 1e-4;
        let mut prev_v = Vector3::zeros();
        let mut integrated = start;
        let mut t = 0.0;
        let max_dv = 0.05 / ACCELERATION_TIME * dt * 1.0001;
        while t < tr.duration() + 0.01 {
            let (_, v, _) = tr.sample(t + 0.5 * dt);
            integrated += v * dt;
            assert!(
                (v - prev_v).norm() <= max_dv + 1e-12,
                "velocity jump at t={t}: {}",
                (v - prev_v).norm()
            );
            prev_v = v;
            t += dt;
        }
        assert!((integrated - pts[2]).norm() < 1e-5, "{integrated}");
        // Passes through every vertex.
        let mut t_vertex = 0.0;
        for (i, p) in pts.iter().enumerate() {
            t_vertex += tr.segments[i].duration;
            assert!((tr.sample(t_vertex - 1e-12).0 - p).norm() < 1e-9);
        }
    }

    #[test]
    fn bad_input_names_field_value_and_range() {
        let s = Vector3::zeros();
        let e = PolylineTrajectory::new(s, &[Vector3::zeros(); 33], 0.05).unwrap_err();
        assert_eq!(e.to_string(), "points.len() = 33: must be in 1..=32");
        let e = PolylineTrajectory::new(s, &[], 0.05).unwrap_err();
        assert_eq!(e, TrajectoryError::PointCount { count: 0 });
        let e = PolylineTrajectory::new(s, &[Vector3::new(0.0, f64::NAN, 0.0)], 0.05).unwrap_err();
        assert_eq!(e.to_string(), "points[0][1] = NaN: must be finite");
        let e = PolylineTrajectory::new(s, &[Vector3::x()], -0.1).unwrap_err();
        assert_eq!(e.to_string(), "speed = -0.1 m/s: must be a finite number > 0");
        let e = PolylineTrajectory::new(Vector3::new(f64::INFINITY, 0.0, 0.0), &[Vector3::x()], 0.1).unwrap_err();
        assert_eq!(e, TrajectoryError::StartNotFinite);
        assert!(PolylineTrajectory::new(s, &[Vector3::x(); 32], 0.1).is_ok());
    }

    #[test]
    fn zero_length_trajectory_is_done_at_once() {
        let s = Vector3::new(0.1, 0.2, 0.3);
        let tr = PolylineTrajectory::new(s, &[s], 0.1).unwrap();
        assert_eq!(tr.duration(), 0.0);
        assert_eq!(tr.sample(0.0), (s, Vector3::zeros(), true));
        assert!(tr.sample(f64::NAN).2);
    }
}
