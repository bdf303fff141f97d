//! Training samples for one network: encoded inputs and one target each.

/// A table of samples: `n` rows of `n_inputs` encoded inputs and one target.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Samples {
    n_inputs: usize,
    inputs: Vec<f64>,
    targets: Vec<f64>,
}

impl Samples {
    /// An empty table with `n_inputs` inputs per row.
    pub fn new(n_inputs: usize) -> Self {
        Samples { n_inputs, inputs: Vec::new(), targets: Vec::new() }
    }

    /// Adds one row; `x.len()` must equal [`Samples::n_inputs`] (extra values
    /// are ignored, missing ones are taken as 0).
    pub fn push(&mut self, x: &[f64], target: f64) {
        for i in 0..self.n_inputs {
            self.inputs.push(x.get(i).copied().unwrap_or(0.0));
        }
        self.targets.push(target);
    }

    /// Number of inputs per row.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// True if there is no row.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// The inputs of row `i`.
    pub fn input(&self, i: usize) -> &[f64] {
        &self.inputs[i * self.n_inputs..(i + 1) * self.n_inputs]
    }

    /// The target of row `i`.
    pub fn target(&self, i: usize) -> f64 {
        self.targets[i]
    }

    /// All targets.
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }

    /// The rows at `indices` (an index may repeat: bootstrap samples).
    pub fn select(&self, indices: &[usize]) -> Samples {
        let mut s = Samples::new(self.n_inputs);
        for &i in indices {
            if i < self.len() {
                s.push(self.input(i), self.target(i));
            }
        }
        s
    }
}
