//! Helpers for tests and benchmarks of this crate and the crates above it
//! (feature `test-util`).

use crate::encoding::Encoding;
use crate::mlp::Mlp;
use crate::model::{PokeModel, TrainingMeta};
use poke_numeric::SplitMix64;

/// A model with random weights of the paper's architecture (tests, benchmarks).
pub fn random_model(encoding: Encoding, members: usize, seed: u64) -> PokeModel {
    let mut rng = SplitMix64::new(seed);
    let ni = encoding.n_inputs();
    let mut net = |h1, h2| {
        let mut m = Mlp::new(ni, h1, h2).unwrap();
        m.init_random(&mut rng);
        let off: Vec<f64> = (0..ni).map(|i| 0.1 * i as f64).collect();
        let sc: Vec<f64> = (0..ni).map(|i| 1.0 + 0.5 * i as f64).collect();
        Mlp::from_parts(ni, h1, h2, m.weights(), &off, &sc, 0.05, 0.7).unwrap()
    };
    let nets = [net(11, 3), net(12, 6), net(9, 4)];
    let ensemble = (0..members).map(|_| [net(11, 3), net(12, 6), net(9, 4)]).collect();
    PokeModel {
        object: "square".into(),
        encoding,
        footprint: Vec::new(),
        nets,
        ensemble,
        meta: TrainingMeta {
            seed: u64::MAX - 3,
            n_pokes: 400,
            n_train: 280,
            n_validation: 120,
            validation_rmse: [0.01, 0.02, 0.3],
            selection_tolerance: 0.05,
        },
    }
}
