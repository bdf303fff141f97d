//! Bayesian regularization of an [`Mlp`] (MacKay 1992; Foresee and Hagan
//! 1997; MATLAB's `trainbr`).
//!
//! Training minimizes `F = beta E_D + alpha E_W` with `E_D = sum (y_i - t_i)^2`
//! (normalized units) and `E_W = sum w^2` over every weight and bias, by
//! Levenberg-Marquardt steps `(J^T J + lambda I + mu I) dw = -(J^T e + lambda w)`
//! with `lambda = alpha / beta`. After each accepted step the effective number
//! of parameters `gamma = p - lambda tr((J^T J + lambda I)^-1)` re-estimates
//! `alpha = gamma / (2 E_W)` and `beta = (N - gamma) / (2 E_D)`: the weight decay
//! follows from the data and no validation pokes are needed, so a network can
//! be trained on every poke. Training stops after `max_iterations` or when the
//! damping exceeds `mu_max`.

use crate::mlp::{Mlp, MlpError, MAX_INPUTS};
use crate::samples::Samples;
use nalgebra::{Cholesky, DMatrix, DVector};
use poke_numeric::SplitMix64;
use serde::{Deserialize, Serialize};

/// Parameters of Bayesian-regularized training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BrConfig {
    /// Most LM iterations per training run.
    pub max_iterations: usize,
    /// Initial damping.
    pub mu_initial: f64,
    /// Damping factor after a rejected step (> 1).
    pub mu_increase: f64,
    /// Damping factor after an accepted step (in (0, 1)).
    pub mu_decrease: f64,
    /// Training stops when the damping exceeds this.
    pub mu_max: f64,
    /// Random restarts per network (the one of highest evidence is kept).
    pub restarts: usize,
}

impl Default for BrConfig {
    fn default() -> Self {
        BrConfig { max_iterations: 60, mu_initial: 5e-3, mu_increase: 10.0, mu_decrease: 0.1, mu_max: 1e10, restarts: 2 }
    }
}

/// What a Bayesian-regularized training run achieved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrReport {
    /// LM iterations run.
    pub iterations: usize,
    /// Training RMSE, physical units.
    pub train_rmse: f64,
    /// The final weight decay `alpha / beta`.
    pub lambda: f64,
    /// Effective number of parameters `gamma`.
    pub effective_params: f64,
    /// Log evidence `ln p(D | alpha, beta)` of the network (up to a constant
    /// that depends on the data only): higher is better among restarts of one shape.
    pub log_evidence: f64,
}

/// Trains `mlp` in place from its current weights and normalization on every
/// sample of `train`, with Bayesian regularization.
pub fn train_br(mlp: &mut Mlp, train: &Samples, cfg: &BrConfig) -> BrReport {
    let ni = mlp.n_inputs();
    let n = train.len();
    let p = mlp.n_params();
    let xn: Vec<[f64; MAX_INPUTS]> = (0..n).map(|i| mlp.normalized_input(train.input(i))).collect();
    let tn: Vec<f64> = (0..n).map(|i| mlp.normalized_target(train.target(i))).collect();
    let scale = mlp.output_scale();
    let sse_of = |m: &Mlp| -> f64 { xn.iter().zip(&tn).map(|(x, t)| (m.eval_normalized(&x[..ni]) - t).powi(2)).sum() };
    let ew_of = |m: &Mlp| -> f64 { m.weights().iter().map(|w| w * w).sum() };
    if n < 2 {
        let sse = sse_of(mlp);
        return BrReport {
            iterations: 0,
            train_rmse: scale * (sse / n.max(1) as f64).sqrt(),
            lambda: 0.0,
            effective_params: p as f64,
            log_evidence: f64::NAN,
        };
    }

    let mut jt = DMatrix::<f64>::zeros(p, n);
    let mut jtj = DMatrix::<f64>::zeros(p, p);
    let mut e = DVector::<f64>::zeros(n);
    let mut grad = DVector::<f64>::zeros(p);
    let mut g = vec![0.0; p];
    let mut w_old = vec![0.0; p];
    let mut mu = cfg.mu_initial;
    // alpha = 0, beta = 1 at the start (plain LM), as trainbr.
    let mut lambda = 0.0f64;
    let mut gamma = p as f64;
    let mut iterations = 0;
    let nf = n as f64;

    'outer: while iterations < cfg.max_iterations {
        iterations += 1;
        let mut ed = 0.0;
        for i in 0..n {
            let y = mlp.gradient_normalized(&xn[i][..ni], &mut g);
            let r = y - tn[i];
            e[i] = r;
            ed += r * r;
            jt.column_mut(i).copy_from_slice(&g);
        }
        let ew = ew_of(mlp);
        let f = ed + lambda * ew;
        jtj.gemm(1.0, &jt, &jt.transpose(), 0.0);
        grad.gemv(1.0, &jt, &e, 0.0);
        for (gd, w) in grad.iter_mut().zip(mlp.weights()) {
            *gd += lambda * w;
        }
        w_old.copy_from_slice(mlp.weights());
        loop {
            let mut a = jtj.clone();
            for d in 0..p {
                a[(d, d)] += lambda + mu;
            }
            let accepted = match Cholesky::new(a) {
                Some(ch) => {
                    let step = ch.solve(&grad);
                    for (w, (w0, s)) in mlp.weights_mut().iter_mut().zip(w_old.iter().zip(step.iter())) {
                        *w = w0 - s;
                    }
                    let f_new = sse_of(mlp) + lambda * ew_of(mlp);
                    f_new.is_finite() && f_new < f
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
        // Re-estimate alpha and beta (as lambda = alpha / beta) at the new weights.
        gamma = if lambda > 0.0 {
            let mut a = jtj.clone();
            for d in 0..p {
                a[(d, d)] += lambda;
            }
            match Cholesky::new(a) {
                Some(ch) => p as f64 - lambda * ch.inverse().trace(),
                None => gamma,
            }
        } else {
            p as f64
        };
        gamma = gamma.clamp(1.0, nf - 1.0);
        let (ed_new, ew_new) = (sse_of(mlp), ew_of(mlp));
        if ew_new > 0.0 && ed_new > 0.0 {
            lambda = gamma * ed_new / ((nf - gamma) * ew_new);
        }
    }
    let ed = sse_of(mlp);
    let ew = ew_of(mlp);
    let log_evidence = log_evidence(mlp, &xn, ed, ew, lambda, gamma, &mut jt, &mut g);
    BrReport { iterations, train_rmse: scale * (ed / nf).sqrt(), lambda, effective_params: gamma, log_evidence }
}

/// MacKay's log evidence of the trained weights (Gaussian approximation of the
/// posterior with the Gauss-Newton Hessian), in MacKay's convention
/// `M = b E_D / 2 + a E_W / 2` with `b = 2 beta`, `a = 2 alpha`.
#[allow(clippy::too_many_arguments)]
fn log_evidence(
    mlp: &Mlp,
    xn: &[[f64; MAX_INPUTS]],
    ed: f64,
    ew: f64,
    lambda: f64,
    gamma: f64,
    jt: &mut DMatrix<f64>,
    g: &mut [f64],
) -> f64 {
    let (n, p, ni) = (xn.len() as f64, mlp.n_params(), mlp.n_inputs());
    if !(lambda > 0.0 && ed > 0.0 && ew > 0.0) {
        return f64::NAN;
    }
    for (i, x) in xn.iter().enumerate() {
        mlp.gradient_normalized(&x[..ni], g);
        jt.column_mut(i).copy_from_slice(g);
    }
    let b = (n - gamma) / ed; // 2 beta
    let a = lambda * b; // 2 alpha
    let mut h = jt.clone() * jt.transpose() * b;
    for d in 0..p {
        h[(d, d)] += a;
    }
    let Some(ch) = Cholesky::new(h) else { return f64::NAN };
    let ln_det: f64 = 2.0 * ch.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
    -0.5 * b * ed - 0.5 * a * ew - 0.5 * ln_det + 0.5 * p as f64 * a.ln() + 0.5 * n * b.ln()
}

/// Builds, normalizes (from `train`) and trains `cfg.restarts` networks of one
/// shape from seeded random initial weights with Bayesian regularization;
/// keeps the one of highest evidence. Deterministic for a given `seed`.
pub fn fit_br_with_restarts(
    n_inputs: usize,
    h1: usize,
    h2: usize,
    train: &Samples,
    cfg: &BrConfig,
    seed: u64,
) -> Result<(Mlp, BrReport), MlpError> {
    let mut best: Option<(Mlp, BrReport)> = None;
    for r in 0..cfg.restarts.max(1) {
        let mut m = Mlp::new(n_inputs, h1, h2)?;
        m.fit_normalization(train);
        let mut rng = SplitMix64::derived(seed, &[0xB4E5, n_inputs as u64, h1 as u64, h2 as u64, r as u64]);
        m.init_random(&mut rng);
        let rep = train_br(&mut m, train, cfg);
        let score = |x: &BrReport| if x.log_evidence.is_finite() { x.log_evidence } else { f64::NEG_INFINITY };
        let better = match &best {
            None => true,
            Some((_, b)) => score(&rep) > score(b),
        };
        if better {
            best = Some((m, rep));
        }
    }
    best.ok_or_else(|| MlpError { field: "restarts".into(), value: "0".into(), allowed: ">= 1".into() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regularization_keeps_a_large_network_from_fitting_the_noise() {
        // y = sin(x) + noise (sd 0.2) on 60 points; a 12/6 network (121 weights > 60 points).
        let mut rng = SplitMix64::new(3);
        let mut train = Samples::new(1);
        for _ in 0..60 {
            let x = rng.uniform(-3.0, 3.0);
            train.push(&[x], x.sin() + 0.2 * rng.normal());
        }
        let cfg = BrConfig { max_iterations: 150, ..BrConfig::default() };
        let (m, rep) = fit_br_with_restarts(1, 12, 6, &train, &cfg, 5).unwrap();
        let mut se = 0.0;
        for k in 0..=200 {
            let x = -3.0 + 6.0 * k as f64 / 200.0;
            se += (m.eval(&[x]) - x.sin()).powi(2);
        }
        let rmse_truth = (se / 201.0).sqrt();
        println!("{rep:?}, rmse against the noise-free truth {rmse_truth:.4}");
        // Fitting the noise would leave a training RMSE far below 0.2 and a
        // wiggly curve; the regularized fit stays near the noise level and the truth.
        assert!(rep.train_rmse > 0.12, "{rep:?}");
        assert!(rmse_truth < 0.12, "{rmse_truth}");
        assert!(rep.effective_params < 40.0 && rep.effective_params >= 1.0, "{rep:?}");
        let (m2, _) = fit_br_with_restarts(1, 12, 6, &train, &cfg, 5).unwrap();
        assert_eq!(m.weights(), m2.weights(), "deterministic");
    }
}
