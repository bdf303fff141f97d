//! The perceived pose stream of a poking session.

use learner::measure::{MeasureConfig, MeasureError, PoseSample, SettleDetector};
use poke_contract::ObjectPoseEstimate;

/// The perceived pose stream: every estimate since the last trim, and a
/// settle detector over the newest ones. Perception only, never ground truth.
#[derive(Debug, Clone)]
pub struct PoseStream {
    /// Every sample since the last trim, oldest first.
    pub samples: Vec<PoseSample>,
    /// The settle detector over the newest samples.
    pub settle: SettleDetector,
    /// The settled pose, if the newest samples are settled.
    pub settled: Option<[f64; 3]>,
    /// Stamp of the newest sample, ns.
    pub latest_t_ns: u64,
    /// Stamp of the first sample, ns.
    pub first_t_ns: Option<u64>,
    /// Where the object was last seen (or put by a reset): parking routes
    /// around it when no newer pose is at hand.
    pub last_known: Option<[f64; 3]>,
    /// The shortest interval between two successive poses, ns: the camera's
    /// frame period.
    pub frame_period_ns: Option<u64>,
}

impl PoseStream {
    /// An empty stream with the settle detector of `measure`.
    pub fn new(measure: &MeasureConfig) -> Result<Self, MeasureError> {
        Ok(PoseStream {
            samples: Vec::new(),
            settle: SettleDetector::new(measure)?,
            settled: None,
            latest_t_ns: 0,
            first_t_ns: None,
            last_known: None,
            frame_period_ns: None,
        })
    }

    /// Takes every pending estimate from `next`; returns true if a new sample arrived.
    pub fn poll(&mut self, mut next: impl FnMut() -> Option<ObjectPoseEstimate>) -> bool {
        let mut any = false;
        while let Some(e) = next() {
            let s = PoseSample::from(&e);
            if s.t_ns < self.latest_t_ns {
                continue;
            }
            if self.latest_t_ns > 0 && s.t_ns > self.latest_t_ns {
                let d = s.t_ns - self.latest_t_ns;
                self.frame_period_ns = Some(self.frame_period_ns.map_or(d, |p| p.min(d)));
            }
            self.latest_t_ns = s.t_ns;
            self.first_t_ns.get_or_insert(s.t_ns);
            self.settled = self.settle.push(s);
            if s.valid {
                self.last_known = Some(s.pose);
            }
            self.samples.push(s);
            any = true;
        }
        any
    }

    /// Keeps only the samples at or after `t_ns`.
    pub fn trim_before(&mut self, t_ns: u64) {
        self.samples.retain(|s| s.t_ns >= t_ns);
    }
}
