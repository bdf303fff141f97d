//! The metrics of a task run, computed from the simulator's ground truth.
//!
//! **Evaluation only.** The controller and the planner see the object through
//! perception; this module is fed the simulator's true object pose and exists
//! to score the run (README, "Task metrics"):
//!
//! - per waypoint: the distance of the object's true centre from the waypoint
//!   at the moment the controller declared it reached;
//! - path error: the distance of the true centre from the segment between the
//!   previous waypoint (the start position for the first) and the waypoint
//!   being approached, sampled at camera rate; mean and max over the run;
//! - the true heading along the way (the paper's Fig. 10).

pub use poke_numeric::point_segment_distance;

/// One ground-truth sample of the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Simulated time, s.
    pub t_s: f64,
    /// True object pose `[x, y, heading]`, m, m, rad.
    pub pose: [f64; 3],
    /// Index of the waypoint being approached.
    pub target: usize,
    /// Distance from the current path segment, m.
    pub path_error: f64,
    /// Height of the object's centre above the table, m (diagnostics).
    pub z: f64,
    /// True while the pusher touches the object (diagnostics).
    pub in_contact: bool,
    /// True pusher tip position, m (diagnostics).
    pub pusher: [f64; 3],
}

/// Accumulates the metrics of one task run.
#[derive(Debug, Clone)]
pub struct TaskMetrics {
    polyline: Vec<[f64; 2]>,
    /// Every sample, in order.
    pub samples: Vec<TruthSample>,
    /// Per waypoint reached: the true distance from it when declared reached, m.
    pub waypoint_errors: Vec<f64>,
}

impl TaskMetrics {
    /// Metrics for the path `polyline[0] -> polyline[1] -> ...` (the start
    /// position, then the waypoints).
    pub fn new(polyline: Vec<[f64; 2]>) -> Self {
        TaskMetrics { polyline, samples: Vec::new(), waypoint_errors: Vec::new() }
    }

    /// Records a true pose at time `t_s` while waypoint `target` (0-based
    /// index into the waypoints) is being approached, with the object's
    /// height and the contact flag (diagnostics).
    pub fn sample_with(&mut self, t_s: f64, pose: [f64; 3], target: usize, z: f64, in_contact: bool, pusher: [f64; 3]) {
        let k = target.min(self.polyline.len().saturating_sub(2));
        let path_error = match (self.polyline.get(k), self.polyline.get(k + 1)) {
            (Some(a), Some(b)) => point_segment_distance([pose[0], pose[1]], *a, *b),
            (Some(a), None) => (pose[0] - a[0]).hypot(pose[1] - a[1]),
            _ => f64::NAN,
        };
        self.samples.push(TruthSample { t_s, pose, target, path_error, z, in_contact, pusher });
    }

    /// The controller declared waypoint `target` reached with the object truly at `pose`.
    pub fn reached(&mut self, target: usize, pose: [f64; 3]) {
        if let Some(w) = self.polyline.get(target + 1) {
            self.waypoint_errors.push((pose[0] - w[0]).hypot(pose[1] - w[1]));
        }
    }

    /// Mean path error over the samples, m (NaN without samples).
    pub fn mean_path_error(&self) -> f64 {
        if self.samples.is_empty() {
            return f64::NAN;
        }
        self.samples.iter().map(|s| s.path_error).sum::<f64>() / self.samples.len() as f64
    }

    /// Largest path error, m (NaN without samples).
    pub fn max_path_error(&self) -> f64 {
        self.samples.iter().map(|s| s.path_error).fold(f64::NAN, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_error_is_the_distance_from_the_current_segment() {
        let mut m = TaskMetrics::new(vec![[0.0, 0.0], [0.1, 0.0], [0.1, 0.1]]);
        m.sample_with(0.0, [0.05, 0.01, 0.0], 0, 0.02, false, [0.0; 3]); // 1 cm beside segment 0
        m.sample_with(0.1, [0.12, 0.05, 0.0], 1, 0.02, false, [0.0; 3]); // 2 cm beside segment 1
        m.sample_with(0.2, [0.05, 0.0, 0.0], 1, 0.02, false, [0.0; 3]); // on segment 0 but approaching 1: 5 cm from segment 1
        assert!((m.samples[0].path_error - 0.01).abs() < 1e-12);
        assert!((m.samples[1].path_error - 0.02).abs() < 1e-12);
        assert!((m.samples[2].path_error - 0.05).abs() < 1e-12);
        assert!((m.mean_path_error() - 0.08 / 3.0).abs() < 1e-12);
        assert!((m.max_path_error() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn waypoint_error_is_measured_against_the_waypoint_not_the_start() {
        let mut m = TaskMetrics::new(vec![[0.0, 0.0], [0.1, 0.0]]);
        assert!(m.waypoint_errors.is_empty());
        m.reached(0, [0.103, 0.004, 0.0]);
        assert_eq!(m.waypoint_errors.len(), 1);
        assert!((m.waypoint_errors[0] - 0.005).abs() < 1e-12);
    }

    #[test]
    fn beyond_the_segment_the_distance_is_to_its_end() {
        assert!((point_segment_distance([0.2, 0.0], [0.0, 0.0], [0.1, 0.0]) - 0.1).abs() < 1e-12);
        assert!((point_segment_distance([0.0, 0.3], [0.0, 0.0], [0.0, 0.0]) - 0.3).abs() < 1e-12);
    }
}
