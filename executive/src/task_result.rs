//! What a task run did.

use crate::task_metrics::TaskMetrics;
use poke_planning::{CutReason, PokePlan};

/// One poke of the task.
#[derive(Debug, Clone)]
pub struct TaskPoke {
    /// Simulated time of the push start, s.
    pub t_s: f64,
    /// Tool used.
    pub tool: usize,
    /// Perceived pose before the poke.
    pub pose: [f64; 3],
    /// The plan.
    pub plan: PokePlan,
    /// Travel after the planned contact, m: as commanded, or up to the cut.
    pub push_length: f64,
    /// Why the push was ended early, if it was.
    pub cut: Option<CutReason>,
    /// Planning time, µs of this thread's CPU time (the computation's cost;
    /// on 2 shared cores the wall time also holds waits for a CPU).
    pub plan_us: f64,
    /// Planning wall time, µs.
    pub plan_wall_us: f64,
}

/// What a task run did.
#[derive(Debug, Clone)]
pub struct TaskResult {
    /// Task name.
    pub name: String,
    /// Robot name.
    pub robot: String,
    /// Object name.
    pub object: String,
    /// Valid exploratory pokes behind the model.
    pub model_pokes: usize,
    /// Waypoints of the task.
    pub waypoints: usize,
    /// Waypoints reached.
    pub waypoints_reached: usize,
    /// Per reached waypoint, the true distance when declared reached, m.
    pub waypoint_errors: Vec<f64>,
    /// Per reached waypoint, its perceived distance when declared reached, m
    /// (perception: measured with or without a ground truth).
    pub perceived_errors: Vec<f64>,
    /// Whether a ground truth existed (a simulator's truth topic): without
    /// one the true errors and the path errors are not measured (empty, NaN).
    pub ground_truth: bool,
    /// Per reached waypoint with a heading, the true heading error when declared reached, rad.
    pub heading_errors: Vec<f64>,
    /// Mean path error, m (ground truth).
    pub mean_path_error: f64,
    /// Max path error, m (ground truth).
    pub max_path_error: f64,
    /// The pokes.
    pub pokes: Vec<TaskPoke>,
    /// Online retrainings done.
    pub retrainings: usize,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall time, s (without calibration).
    pub wall_s: f64,
    /// Why the task stopped early, if it did.
    pub failure: Option<String>,
    /// The true object path, for the figures.
    pub metrics: TaskMetrics,
    /// Waypoint polyline (start, then waypoints).
    pub polyline: Vec<[f64; 2]>,
}

impl TaskResult {
    /// Largest perceived waypoint error, m (NaN if none reached).
    pub fn max_perceived_error(&self) -> f64 {
        self.perceived_errors.iter().copied().fold(f64::NAN, f64::max)
    }

    /// Largest waypoint error, m (NaN if none reached).
    pub fn max_waypoint_error(&self) -> f64 {
        self.waypoint_errors.iter().copied().fold(f64::NAN, f64::max)
    }

    fn median(&self, of: fn(&TaskPoke) -> f64) -> f64 {
        let mut v: Vec<f64> = self.pokes.iter().map(of).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
    }

    /// Median planning time per poke, µs of CPU time (NaN without pokes).
    pub fn plan_median_us(&self) -> f64 {
        self.median(|p| p.plan_us)
    }

    /// Median planning wall time per poke, µs (NaN without pokes).
    pub fn plan_wall_median_us(&self) -> f64 {
        self.median(|p| p.plan_wall_us)
    }

    /// Pokes made with each tool (index = tool, up to the highest used).
    pub fn pokes_per_tool(&self) -> Vec<usize> {
        let n_tools = self.pokes.iter().map(|p| p.tool + 1).max().unwrap_or(0);
        (0..n_tools).map(|t| self.pokes.iter().filter(|p| p.tool == t).count()).collect()
    }
}
