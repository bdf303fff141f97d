//! A two-hidden-layer perceptron with one linear output (the paper's network).
//!
//! `y = out_offset + out_scale * (w3 . tanh(W2 tanh(W1 xn + b1) + b2) + b3)`
//! with normalized inputs `xn[i] = (x[i] - in_offset[i]) / in_scale[i]`.
//!
//! Weight layout (the order of [`Mlp::weights`] and of gradients):
//! `W1` row-major (`h1 x n_inputs`), `b1` (`h1`), `W2` row-major (`h2 x h1`),
//! `b2` (`h2`), `w3` (`h2`), `b3` (1).
//!
//! `tanh` is evaluated as `1 - 2 / (1 + exp(2 z))` ([`activation`]): within
//! 4e-16 of `f64::tanh` and about 3 times faster; training and evaluation use
//! the same function.
//!
//! Evaluation ([`Mlp::eval`]) uses fixed-size stack buffers only: no heap.

use poke_numeric::SplitMix64;
use crate::samples::Samples;
use core::fmt;

/// Largest number of inputs (the periodic encoding has 4).
pub const MAX_INPUTS: usize = 4;
/// Largest number of neurons in a hidden layer.
pub const MAX_HIDDEN: usize = 32;

/// The hidden-layer activation: `tanh(z)` computed as `1 - 2 / (1 + exp(2 z))`.
#[inline]
pub fn activation(z: f64) -> f64 {
    1.0 - 2.0 / (1.0 + (2.0 * z).exp())
}

/// A trained or untrained network.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    n_inputs: usize,
    h1: usize,
    h2: usize,
    weights: Vec<f64>,
    in_offset: [f64; MAX_INPUTS],
    in_scale: [f64; MAX_INPUTS],
    out_offset: f64,
    out_scale: f64,
}

/// Why a network could not be built: the field, its value and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {allowed}")]
pub struct MlpError {
    /// The field (`hidden1`, `weights[17]`, `input_scale[0]`, ...).
    pub field: String,
    /// The offending value, printed.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}


fn mlp_err(field: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> MlpError {
    MlpError { field: field.into(), value: value.to_string(), allowed: allowed.into() }
}

impl Mlp {
    /// Number of weights and biases of a network of this shape.
    pub fn param_count(n_inputs: usize, h1: usize, h2: usize) -> usize {
        h1 * (n_inputs + 1) + h2 * (h1 + 1) + h2 + 1
    }

    /// A network with all weights zero and identity normalization.
    pub fn new(n_inputs: usize, h1: usize, h2: usize) -> Result<Self, MlpError> {
        if !(1..=MAX_INPUTS).contains(&n_inputs) {
            return Err(mlp_err("inputs", n_inputs, format!("must be in 1..={MAX_INPUTS}")));
        }
        if !(1..=MAX_HIDDEN).contains(&h1) {
            return Err(mlp_err("hidden1", h1, format!("must be in 1..={MAX_HIDDEN}")));
        }
        if !(1..=MAX_HIDDEN).contains(&h2) {
            return Err(mlp_err("hidden2", h2, format!("must be in 1..={MAX_HIDDEN}")));
        }
        Ok(Mlp {
            n_inputs,
            h1,
            h2,
            weights: vec![0.0; Self::param_count(n_inputs, h1, h2)],
            in_offset: [0.0; MAX_INPUTS],
            in_scale: [1.0; MAX_INPUTS],
            out_offset: 0.0,
            out_scale: 1.0,
        })
    }

    /// A network from stored parts, validated: shapes, finite values,
    /// positive scales. Errors name the field (and index) that is wrong.
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        n_inputs: usize,
        h1: usize,
        h2: usize,
        weights: &[f64],
        input_offset: &[f64],
        input_scale: &[f64],
        output_offset: f64,
        output_scale: f64,
    ) -> Result<Self, MlpError> {
        let mut m = Mlp::new(n_inputs, h1, h2)?;
        let np = m.weights.len();
        if weights.len() != np {
            return Err(mlp_err(
                "weights",
                format!("{} values", weights.len()),
                format!("must have {np} values for inputs={n_inputs}, hidden1={h1}, hidden2={h2}"),
            ));
        }
        if let Some(i) = weights.iter().position(|w| !w.is_finite()) {
            return Err(mlp_err(format!("weights[{i}]"), weights[i], "must be finite"));
        }
        for (name, v) in [("input_offset", input_offset), ("input_scale", input_scale)] {
            if v.len() != n_inputs {
                return Err(mlp_err(name, format!("{} values", v.len()), format!("must have {n_inputs} values")));
            }
        }
        for i in 0..n_inputs {
            if !input_offset[i].is_finite() {
                return Err(mlp_err(format!("input_offset[{i}]"), input_offset[i], "must be finite"));
            }
            if !(input_scale[i].is_finite() && input_scale[i] > 0.0) {
                return Err(mlp_err(format!("input_scale[{i}]"), input_scale[i], "must be finite and > 0"));
            }
        }
        if !output_offset.is_finite() {
            return Err(mlp_err("output_offset", output_offset, "must be finite"));
        }
        if !(output_scale.is_finite() && output_scale > 0.0) {
            return Err(mlp_err("output_scale", output_scale, "must be finite and > 0"));
        }
        m.weights.copy_from_slice(weights);
        m.in_offset[..n_inputs].copy_from_slice(input_offset);
        m.in_scale[..n_inputs].copy_from_slice(input_scale);
        m.out_offset = output_offset;
        m.out_scale = output_scale;
        Ok(m)
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    /// Neurons in hidden layer 1.
    pub fn hidden1(&self) -> usize {
        self.h1
    }

    /// Neurons in hidden layer 2.
    pub fn hidden2(&self) -> usize {
        self.h2
    }

    /// Number of weights and biases.
    pub fn n_params(&self) -> usize {
        self.weights.len()
    }

    /// The weights, in the documented layout.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Mutable weights (the optimizer's view).
    pub fn weights_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }

    /// Input offsets (subtracted before scaling).
    pub fn input_offset(&self) -> &[f64] {
        &self.in_offset[..self.n_inputs]
    }

    /// Input scales (divided after subtracting the offset).
    pub fn input_scale(&self) -> &[f64] {
        &self.in_scale[..self.n_inputs]
    }

    /// Output offset.
    pub fn output_offset(&self) -> f64 {
        self.out_offset
    }

    /// Output scale: a network output of 1 (normalized) means `output_scale` physical units.
    pub fn output_scale(&self) -> f64 {
        self.out_scale
    }

    /// Sets the normalization from the mean and standard deviation of a
    /// sample table (a standard deviation below 1e-9 is taken as 1).
    pub fn fit_normalization(&mut self, samples: &Samples) {
        let n = samples.len();
        if n == 0 {
            return;
        }
        let stats = |f: &dyn Fn(usize) -> f64| {
            let mean = (0..n).map(f).sum::<f64>() / n as f64;
            let var = (0..n).map(|i| (f(i) - mean).powi(2)).sum::<f64>() / n as f64;
            let sd = var.sqrt();
            (mean, if sd > 1e-9 && sd.is_finite() { sd } else { 1.0 })
        };
        for j in 0..self.n_inputs {
            let (m, s) = stats(&|i| samples.input(i)[j]);
            self.in_offset[j] = m;
            self.in_scale[j] = s;
        }
        let (m, s) = stats(&|i| samples.target(i));
        self.out_offset = m;
        self.out_scale = s;
    }

    /// Random initial weights: Nguyen-Widrow for both hidden layers (for
    /// inputs of unit scale), uniform in `±1/sqrt(h2)` for the output layer.
    pub fn init_random(&mut self, rng: &mut SplitMix64) {
        let (ni, h1, h2) = (self.n_inputs, self.h1, self.h2);
        let (w1, rest) = self.weights.split_at_mut(h1 * ni);
        let (b1, rest) = rest.split_at_mut(h1);
        let (w2, rest) = rest.split_at_mut(h2 * h1);
        let (b2, rest) = rest.split_at_mut(h2);
        let (w3, b3) = rest.split_at_mut(h2);
        nguyen_widrow(rng, w1, b1, ni, h1);
        nguyen_widrow(rng, w2, b2, h1, h2);
        let s = 1.0 / (h2 as f64).sqrt();
        for w in w3.iter_mut() {
            *w = rng.uniform(-s, s);
        }
        b3[0] = 0.0;
    }

    /// Normalizes a raw input vector into `xn` (length `n_inputs`).
    fn normalize(&self, x: &[f64], xn: &mut [f64; MAX_INPUTS]) {
        for (i, v) in xn.iter_mut().enumerate().take(self.n_inputs) {
            *v = (x.get(i).copied().unwrap_or(0.0) - self.in_offset[i]) / self.in_scale[i];
        }
    }

    /// The network output for raw (encoded, not normalized) inputs, in
    /// physical units. No heap allocation.
    pub fn eval(&self, x: &[f64]) -> f64 {
        let mut xn = [0.0; MAX_INPUTS];
        self.normalize(x, &mut xn);
        self.out_offset + self.out_scale * self.eval_normalized(&xn[..self.n_inputs])
    }

    /// The normalized output for normalized inputs. No heap allocation.
    pub fn eval_normalized(&self, xn: &[f64]) -> f64 {
        let (ni, h1, h2) = (self.n_inputs, self.h1, self.h2);
        let w = &self.weights;
        let mut a1 = [0.0; MAX_HIDDEN];
        let b1o = h1 * ni;
        for j in 0..h1 {
            let row = &w[j * ni..(j + 1) * ni];
            let mut z = w[b1o + j];
            for i in 0..ni {
                z += row[i] * xn[i];
            }
            a1[j] = activation(z);
        }
        let w2o = b1o + h1;
        let b2o = w2o + h2 * h1;
        let w3o = b2o + h2;
        let mut y = w[w3o + h2];
        for k in 0..h2 {
            let row = &w[w2o + k * h1..w2o + (k + 1) * h1];
            let mut z = w[b2o + k];
            for j in 0..h1 {
                z += row[j] * a1[j];
            }
            y += w[w3o + k] * activation(z);
        }
        y
    }

    /// The normalized output for normalized inputs and its gradient with
    /// respect to every weight (backpropagation), written into `grad`
    /// (length [`Mlp::n_params`]). No heap allocation.
    pub fn gradient_normalized(&self, xn: &[f64], grad: &mut [f64]) -> f64 {
        let (ni, h1, h2) = (self.n_inputs, self.h1, self.h2);
        let w = &self.weights;
        let b1o = h1 * ni;
        let w2o = b1o + h1;
        let b2o = w2o + h2 * h1;
        let w3o = b2o + h2;
        let b3o = w3o + h2;
        let mut a1 = [0.0; MAX_HIDDEN];
        for j in 0..h1 {
            let mut z = w[b1o + j];
            for i in 0..ni {
                z += w[j * ni + i] * xn[i];
            }
            a1[j] = activation(z);
        }
        let mut a2 = [0.0; MAX_HIDDEN];
        let mut y = w[b3o];
        for k in 0..h2 {
            let mut z = w[b2o + k];
            for j in 0..h1 {
                z += w[w2o + k * h1 + j] * a1[j];
            }
            a2[k] = activation(z);
            y += w[w3o + k] * a2[k];
        }
        // Output layer.
        grad[b3o] = 1.0;
        let mut d2 = [0.0; MAX_HIDDEN];
        for k in 0..h2 {
            grad[w3o + k] = a2[k];
            d2[k] = w[w3o + k] * (1.0 - a2[k] * a2[k]);
            grad[b2o + k] = d2[k];
        }
        // Hidden layer 2 weights and the error sent back to layer 1.
        let mut d1 = [0.0; MAX_HIDDEN];
        for k in 0..h2 {
            for j in 0..h1 {
                grad[w2o + k * h1 + j] = d2[k] * a1[j];
                d1[j] += w[w2o + k * h1 + j] * d2[k];
            }
        }
        for j in 0..h1 {
            let d = d1[j] * (1.0 - a1[j] * a1[j]);
            grad[b1o + j] = d;
            for i in 0..ni {
                grad[j * ni + i] = d * xn[i];
            }
        }
        y
    }

    /// Normalizes a raw input vector (helper for trainers).
    pub fn normalized_input(&self, x: &[f64]) -> [f64; MAX_INPUTS] {
        let mut xn = [0.0; MAX_INPUTS];
        self.normalize(x, &mut xn);
        xn
    }

    /// Normalizes a physical target value.
    pub fn normalized_target(&self, y: f64) -> f64 {
        (y - self.out_offset) / self.out_scale
    }
}

fn nguyen_widrow(rng: &mut SplitMix64, w: &mut [f64], b: &mut [f64], n_in: usize, n_out: usize) {
    let beta = 0.7 * (n_out as f64).powf(1.0 / n_in as f64);
    for j in 0..n_out {
        let row = &mut w[j * n_in..(j + 1) * n_in];
        let mut norm = 0.0;
        for v in row.iter_mut() {
            *v = rng.uniform(-1.0, 1.0);
            norm += *v * *v;
        }
        let norm = norm.sqrt().max(1e-12);
        for v in row.iter_mut() {
            *v *= beta / norm;
        }
        b[j] = rng.uniform(-beta, beta);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_net(ni: usize, h1: usize, h2: usize, seed: u64) -> Mlp {
        let mut m = Mlp::new(ni, h1, h2).unwrap();
        let mut rng = SplitMix64::new(seed);
        for w in m.weights_mut() {
            *w = rng.uniform(-1.5, 1.5);
        }
        m
    }

    #[test]
    fn gradient_matches_central_finite_differences() {
        for &(ni, h1, h2) in &[(2, 3, 2), (4, 11, 3), (4, 12, 6), (2, 1, 1)] {
            let m = random_net(ni, h1, h2, 99 + h1 as u64);
            let x = [0.3, -1.1, 0.7, 0.2];
            let mut g = vec![0.0; m.n_params()];
            let y = m.gradient_normalized(&x[..ni], &mut g);
            assert!((y - m.eval_normalized(&x[..ni])).abs() < 1e-14);
            let h = 1e-6;
            for p in 0..m.n_params() {
                let mut a = m.clone();
                a.weights_mut()[p] += h;
                let mut b = m.clone();
                b.weights_mut()[p] -= h;
                let fd = (a.eval_normalized(&x[..ni]) - b.eval_normalized(&x[..ni])) / (2.0 * h);
                assert!((fd - g[p]).abs() < 1e-7 * (1.0 + fd.abs()), "shape {ni}-{h1}-{h2} param {p}: fd {fd} vs {}", g[p]);
            }
        }
    }

    #[test]
    fn eval_matches_a_hand_computed_network() {
        // 1 input, 1-1 hidden: y = w3 tanh(w2 tanh(w1 x + b1) + b2) + b3.
        let m = Mlp::from_parts(1, 1, 1, &[0.5, 0.1, -2.0, 0.3, 1.5, 0.25], &[1.0], &[2.0], 10.0, 3.0).unwrap();
        let x = 5.0;
        let xn: f64 = (x - 1.0) / 2.0;
        let yn = 1.5 * (-2.0 * (0.5 * xn + 0.1).tanh() + 0.3).tanh() + 0.25;
        assert!((m.eval(&[x]) - (10.0 + 3.0 * yn)).abs() < 1e-13);
        for k in -2000..=2000 {
            let z = k as f64 / 100.0;
            assert!((activation(z) - z.tanh()).abs() < 1e-15, "z = {z}");
        }
        assert_eq!(activation(1000.0), 1.0);
        assert_eq!(activation(-1000.0), -1.0);
    }

    #[test]
    fn from_parts_names_the_bad_field() {
        let np = Mlp::param_count(2, 3, 2);
        let mut w = vec![0.1; np];
        assert!(Mlp::from_parts(2, 3, 2, &w, &[0.0, 0.0], &[1.0, 1.0], 0.0, 1.0).is_ok());
        w[5] = f64::NAN;
        let e = Mlp::from_parts(2, 3, 2, &w, &[0.0, 0.0], &[1.0, 1.0], 0.0, 1.0).unwrap_err();
        assert_eq!(e.field, "weights[5]");
        let e = Mlp::from_parts(2, 3, 2, &w[..np - 1], &[0.0, 0.0], &[1.0, 1.0], 0.0, 1.0).unwrap_err();
        assert_eq!(e.field, "weights");
        let e = Mlp::from_parts(2, 3, 2, &vec![0.0; np], &[0.0, 0.0], &[1.0, 0.0], 0.0, 1.0).unwrap_err();
        assert_eq!(e.field, "input_scale[1]");
        assert!(Mlp::new(2, 0, 2).unwrap_err().to_string().contains("hidden1 = 0"));
    }
}
