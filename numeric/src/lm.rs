//! A small Levenberg–Marquardt least-squares solver (nalgebra, dynamic
//! matrices: meant for offline fits such as the calibration, not for the
//! real-time path). The Jacobian is taken by central differences.

use nalgebra::{DMatrix, DVector};

/// Settings of [`minimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Most iterations (Jacobian evaluations).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: f64,
    /// Stop when the step is smaller than this (parameter units, ∞-norm).
    pub step_tolerance: f64,
    /// Initial damping, relative to diag(JᵀJ).
    pub initial_lambda: f64,
    /// Finite-difference step for the Jacobian (parameter units).
    pub diff_step: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions { max_iterations: 200, cost_tolerance: 1e-12, step_tolerance: 1e-13, initial_lambda: 1e-3, diff_step: 1e-6 }
    }
}

/// Result of [`minimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct LmReport {
    /// The parameters at the minimum found.
    pub x: DVector<f64>,
    /// Sum of squared residuals at the start.
    pub initial_cost: f64,
    /// Sum of squared residuals at `x`.
    pub cost: f64,
    /// Iterations run.
    pub iterations: usize,
    /// True if a tolerance (not the iteration limit) stopped it.
    pub converged: bool,
}

/// Minimizes Σ rᵢ(x)² over x, starting at `x0`. `residuals(x, r)` writes the
/// `m` residuals into `r` (already sized `m`). Non-finite residuals count as
/// an infinite cost (the step is rejected).
pub fn minimize<F>(mut residuals: F, x0: DVector<f64>, m: usize, opts: &LmOptions) -> LmReport
where
    F: FnMut(&DVector<f64>, &mut DVector<f64>),
{
    let n = x0.len();
    let mut x = x0;
    let mut r = DVector::zeros(m);
    let mut r_try = DVector::zeros(m);
    let mut rp = DVector::zeros(m);
    let mut rm = DVector::zeros(m);
    let cost_of = |r: &DVector<f64>| {
        let c = r.norm_squared();
        if c.is_finite() { c } else { f64::INFINITY }
    };
    residuals(&x, &mut r);
    let initial_cost = cost_of(&r);
    let mut cost = initial_cost;
    let mut lambda = opts.initial_lambda;
    let mut jac = DMatrix::zeros(m, n);
    let mut iterations = 0;
    let mut converged = false;
    if n == 0 || !cost.is_finite() {
        return LmReport { x, initial_cost, cost, iterations, converged: false };
    }
    while iterations < opts.max_iterations {
        iterations += 1;
        // Jacobian by central differences.
        for j in 0..n {
            let h = opts.diff_step * (1.0 + x[j].abs());
            let xj = x[j];
            x[j] = xj + h;
            residuals(&x, &mut rp);
            x[j] = xj - h;
            residuals(&x, &mut rm);
            x[j] = xj;
            let mut col = jac.column_mut(j);
            for i in 0..m {
                col[i] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * &r;
        let mut accepted = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for k in 0..n {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let step = match a.clone().cholesky() {
                Some(ch) => ch.solve(&(-&g)),
                None => match a.lu().solve(&(-&g)) {
                    Some(s) => s,
                    None => {
                        lambda *= 10.0;
                        continue;
                    }
                },
            };
            let x_try = &x + &step;
            residuals(&x_try, &mut r_try);
            let c_try = cost_of(&r_try);
            if c_try < cost {
                let rel = (cost - c_try) / cost.max(1e-300);
                let small = step.amax() < opts.step_tolerance;
                x = x_try;
                core::mem::swap(&mut r, &mut r_try);
                cost = c_try;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                if rel < opts.cost_tolerance || small {
                    converged = true;
                }
                break;
            }
            if step.amax() < opts.step_tolerance {
                converged = true;
                break;
            }
            lambda *= 4.0;
        }
        if converged || !accepted {
            converged = true;
            break;
        }
    }
    LmReport { x, initial_cost, cost, iterations, converged }
}
