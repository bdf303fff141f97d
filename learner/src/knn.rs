//! k-nearest-neighbour response model: the mean response of the `k` pokes
//! nearest in `(sin phi, cos phi, sin alpha, cos alpha)`; `k` is chosen by
//! leave-one-out on the pokes it is given. A comparison for the networks
//! (it knows no physics either).

use crate::encoding::Encoding;
use crate::record::PokeRecord;
use crate::response::ResponseModel;

/// A k-NN model over the usable pokes it was built from.
#[derive(Debug, Clone, PartialEq)]
pub struct KnnModel {
    points: Vec<[f64; 4]>,
    responses: Vec<[f64; 3]>,
    k: usize,
}

fn encode(phi: f64, alpha: f64) -> [f64; 4] {
    let e = Encoding::Periodic.encode(phi, alpha);
    let s = e.as_slice();
    [s[0], s[1], s[2], s[3]]
}

fn dist2(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl KnnModel {
    /// Builds the model from the usable pokes of `records` and chooses `k` in
    /// `1..=k_max` by the leave-one-out squared error (each output divided by
    /// its standard deviation). `None` with fewer than 2 usable pokes.
    pub fn fit(records: &[PokeRecord], k_max: usize) -> Option<Self> {
        let usable: Vec<&PokeRecord> = records.iter().filter(|r| r.is_valid()).collect();
        if usable.len() < 2 {
            return None;
        }
        let points: Vec<[f64; 4]> = usable.iter().map(|r| encode(r.phi, r.alpha)).collect();
        let responses: Vec<[f64; 3]> = usable.iter().map(|r| r.response()).collect();
        let n = points.len();
        let k_max = k_max.clamp(1, n - 1);
        let mut var = [0.0; 3];
        for o in 0..3 {
            let mean = responses.iter().map(|r| r[o]).sum::<f64>() / n as f64;
            var[o] = (responses.iter().map(|r| (r[o] - mean).powi(2)).sum::<f64>() / n as f64).max(1e-12);
        }
        // Leave-one-out error for every k at once: neighbours of each poke sorted once.
        let mut err = vec![0.0; k_max + 1];
        let mut order: Vec<(f64, usize)> = Vec::with_capacity(n);
        for i in 0..n {
            order.clear();
            order.extend((0..n).filter(|&j| j != i).map(|j| (dist2(&points[i], &points[j]), j)));
            order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut sum = [0.0; 3];
            for (k, &(_, j)) in order.iter().take(k_max).enumerate() {
                for o in 0..3 {
                    sum[o] += responses[j][o];
                }
                err[k + 1] += (0..3).map(|o| (sum[o] / (k + 1) as f64 - responses[i][o]).powi(2) / var[o]).sum::<f64>();
            }
        }
        let k = (1..=k_max).min_by(|&a, &b| err[a].total_cmp(&err[b])).unwrap_or(1);
        Some(KnnModel { points, responses, k })
    }

    /// The chosen number of neighbours.
    pub fn k(&self) -> usize {
        self.k
    }
}

impl ResponseModel for KnnModel {
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        let x = encode(phi, alpha);
        let mut order: Vec<(f64, usize)> = self.points.iter().enumerate().map(|(j, p)| (dist2(&x, p), j)).collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut sum = [0.0; 3];
        for &(_, j) in order.iter().take(self.k) {
            for o in 0..3 {
                sum[o] += self.responses[j][o];
            }
        }
        let k = self.k.min(order.len()).max(1) as f64;
        [sum[0] / k, sum[1] / k, sum[2] / k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{quality, Source};

    fn record_at(phi: f64, alpha: f64, r: [f64; 3]) -> PokeRecord {
        PokeRecord {
            object: "o".into(),
            phi,
            alpha,
            speed: 0.05,
            push_length: 0.03,
            vx: r[0],
            vy: r[1],
            omega: r[2],
            flags: quality::VALID,
            t_start_ns: (phi * 1e9) as u64,
            t_end_ns: (phi * 1e9) as u64 + 1,
            source: Source::Commanded,
        }
    }

    #[test]
    fn knn_averages_the_nearest_pokes_and_picks_a_larger_k_for_noisy_data() {
        // A response that is constant in alpha and linear in phi, with noise.
        let mut rng = poke_numeric::SplitMix64::new(9);
        let pokes: Vec<PokeRecord> = (0..200)
            .map(|i| {
                let phi = 0.5 + 0.01 * i as f64;
                record_at(phi, 0.0, [phi + 0.3 * rng.normal(), 0.0, 1.0])
            })
            .collect();
        let m = KnnModel::fit(&pokes, 30).unwrap();
        assert!(m.k() >= 5, "noisy data should average several pokes, k = {}", m.k());
        let p = m.predict(1.5, 0.0);
        assert!((p[0] - 1.5).abs() < 0.2 && (p[2] - 1.0).abs() < 1e-12, "{p:?}");
        assert!(KnnModel::fit(&pokes[..1], 5).is_none());
    }
}
