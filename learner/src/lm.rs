//! Levenberg-Marquardt training of an [`Mlp`] with early stopping.
//!
//! Each iteration minimizes the sum of squared errors `E = sum (y_i - t_i)^2`
//! (normalized units) by the damped Gauss-Newton step
//! `(J^T J + mu I) dw = -J^T e`, with `J` the Jacobian of the outputs with
//! respect to the weights (one backpropagation per sample), solved by Cholesky
//! (nalgebra). A step that lowers `E` is taken and `mu` is multiplied by
//! `mu_decrease`; otherwise `mu` is multiplied by `mu_increase` and the step
//! is retried. Training stops at `max_iterations`, when `mu` exceeds `mu_max`,
//! or when the validation error has not improved for `patience` iterations;
//! the weights with the lowest validation error are kept (early stopping).

use crate::mlp::{Mlp, MlpError, MAX_INPUTS};
use poke_numeric::SplitMix64;
use crate::samples::Samples;
use nalgebra::{Cholesky, DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Training parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LmConfig {
    /// Most accepted-or-rejected LM iterations per training run.
    pub max_iterations: usize,
    /// Stop after this many iterations without a new best validation error.
    pub patience: usize,
    /// Initial damping.
    pub mu_initial: f64,
    /// Damping factor after a rejected step (> 1).
    pub mu_increase: f64,
    /// Damping factor after an accepted step (in (0, 1)).
    pub mu_decrease: f64,
    /// Training stops when the damping exceeds this.
    pub mu_max: f64,
    /// Random restarts per network (the best by validation error is kept).
    pub restarts: usize,
}

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            max_iterations: 100,
            patience: 10,
            mu_initial: 1e-2,
            mu_increase: 10.0,
            mu_decrease: 0.1,
            mu_max: 1e10,
            restarts: 3,
        }
    }
}

/// An [`LmConfig`] value out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("lm.{field} = {value}: {allowed}")]
pub struct LmConfigError {
    /// The field of [`LmConfig`].
    pub field: &'static str,
    /// Its value, printed.
    pub value: String,
    /// What is allowed.
    pub allowed: &'static str,
}

impl LmConfigError {
    fn new(field: &'static str, value: impl std::fmt::Display, allowed: &'static str) -> Self {
        LmConfigError { field, value: value.to_string(), allowed }
    }
}

impl LmConfig {
    /// Checks every field; the error names the field, its value and the range.
    pub fn validate(&self) -> Result<(), LmConfigError> {
        if self.max_iterations == 0 || self.max_iterations > 100_000 {
            return Err(LmConfigError::new("max_iterations", self.max_iterations, "must be in 1..=100000"));
        }
        if self.patience == 0 {
            return Err(LmConfigError::new("patience", 0, "must be >= 1"));
        }
        if !(self.mu_initial.is_finite() && self.mu_initial > 0.0) {
            return Err(LmConfigError::new("mu_initial", self.mu_initial, "must be finite and > 0"));
        }
        if !(self.mu_increase.is_finite() && self.mu_increase > 1.0) {
            return Err(LmConfigError::new("mu_increase", self.mu_increase, "must be finite and > 1"));
        }
        if !(self.mu_decrease > 0.0 && self.mu_decrease < 1.0) {
            return Err(LmConfigError::new("mu_decrease", self.mu_decrease, "must be in (0, 1)"));
        }
        if !(self.mu_max.is_finite() && self.mu_max > self.mu_initial) {
            return Err(LmConfigError::new("mu_max", self.mu_max, "must be finite and > mu_initial"));
        }
        if self.restarts == 0 || self.restarts > 100 {
            return Err(LmConfigError::new("restarts", self.restarts, "must be in 1..=100"));
        }
        Ok(())
    }
}

/// What a training run achieved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmReport {
    /// LM iterations run (each with one or more damping trials).
    pub iterations: usize,
    /// Iteration whose weights were kept.
    pub best_iteration: usize,
    /// Training RMSE of the kept weights, physical units.
    pub train_rmse: f64,
    /// Validation RMSE of the kept weights, physical units (the training RMSE
    /// when the validation table is empty).
    pub validation_rmse: f64,
}

fn rmse_normalized(mlp: &Mlp, xn: &[[f64; MAX_INPUTS]], t: &[f64]) -> f64 {
    if t.is_empty() {
        return 0.0;
    }
    let ni = mlp.n_inputs();
    let sse: f64 = xn.iter().zip(t).map(|(x, t)| (mlp.eval_normalized(&x[..ni]) - t).powi(2)).sum();
    (sse / t.len() as f64).sqrt()
}

/// Trains `mlp` in place from its current weights, using its current
/// normalization. Returns the report; the kept weights are those with the
/// lowest validation error (training error if `validation` is empty).
pub fn train_lm(mlp: &mut Mlp, train: &Samples, validation: &Samples, cfg: &LmConfig) -> LmReport {
    let ni = mlp.n_inputs();
    let n = train.len();
    let p = mlp.n_params();
    let xn: Vec<[f64; MAX_INPUTS]> = (0..n).map(|i| mlp.normalized_input(train.input(i))).collect();
    let tn: Vec<f64> = (0..n).map(|i| mlp.normalized_target(train.target(i))).collect();
    let vxn: Vec<[f64; MAX_INPUTS]> = (0..validation.len()).map(|i| mlp.normalized_input(validation.input(i))).collect();
    let vtn: Vec<f64> = (0..validation.len()).map(|i| mlp.normalized_target(validation.target(i))).collect();
    let use_val = !vtn.is_empty();
    let scale = mlp.output_scale();

    let criterion = |m: &Mlp| if use_val { rmse_normalized(m, &vxn, &vtn) } else { rmse_normalized(m, &xn, &tn) };
    let mut best_w = mlp.weights().to_vec();
    let mut best_crit = criterion(mlp);
    let mut best_iteration = 0;
    let report = |m: &Mlp, iterations: usize, best_iteration: usize, best_crit: f64| LmReport {
        iterations,
        best_iteration,
        train_rmse: scale * rmse_normalized(m, &xn, &tn),
        validation_rmse: scale * best_crit,
    };
    if n == 0 {
        return report(mlp, 0, 0, best_crit);
    }

    let mut jt = DMatrix::<f64>::zeros(p, n);
    let mut j = DMatrix::<f64>::zeros(n, p);
    let mut jtj = DMatrix::<f64>::zeros(p, p);
    let mut e = DVector::<f64>::zeros(n);
    let mut grad = DVector::<f64>::zeros(p);
    let mut g = vec![0.0; p];
    let mut mu = cfg.mu_initial;
    let mut since_best = 0;
    let mut iterations = 0;
    let mut w_old = vec![0.0; p];

    'outer: while iterations < cfg.max_iterations {
        iterations += 1;
        let mut sse = 0.0;
        for i in 0..n {
            let y = mlp.gradient_normalized(&xn[i][..ni], &mut g);
            let r = y - tn[i];
            e[i] = r;
            sse += r * r;
            jt.column_mut(i).copy_from_slice(&g);
        }
        if sse < 1e-20 {
            break;
        }
        jt.transpose_to(&mut j);
        jtj.gemm(1.0, &jt, &j, 0.0);
        grad.gemv(1.0, &jt, &e, 0.0);
        w_old.copy_from_slice(mlp.weights());
        loop {
            let mut a = jtj.clone();
            for d in 0..p {
                a[(d, d)] += mu;
            }
            let accepted = match Cholesky::new(a) {
                Some(ch) => {
                    let step = ch.solve(&grad);
                    for (w, (w0, s)) in mlp.weights_mut().iter_mut().zip(w_old.iter().zip(step.iter())) {
                        *w = w0 - s;
                    }
                    let sse_new: f64 =
                        xn.iter().zip(&tn).map(|(x, t)| (mlp.eval_normalized(&x[..ni]) - t).powi(2)).sum();
                    sse_new.is_finite() && sse_new < sse
                }
                None => false,
            };
            if accepted {
                mu = (mu * cfg.mu_decrease).max(1e-20);
                break;
            }
            mlp.weights_mut().copy_from_slice(&w_old);
            mu *= cfg.mu_increase;
            if mu > cfg.mu_max {
                break 'outer;
            }
        }
        let c = criterion(mlp);
        if c < best_crit {
            best_crit = c;
            best_w.copy_from_slice(mlp.weights());
            best_iteration = iterations;
            since_best = 0;
        } else {
            since_best += 1;
            if since_best >= cfg.patience {
                break;
            }
        }
    }
    mlp.weights_mut().copy_from_slice(&best_w);
    report(mlp, iterations, best_iteration, best_crit)
}

/// Builds, normalizes (from `train`) and trains `cfg.restarts` networks of
/// one shape from seeded random initial weights; returns the one with the
/// lowest validation error. Deterministic for a given `seed`.
pub fn fit_with_restarts(
    n_inputs: usize,
    h1: usize,
    h2: usize,
    train: &Samples,
    validation: &Samples,
    cfg: &LmConfig,
    seed: u64,
) -> Result<(Mlp, LmReport), MlpError> {
    let mut best: Option<(Mlp, LmReport)> = None;
    for r in 0..cfg.restarts.max(1) {
        let mut m = Mlp::new(n_inputs, h1, h2)?;
        m.fit_normalization(train);
        let mut rng = SplitMix64::derived(seed, &[n_inputs as u64, h1 as u64, h2 as u64, r as u64]);
        m.init_random(&mut rng);
        let rep = train_lm(&mut m, train, validation, cfg);
        let better = match &best {
            None => true,
            Some((_, b)) => rep.validation_rmse < b.validation_rmse,
        };
        if better {
            best = Some((m, rep));
        }
    }
    // restarts >= 1, so `best` is set.
    best.ok_or_else(|| MlpError { field: "restarts".into(), value: "0".into(), allowed: ">= 1".into() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    fn sin_samples(n: usize, offset: f64) -> Samples {
        let mut s = Samples::new(1);
        for i in 0..n {
            let x = -PI + 2.0 * PI * (i as f64 + offset) / n as f64;
            s.push(&[x], x.sin());
        }
        s
    }

    #[test]
    fn lm_fits_sin_to_low_error_deterministically() {
        let train = sin_samples(60, 0.0);
        let val = sin_samples(25, 0.5);
        let cfg = LmConfig { max_iterations: 200, patience: 30, ..LmConfig::default() };
        let (m1, r1) = fit_with_restarts(1, 5, 3, &train, &val, &cfg, 11).unwrap();
        let (m2, r2) = fit_with_restarts(1, 5, 3, &train, &val, &cfg, 11).unwrap();
        assert_eq!(m1.weights(), m2.weights(), "same seed must give the same weights");
        assert_eq!(r1, r2);
        // Independent check on a dense grid.
        let mut max_err: f64 = 0.0;
        for k in 0..=400 {
            let x = -PI + 2.0 * PI * k as f64 / 400.0;
            max_err = max_err.max((m1.eval(&[x]) - x.sin()).abs());
        }
        assert!(max_err < 1e-3, "max error {max_err}, report {r1:?}");
        assert!(r1.validation_rmse < 1e-3);
        let (m3, _) = fit_with_restarts(1, 5, 3, &train, &val, &cfg, 12).unwrap();
        assert_ne!(m1.weights(), m3.weights(), "another seed gives other weights");
    }

    #[test]
    fn lm_lowers_the_error_of_a_two_input_fit() {
        // y = sin(x0) * cos(x1) on a grid, 2 inputs.
        let mut train = Samples::new(2);
        let mut rng = SplitMix64::new(5);
        for _ in 0..150 {
            let (a, b) = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0));
            train.push(&[a, b], a.sin() * b.cos());
        }
        let mut m = Mlp::new(2, 8, 4).unwrap();
        m.fit_normalization(&train);
        m.init_random(&mut SplitMix64::new(1));
        let before = {
            let sse: f64 = (0..train.len()).map(|i| (m.eval(train.input(i)) - train.target(i)).powi(2)).sum();
            (sse / train.len() as f64).sqrt()
        };
        let rep = train_lm(&mut m, &train, &Samples::new(2), &LmConfig { max_iterations: 150, ..LmConfig::default() });
        assert!(rep.train_rmse < 0.02 && rep.train_rmse < before / 10.0, "before {before}, after {rep:?}");
    }
}
