//! A local correction of a response model from the pokes it planned.
//!
//! The networks are fitted to the whole exploration; where they are wrong,
//! they are wrong the same way every time the planner picks that poke. A
//! task that keeps choosing a poke whose real response is not the predicted
//! one drifts the object poke after poke (a demo's `square`: four pokes in a
//! row at `alpha` ≈ 77 degrees, each predicted to move the object along the
//! path and each moving it 5 mm sideways). [`LocalCorrection`] keeps the
//! residuals `observed - predicted` of the latest pokes and adds their
//! kernel-weighted mean to the model's prediction near them:
//!
//! `X(phi, alpha) = X_model(phi, alpha) + Σ w_k r_k / (prior + Σ w_k)`,
//! `w_k = (1 - d_k² / radius²)²` for `d_k < radius`, else 0,
//!
//! with `d_k` the distance in `(phi, alpha)` (both wrapped, rad) to poke `k`.
//! `prior` shrinks a correction backed by few pokes: one poke at the same
//! angles with `prior = 0.5` corrects two thirds of its residual.
//!
//! Responses are in the object's frame, so a residual carries over to other
//! poses of the object. Like the model, it knows nothing of physics: it is
//! what perception measured. Fixed storage (the last [`MAX_RESIDUALS`]).

use learner::ResponseModel;
use poke_numeric::wrap_pi;

/// Most residuals kept (the oldest is dropped).
pub const MAX_RESIDUALS: usize = 64;

/// Parameters of a [`LocalCorrection`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalCorrectionConfig {
    /// Kernel radius in `(phi, alpha)`, rad, in `(0, π]`.
    pub radius: f64,
    /// Weight of "no correction", `> 0`.
    pub prior: f64,
}

impl Default for LocalCorrectionConfig {
    fn default() -> Self {
        LocalCorrectionConfig { radius: 0.35, prior: 0.5 }
    }
}

/// Why a [`LocalCorrectionConfig`] or an observation was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LocalCorrectionError {
    /// `radius` is not in `(0, π]`.
    #[error("local correction radius = {0} rad: must be in (0, pi]")]
    Radius(f64),
    /// `prior` is not finite and `> 0`.
    #[error("local correction prior = {0}: must be finite and > 0")]
    Prior(f64),
    /// An observed or predicted response is not finite.
    #[error("local correction: a response that is not finite")]
    NonFinite,
}


#[derive(Debug, Clone, Copy)]
struct Residual {
    phi: f64,
    alpha: f64,
    observed: [f64; 3],
    residual: [f64; 3],
}

/// Residuals of the latest pokes (see the module docs).
#[derive(Debug, Clone)]
pub struct LocalCorrection {
    cfg: LocalCorrectionConfig,
    residuals: heapless::Deque<Residual, MAX_RESIDUALS>,
}

impl LocalCorrection {
    /// An empty correction.
    pub fn new(cfg: LocalCorrectionConfig) -> Result<Self, LocalCorrectionError> {
        if !(cfg.radius > 0.0 && cfg.radius <= core::f64::consts::PI) {
            return Err(LocalCorrectionError::Radius(cfg.radius));
        }
        if !(cfg.prior.is_finite() && cfg.prior > 0.0) {
            return Err(LocalCorrectionError::Prior(cfg.prior));
        }
        Ok(LocalCorrection { cfg, residuals: heapless::Deque::new() })
    }

    /// Residuals held.
    pub fn len(&self) -> usize {
        self.residuals.len()
    }

    /// True if no poke has been observed.
    pub fn is_empty(&self) -> bool {
        self.residuals.is_empty()
    }

    /// Records the poke `(phi, alpha)`: `observed` is its measured response,
    /// `predicted` the model's (uncorrected) prediction for it.
    pub fn observe(&mut self, phi: f64, alpha: f64, predicted: [f64; 3], observed: [f64; 3]) -> Result<(), LocalCorrectionError> {
        if !(phi.is_finite() && alpha.is_finite()) || predicted.iter().chain(&observed).any(|v| !v.is_finite()) {
            return Err(LocalCorrectionError::NonFinite);
        }
        if self.residuals.is_full() {
            self.residuals.pop_front();
        }
        let residual = [observed[0] - predicted[0], observed[1] - predicted[1], observed[2] - predicted[2]];
        let _ = self.residuals.push_back(Residual { phi, alpha, observed, residual });
        Ok(())
    }

    /// Recomputes the residuals against a new model (after it was
    /// retrained); a poke the new model predicts nothing finite for is
    /// dropped.
    pub fn rebase<M: ResponseModel + ?Sized>(&mut self, model: &M) {
        for _ in 0..self.residuals.len() {
            let Some(mut r) = self.residuals.pop_front() else { break };
            let p = model.predict(r.phi, r.alpha);
            if p.iter().all(|v| v.is_finite()) {
                r.residual = [r.observed[0] - p[0], r.observed[1] - p[1], r.observed[2] - p[2]];
                let _ = self.residuals.push_back(r);
            }
        }
    }

    /// The correction at `(phi, alpha)` (zero far from every observed poke).
    pub fn correction(&self, phi: f64, alpha: f64) -> [f64; 3] {
        let r2 = self.cfg.radius * self.cfg.radius;
        let (mut sum, mut wsum) = ([0.0; 3], 0.0);
        for r in &self.residuals {
            let (dp, da) = (wrap_pi(phi - r.phi), wrap_pi(alpha - r.alpha));
            let d2 = dp * dp + da * da;
            if d2 < r2 {
                let q = 1.0 - d2 / r2;
                let w = q * q;
                wsum += w;
                for i in 0..3 {
                    sum[i] += w * r.residual[i];
                }
            }
        }
        let k = 1.0 / (self.cfg.prior + wsum);
        [sum[0] * k, sum[1] * k, sum[2] * k]
    }

    /// `model` with this correction added.
    pub fn corrected<'a, M: ResponseModel + ?Sized>(&'a self, model: &'a M) -> Corrected<'a, M> {
        Corrected { model, local: self }
    }
}

/// A model plus a [`LocalCorrection`] (a [`ResponseModel`] itself).
pub struct Corrected<'a, M: ?Sized> {
    model: &'a M,
    local: &'a LocalCorrection,
}

impl<M: ResponseModel + ?Sized> ResponseModel for Corrected<'_, M> {
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        let p = self.model.predict(phi, alpha);
        if self.local.is_empty() {
            return p;
        }
        let c = self.local.correction(phi, alpha);
        [p[0] + c[0], p[1] + c[1], p[2] + c[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Constant([f64; 3]);
    impl ResponseModel for Constant {
        fn predict(&self, _: f64, _: f64) -> [f64; 3] {
            self.0
        }
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12)
    }

    #[test]
    fn a_poke_that_went_another_way_corrects_the_prediction_near_it_only() {
        let m = Constant([0.2, 0.24, -7.0]);
        let mut c = LocalCorrection::new(LocalCorrectionConfig::default()).unwrap();
        let cm = c.corrected(&m);
        assert!(close(cm.predict(5.6, 1.3), [0.2, 0.24, -7.0]), "no pokes: the model");
        c.observe(5.6, 1.3, m.predict(5.6, 1.3), [0.2, -0.06, -4.0]).unwrap();
        // At the same angles: two thirds of the residual (prior 0.5).
        let p = c.corrected(&m).predict(5.6, 1.3);
        assert!(close(p, [0.2, 0.24 - 0.2, -7.0 + 2.0]), "{p:?}");
        // Half the radius away: weight 0.5625.
        let w = 0.5625;
        let p = c.corrected(&m).predict(5.6, 1.3 + 0.175);
        assert!(close(p, [0.2, 0.24 - 0.3 * w / (0.5 + w), -7.0 + 3.0 * w / (0.5 + w)]), "{p:?}");
        // Beyond the radius, and across the wrap of phi.
        assert!(close(c.corrected(&m).predict(5.6, 1.3 + 0.36), m.0));
        let mut wrap = LocalCorrection::new(LocalCorrectionConfig::default()).unwrap();
        wrap.observe(6.2, 0.0, m.0, [0.0; 3]).unwrap();
        assert!(wrap.correction(0.05, 0.0)[0] < -0.1, "6.2 and 0.05 rad are 0.13 rad apart");
    }

    #[test]
    fn more_pokes_at_the_same_angles_correct_more_and_the_oldest_is_dropped() {
        let m = Constant([1.0, 0.0, 0.0]);
        let mut c = LocalCorrection::new(LocalCorrectionConfig::default()).unwrap();
        for n in 1..=3 {
            c.observe(1.0, 0.5, m.0, [0.0; 3]).unwrap();
            let want = -(n as f64) / (0.5 + n as f64);
            assert!((c.correction(1.0, 0.5)[0] - want).abs() < 1e-12);
        }
        for _ in 0..MAX_RESIDUALS {
            c.observe(3.0, -0.5, m.0, [1.0, 0.0, 0.0]).unwrap();
        }
        assert_eq!(c.len(), MAX_RESIDUALS);
        assert_eq!(c.correction(1.0, 0.5), [0.0; 3], "the first three are gone");
    }

    #[test]
    fn rebase_recomputes_the_residuals_against_a_retrained_model() {
        let mut c = LocalCorrection::new(LocalCorrectionConfig::default()).unwrap();
        c.observe(1.0, 0.5, [1.0, 0.0, 0.0], [0.4, 0.0, 0.0]).unwrap();
        assert!(c.correction(1.0, 0.5)[0] < 0.0);
        c.rebase(&Constant([0.4, 0.0, 0.0]));
        assert_eq!(c.correction(1.0, 0.5), [0.0; 3], "the new model predicts what was observed");
        c.observe(2.0, 0.5, [1.0, 0.0, 0.0], [0.4, 0.0, 0.0]).unwrap();
        c.rebase(&Constant([f64::NAN, 0.0, 0.0]));
        assert!(c.is_empty(), "nothing finite predicted: dropped, not a NaN correction");
    }

    /// The truth: the quasi-static baseline. The model: the truth, except
    /// that opposite the truly best poke (phi within 0.3 rad, alpha within
    /// 0.5 rad of a push along the normal) it predicts exactly the desired
    /// motion. The planner with the model
    /// alone keeps choosing that side; with the correction it leaves it
    /// after the observations for a poke that truly moves the object the
    /// desired way.
    #[test]
    fn the_planner_leaves_a_poke_whose_observed_response_went_another_way() {
        use learner::{Footprint, QuasiStaticModel};
        use crate::planner::{Planner, PlannerConfig};
        let fp = Footprint::rectangle(0.09, 0.09);
        let truth = QuasiStaticModel::new(&fp, 0.3).unwrap();
        let planner = Planner::new(&fp, PlannerConfig::default()).unwrap();
        let (pose, desired) = ([0.0, 0.0, 0.3], [1.0, 0.2, 0.0]);
        let first = planner.plan(&truth, pose, desired).unwrap();
        struct Biased<'a> {
            truth: &'a QuasiStaticModel,
            around: f64,
            wanted: [f64; 3],
        }
        impl ResponseModel for Biased<'_> {
            fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
                if wrap_pi(phi - self.around).abs() > 0.3 || alpha.abs() > 0.5 {
                    return self.truth.predict(phi, alpha);
                }
                self.wanted
            }
        }
        // The desired motion in the object's frame, as the model predicts it there.
        let (s, c) = pose[2].sin_cos();
        let wanted = [0.5 * (c * desired[0] + s * desired[1]), 0.5 * (-s * desired[0] + c * desired[1]), 0.0];
        let model = Biased { truth: &truth, around: first.phi + core::f64::consts::PI, wanted };
        let true_error = |phi: f64, alpha: f64| {
            let r = truth.predict(phi, alpha);
            let (s, c) = pose[2].sin_cos();
            let w = [c * r[0] - s * r[1], s * r[0] + c * r[1]];
            let n = w[0].hypot(w[1]);
            if n < 0.05 {
                return 180.0; // it does not move
            }
            let cos = (w[0] * desired[0] + w[1] * desired[1]) / (n * desired[0].hypot(desired[1]));
            cos.clamp(-1.0, 1.0).acos().to_degrees()
        };
        let alone = planner.plan(&model, pose, desired).unwrap();
        let before = true_error(alone.phi, alone.alpha);
        assert!(before > 30.0, "the bias misleads the planner: {before:.1} deg");
        let mut c = LocalCorrection::new(LocalCorrectionConfig::default()).unwrap();
        let mut plan = alone;
        for _ in 0..4 {
            c.observe(plan.phi, plan.alpha, model.predict(plan.phi, plan.alpha), truth.predict(plan.phi, plan.alpha)).unwrap();
            plan = planner.plan(&c.corrected(&model), pose, desired).unwrap();
            eprintln!("corrected {} pokes: phi {:.2} alpha {:.2}, true error {:.1} deg", c.len(), plan.phi, plan.alpha, true_error(plan.phi, plan.alpha));
        }
        let after = true_error(plan.phi, plan.alpha);
        assert!(after < 15.0 && after < before / 2.0, "corrected: {after:.1} deg (model alone {before:.1} deg)");
    }

    #[test]
    fn bad_parameters_and_responses_are_refused_with_the_value() {
        let e = LocalCorrection::new(LocalCorrectionConfig { radius: 0.0, prior: 0.5 }).unwrap_err();
        assert_eq!(e.to_string(), "local correction radius = 0 rad: must be in (0, pi]");
        let e = LocalCorrection::new(LocalCorrectionConfig { radius: 0.3, prior: f64::NAN }).unwrap_err();
        assert!(matches!(e, LocalCorrectionError::Prior(v) if v.is_nan()), "{e}");
        let mut c = LocalCorrection::new(LocalCorrectionConfig::default()).unwrap();
        assert_eq!(c.observe(1.0, 0.0, [0.0; 3], [f64::NAN, 0.0, 0.0]), Err(LocalCorrectionError::NonFinite));
        assert!(c.is_empty());
    }
}
