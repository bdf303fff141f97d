//! The polyline goal the control cycle is executing.

use poke_kinematics::polyline_trajectory::PolylineTrajectory;
use nalgebra::Vector3;

/// A running polyline goal and its tracking statistics.
pub(crate) struct ActiveGoal {
    /// `PusherGoal::goal_id`.
    pub id: u64,
    /// Tool index (clamped to the robot's tools).
    pub tool: usize,
    /// The tip trajectory from the tip position at the start.
    pub trajectory: PolylineTrajectory,
    /// Unit cylinder-axis target.
    pub axis: Vector3<f64>,
    /// Hardware tick at the start; the trajectory's clock is the tick.
    pub start_tick: u64,
    /// Sum of squared position errors, m².
    pub sum_sq_error: f64,
    /// Cycles summed in `sum_sq_error`.
    pub samples: u64,
}

impl ActiveGoal {
    /// Trajectory time at `tick`, s (0 if the tick is before the start).
    pub fn time_at(&self, tick: u64) -> f64 {
        tick.saturating_sub(self.start_tick) as f64 * 1e-3
    }

    /// RMS tracking error so far, m.
    pub fn rms_error(&self) -> f64 {
        if self.samples > 0 {
            (self.sum_sq_error / self.samples as f64).sqrt()
        } else {
            0.0
        }
    }
}
