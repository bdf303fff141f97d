//! Accuracy of a response model on held-out pokes.

use crate::record::PokeRecord;
use crate::response::ResponseModel;

/// Error statistics of a model against recorded (or simulated) pokes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ResponseErrors {
    /// Pokes evaluated.
    pub n: usize,
    /// Pokes whose true planar speed ratio `|(vx, vy)|` exceeds the threshold.
    pub n_moving: usize,
    /// Median angle between true and predicted `(vx, vy)`, degrees (moving pokes).
    pub direction_median_deg: f64,
    /// 90th percentile of that angle, degrees.
    pub direction_p90_deg: f64,
    /// Median of `| |v_pred| - |v_true| | / |v_true|` (moving pokes).
    pub speed_rel_median: f64,
    /// 90th percentile of the relative speed error.
    pub speed_rel_p90: f64,
    /// RMS error of omega over all pokes, rad/m.
    pub omega_rmse: f64,
    /// RMS of the true omega over all pokes, rad/m (scale for `omega_rmse`).
    pub omega_rms: f64,
    /// Median absolute omega error over moving pokes, rad/m.
    pub omega_median_abs: f64,
    /// Mean predicted planar speed ratio on the pokes that do not move the object.
    pub still_speed_mean: f64,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let pos = q * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

/// Evaluates `model` on `pokes` (records with a non-finite response are
/// skipped). A poke counts as moving when `|(vx, vy)| > moving_threshold`.
pub fn evaluate<M: ResponseModel>(model: &M, pokes: &[PokeRecord], moving_threshold: f64) -> ResponseErrors {
    let mut dir = Vec::new();
    let mut spd = Vec::new();
    let mut om_abs = Vec::new();
    let (mut n, mut om_se, mut om_sq, mut still_sum, mut still_n) = (0usize, 0.0, 0.0, 0.0, 0usize);
    for r in pokes {
        let t = r.response();
        if !t.iter().all(|v| v.is_finite()) {
            continue;
        }
        n += 1;
        let p = model.predict(r.phi, r.alpha);
        om_se += (p[2] - t[2]).powi(2);
        om_sq += t[2] * t[2];
        let st = t[0].hypot(t[1]);
        let sp = p[0].hypot(p[1]);
        if st > moving_threshold {
            let cos = ((t[0] * p[0] + t[1] * p[1]) / (st * sp).max(1e-300)).clamp(-1.0, 1.0);
            dir.push(if sp > 0.0 { cos.acos().to_degrees() } else { 180.0 });
            spd.push((sp - st).abs() / st);
            om_abs.push((p[2] - t[2]).abs());
        } else {
            still_sum += sp;
            still_n += 1;
        }
    }
    let n_moving = dir.len();
    ResponseErrors {
        n,
        n_moving,
        direction_median_deg: percentile(&mut dir, 0.5),
        direction_p90_deg: percentile(&mut dir, 0.9),
        speed_rel_median: percentile(&mut spd, 0.5),
        speed_rel_p90: percentile(&mut spd, 0.9),
        omega_rmse: if n > 0 { (om_se / n as f64).sqrt() } else { f64::NAN },
        omega_rms: if n > 0 { (om_sq / n as f64).sqrt() } else { f64::NAN },
        omega_median_abs: percentile(&mut om_abs, 0.5),
        still_speed_mean: if still_n > 0 { still_sum / still_n as f64 } else { f64::NAN },
    }
}

impl ResponseErrors {
    /// One JSON object (a single line) with every field (non-finite numbers as `null`).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("response errors serialize to JSON")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{quality, Source};

    struct Rotated(f64);
    impl ResponseModel for Rotated {
        fn predict(&self, phi: f64, _alpha: f64) -> [f64; 3] {
            let (s, c) = self.0.sin_cos();
            let v = [phi.cos(), phi.sin()];
            [1.1 * (c * v[0] - s * v[1]), 1.1 * (s * v[0] + c * v[1]), 0.5]
        }
    }

    #[test]
    fn a_model_rotated_by_ten_degrees_has_ten_degrees_direction_error() {
        let pokes: Vec<PokeRecord> = (0..50)
            .map(|i| {
                let phi = 0.12 * i as f64;
                PokeRecord {
                    object: "o".into(),
                    phi,
                    alpha: 0.0,
                    speed: 0.01,
                    push_length: 0.01,
                    vx: phi.cos(),
                    vy: phi.sin(),
                    omega: 0.0,
                    flags: quality::VALID,
                    t_start_ns: 0,
                    t_end_ns: 0,
                    source: Source::Commanded,
                }
            })
            .collect();
        let e = evaluate(&Rotated(10f64.to_radians()), &pokes, 0.05);
        assert_eq!(e.n_moving, 50);
        assert!((e.direction_median_deg - 10.0).abs() < 1e-6);
        assert!((e.speed_rel_median - 0.1).abs() < 1e-9);
        assert!((e.omega_rmse - 0.5).abs() < 1e-12);
    }
}
