//! Visual servoing inside the control cycle: pairs each pusher estimate of
//! the camera with the nominal tip at the frame's exposure time and filters
//! the offset between them. Fixed-size ring, no allocation.

use poke_kinematics::joint_error_estimate::{JointErrorConfig, JointErrorEstimate};
use poke_kinematics::kinematic_chain::{JointVector, KinematicChain};
use nalgebra::Vector3;
use poke_contract::{PusherEstimate, TICK_NS};

/// Ticks of arm history kept to pair a camera estimate with the arm.
const RING: usize = 512;
/// Largest vision offset the filter follows, m (longer measurements are clamped to it).
const VISION_OFFSET_MAX: f64 = 0.03;
/// How long one estimate keeps the offset in use, ns of robot time.
const VISION_HOLD_NS: u64 = 300_000_000;

/// One tick of arm history: robot time, tool, nominal tip, joint angles.
type RingEntry = (u64, usize, Vector3<f64>, JointVector);

/// An empty ring.
fn empty_ring() -> [RingEntry; RING] {
    [(u64::MAX, usize::MAX, Vector3::zeros(), JointVector::zeros()); RING]
}

/// `v`, shortened to length `max` if longer.
fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

/// The vision offset filter and its arm history.
pub(crate) struct VisionServo {
    ring: [RingEntry; RING],
    offset: Vector3<f64>,
    /// The arm's error (one for every tool: the joints are shared).
    joint_errors: JointErrorEstimate,
    /// What the marker offset misses at the tip.
    unseen: Vector3<f64>,
    until_ns: u64,
    tool: usize,
    joint_error_estimate: bool,
}

impl VisionServo {
    /// An empty filter; `joint_error_estimate` adds the arm's identified
    /// kinematic error to the offset.
    pub fn new(joint_error_estimate: bool) -> Self {
        VisionServo {
            ring: empty_ring(),
            offset: Vector3::zeros(),
            joint_errors: JointErrorEstimate::new(JointErrorConfig::default()),
            unseen: Vector3::zeros(),
            until_ns: 0,
            tool: usize::MAX,
            joint_error_estimate,
        }
    }

    /// Forgets the arm history (the hardware's clock restarted); the
    /// filtered offset starts again with the next estimate.
    pub fn clear_history(&mut self) {
        self.ring = empty_ring();
        self.until_ns = 0;
        self.tool = usize::MAX;
    }

    /// Records the arm at `tick` (robot time `t_ns`).
    pub fn record(&mut self, tick: u64, t_ns: u64, tool: usize, tip: Vector3<f64>, q: JointVector) {
        self.ring[(tick as usize) % RING] = (t_ns, tool, tip, q);
    }

    /// Takes one estimate; only estimates of the active tool's marker correct it.
    pub fn add(&mut self, e: &PusherEstimate, active_tool: usize, chain: &KinematicChain) {
        if e.valid != 1 || e.marker_found != 1 || e.vision_weight < 0.5 || e.tool as usize != active_tool {
            return;
        }
        let mut best: Option<RingEntry> = None;
        let mut best_at = 0usize;
        for (k, entry) in self.ring.iter().enumerate() {
            if entry.0 != u64::MAX && best.is_none_or(|b| entry.0.abs_diff(e.stamp.t_ns) < b.0.abs_diff(e.stamp.t_ns)) {
                best = Some(*entry);
                best_at = k;
            }
        }
        let Some((t_ns, tool_at_frame, nominal, q_at_frame)) = best else { return };
        if t_ns.abs_diff(e.stamp.t_ns) > 2 * TICK_NS || tool_at_frame != active_tool {
            return;
        }
        if self.tool != active_tool {
            self.offset = Vector3::zeros();
            self.unseen = Vector3::zeros();
            self.tool = active_tool;
        }
        let measured = Vector3::new(e.position[0] - nominal.x, e.position[1] - nominal.y, 0.0);
        self.offset = clamp_norm(self.offset + (measured - self.offset) * 0.3, VISION_OFFSET_MAX);
        self.until_ns = e.stamp.t_ns + VISION_HOLD_NS;
        if self.joint_error_estimate {
            // Learnt only with the arm still at the exposure (its tip 10
            // ticks earlier within 50 um): a moving marker's image is
            // blurred and lags its exposure time.
            let earlier = self.ring[(best_at + RING - 10) % RING];
            let still = earlier.0 != u64::MAX && earlier.1 == tool_at_frame && (earlier.2 - nominal).norm() < 50e-6;
            // The marker's own offset and parallax (both carry the blend
            // weight); the correction follows the arm at every sample.
            let w = e.vision_weight;
            let parallax = [e.height_parallax[0] / w, e.height_parallax[1] / w];
            let c = if still {
                self.joint_errors.add_and_correct(chain, &q_at_frame, [measured.x / w, measured.y / w], parallax)
            } else {
                self.joint_errors.tip_correction(chain, &q_at_frame, parallax)
            };
            self.unseen = clamp_norm(Vector3::new(c.x, c.y, 0.0), VISION_OFFSET_MAX);
        }
    }

    /// The tool whose marker the offset belongs to (`usize::MAX`: none yet).
    pub fn tool(&self) -> usize {
        self.tool
    }

    /// True if the offset is fresh at robot time `t_ns` for `active_tool`.
    pub fn active(&self, active_tool: usize, t_ns: u64) -> bool {
        self.tool == active_tool && t_ns <= self.until_ns
    }

    /// What the camera sees minus the nominal tip: the offset plus what the
    /// marker misses at the tip.
    pub fn correction(&self) -> Vector3<f64> {
        self.offset + self.unseen
    }

    /// The offset as the status reports it.
    pub fn reported(&self) -> [f64; 3] {
        [self.offset.x + self.unseen.x, self.offset.y + self.unseen.y, self.offset.z]
    }
}
