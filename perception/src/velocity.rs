//! Planar object velocity (vx, vy, ω) from noisy poses: a least-squares
//! polynomial fit (order 1 or 2) over the last `window` samples, evaluated at
//! the newest sample, with heading unwrapping. Fixed-size storage only.

use crate::config::VelocityConfig;
use nalgebra::{SMatrix, SVector};

/// Largest fit window, samples.
pub const MAX_WINDOW: usize = 32;

/// A sample the filter refuses.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum VelocityError {
    /// A pose component is NaN or infinite.
    #[error("velocity filter pose[{index}] = {value}: must be finite")]
    NotFinite {
        /// Component index (0 x, 1 y, 2 heading).
        index: usize,
        /// The value.
        value: f64,
    },
    /// The time is not after the previous sample's.
    #[error("velocity filter t = {t_ns} ns: must be > the previous sample's {last_ns} ns")]
    TimeNotIncreasing {
        /// Time given, ns.
        t_ns: u64,
        /// Previous sample's time, ns.
        last_ns: u64,
    },
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    t_ns: u64,
    p: [f64; 3], // heading unwrapped
}

/// The velocity filter.
#[derive(Debug, Clone)]
pub struct VelocityFilter {
    window: usize,
    order: usize,
    max_gap_ns: u64,
    buf: heapless::Deque<Sample, MAX_WINDOW>,
    last_raw_heading: f64,
    velocity: Option<[f64; 3]>,
}

impl VelocityFilter {
    /// A filter with the given settings (window clamped to order+1 ..= 32,
    /// order to 1 ..= 2).
    pub fn new(cfg: &VelocityConfig) -> VelocityFilter {
        let order = cfg.order.clamp(1, 2);
        VelocityFilter {
            window: cfg.window.clamp(order + 1, MAX_WINDOW),
            order,
            max_gap_ns: cfg.max_gap_ms.max(1) * 1_000_000,
            buf: heapless::Deque::new(),
            last_raw_heading: 0.0,
            velocity: None,
        }
    }

    /// Forgets all samples.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.velocity = None;
    }

    /// The last velocity estimate.
    pub fn velocity(&self) -> Option<[f64; 3]> {
        self.velocity
    }

    /// Adds a pose measured at `t_ns`; returns the velocity at `t_ns` once
    /// enough samples are in (order + 1). A gap above `max_gap_ms` restarts
    /// the filter.
    pub fn update(&mut self, t_ns: u64, pose: [f64; 3]) -> Result<Option<[f64; 3]>, VelocityError> {
        for (index, &value) in pose.iter().enumerate() {
            if !value.is_finite() {
                return Err(VelocityError::NotFinite { index, value });
            }
        }
        let mut heading = pose[2];
        if let Some(last) = self.buf.back() {
            if t_ns <= last.t_ns {
                return Err(VelocityError::TimeNotIncreasing { t_ns, last_ns: last.t_ns });
            }
            if t_ns - last.t_ns > self.max_gap_ns {
                self.reset();
            } else {
                let mut d = (pose[2] - self.last_raw_heading) % core::f64::consts::TAU;
                if d > core::f64::consts::PI {
                    d -= core::f64::consts::TAU;
                } else if d < -core::f64::consts::PI {
                    d += core::f64::consts::TAU;
                }
                heading = last.p[2] + d;
            }
        }
        self.last_raw_heading = pose[2];
        if self.buf.len() == self.window {
            self.buf.pop_front();
        }
        // Cannot fail: one slot was freed above.
        let _ = self.buf.push_back(Sample { t_ns, p: [pose[0], pose[1], heading] });
        self.velocity = if self.buf.len() > self.order { self.fit(t_ns) } else { None };
        Ok(self.velocity)
    }

    fn fit(&self, t_ref: u64) -> Option<[f64; 3]> {
        // Normal equations of p(t) = c0 + c1 t (+ c2 t²), t in s relative to the newest sample.
        let n = self.order + 1;
        let mut a = SMatrix::<f64, 3, 3>::zeros();
        let mut rhs = SMatrix::<f64, 3, 3>::zeros(); // column k: component k
        for s in self.buf.iter() {
            let t = -((t_ref - s.t_ns) as f64) * 1e-9;
            let basis = SVector::<f64, 3>::new(1.0, t, t * t);
            for i in 0..n {
                for j in 0..n {
                    a[(i, j)] += basis[i] * basis[j];
                }
                for k in 0..3 {
                    rhs[(i, k)] += basis[i] * s.p[k];
                }
            }
        }
        if n == 2 {
            a[(2, 2)] = 1.0;
        }
        let inv = a.try_inverse()?;
        let c = inv * rhs;
        let v = [c[(1, 0)], c[(1, 1)], c[(1, 2)]];
        v.iter().all(|x| x.is_finite()).then_some(v)
    }
}
