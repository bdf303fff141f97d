//! Damped and exact pseudo-inverses of small task Jacobians (M × 7), from a
//! symmetric eigen-decomposition of `J Jᵀ` (cyclic Jacobi, fixed-size, no heap).

use poke_contract::MAX_JOINTS;
use nalgebra::{SMatrix, SVector};

/// Squared singular values below this count as zero for the exact inverse.
const RANK_TOLERANCE_SQ: f64 = 1e-18;

/// The pseudo-inverses of one task Jacobian `J` (M × 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PseudoInverse<const M: usize> {
    /// Damped least-squares inverse `Jᵀ (J Jᵀ + λ² I)⁻¹` (7 × M).
    pub damped: SMatrix<f64, MAX_JOINTS, M>,
    /// Moore–Penrose inverse `J⁺` (7 × M), singular values below 1e-9 treated as 0.
    pub exact: SMatrix<f64, MAX_JOINTS, M>,
    /// Smallest singular value of `J`.
    pub min_singular_value: f64,
    /// The damping `λ` that was applied.
    pub damping: f64,
}

impl<const M: usize> PseudoInverse<M> {
    /// Computes the inverses of `j` with singular-value-dependent damping:
    /// `λ² = max_damping² · (1 − (σ_min / threshold)²)` when
    /// `σ_min < threshold`, else 0 (Maciejewski–Klein), so the inverse is
    /// exact away from singularities and bounded near them.
    pub fn new(j: &SMatrix<f64, M, MAX_JOINTS>, max_damping: f64, threshold: f64) -> Self {
        let jjt = j * j.transpose();
        let (eig, v) = symmetric_eigen(jjt);
        let mut min_sq = f64::INFINITY;
        for k in 0..M {
            min_sq = min_sq.min(eig[k].max(0.0));
        }
        let sigma_min = min_sq.sqrt();
        let lambda_sq = if sigma_min < threshold && threshold > 0.0 {
            let r = sigma_min / threshold;
            max_damping * max_damping * (1.0 - r * r)
        } else {
            0.0
        };
        let mut inv_damped = SVector::<f64, M>::zeros();
        let mut inv_exact = SVector::<f64, M>::zeros();
        for k in 0..M {
            let s2 = eig[k].max(0.0);
            if s2 + lambda_sq > RANK_TOLERANCE_SQ {
                inv_damped[k] = 1.0 / (s2 + lambda_sq);
            }
            if s2 > RANK_TOLERANCE_SQ {
                inv_exact[k] = 1.0 / s2;
            }
        }
        let jt_v = j.transpose() * v;
        let vt = v.transpose();
        PseudoInverse {
            damped: jt_v * SMatrix::<f64, M, M>::from_diagonal(&inv_damped) * vt,
            exact: jt_v * SMatrix::<f64, M, M>::from_diagonal(&inv_exact) * vt,
            min_singular_value: sigma_min,
            damping: lambda_sq.sqrt(),
        }
    }

    /// The null-space projector `I − J⁺ J` of `j` (the matrix the inverse was built from).
    pub fn null_space_projector(&self, j: &SMatrix<f64, M, MAX_JOINTS>) -> SMatrix<f64, MAX_JOINTS, MAX_JOINTS> {
        SMatrix::<f64, MAX_JOINTS, MAX_JOINTS>::identity() - self.exact * j
    }
}

/// Eigenvalues and eigenvectors (columns) of a symmetric matrix, by cyclic
/// Jacobi rotations. Fixed-size and allocation-free.
pub fn symmetric_eigen<const M: usize>(mut a: SMatrix<f64, M, M>) -> (SVector<f64, M>, SMatrix<f64, M, M>) {
    let mut v = SMatrix::<f64, M, M>::identity();
    let scale = a.norm_squared();
    for _sweep in 0..50 {
        let mut off = 0.0;
        for p in 0..M {
            for q in (p + 1)..M {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if off <= 1e-32 * scale || off == 0.0 || !off.is_finite() {
            break;
        }
        for p in 0..M {
            for q in (p + 1)..M {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..M {
                    let (akp, akq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..M {
                    let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
                for k in 0..M {
                    let (vkp, vkq) = (v[(k, p)], v[(k, q)]);
                    v[(k, p)] = c * vkp - s * vkq;
                    v[(k, q)] = s * vkp + c * vkq;
                }
            }
        }
    }
    (a.diagonal(), v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::SplitMix64;

    #[test]
    fn eigen_decomposition_reconstructs_the_matrix() {
        let mut rng = SplitMix64::new(7);
        for _ in 0..100 {
            let b = SMatrix::<f64, 5, 5>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let a = b * b.transpose();
            let (e, v) = symmetric_eigen(a);
            let rec = v * SMatrix::<f64, 5, 5>::from_diagonal(&e) * v.transpose();
            assert!((rec - a).norm() < 1e-12 * a.norm(), "{}", (rec - a).norm());
            assert!((v.transpose() * v - SMatrix::<f64, 5, 5>::identity()).norm() < 1e-12);
        }
    }

    #[test]
    fn exact_inverse_is_moore_penrose_and_damping_only_near_singularity() {
        let mut rng = SplitMix64::new(8);
        for _ in 0..50 {
            let j = SMatrix::<f64, 3, 7>::from_fn(|_, c| if c < 5 { rng.uniform(-0.3, 0.3) } else { 0.0 });
            let p = PseudoInverse::new(&j, 0.01, 0.001);
            // Penrose conditions.
            assert!((j * p.exact * j - j).norm() < 1e-10);
            assert!((p.exact * j * p.exact - p.exact).norm() < 1e-8 * p.exact.norm());
            // Compare with nalgebra's SVD-based pseudo-inverse.
            let dj = nalgebra::DMatrix::from_column_slice(3, 7, j.as_slice());
            let reference = dj.clone().pseudo_inverse(1e-12).unwrap();
            assert!((nalgebra::DMatrix::from_column_slice(7, 3, p.exact.as_slice()) - reference).norm() < 1e-9);
            let sv = dj.singular_values();
            assert!((sv.min() - p.min_singular_value).abs() < 1e-9);
            if p.min_singular_value > 0.001 {
                assert_eq!(p.damping, 0.0);
                assert!((p.damped - p.exact).norm() < 1e-9);
            }
            let n = p.null_space_projector(&j);
            assert!((j * n).norm() < 1e-10);
        }
        // A rank-deficient J: damping is the maximum, the damped inverse is bounded.
        let mut j = SMatrix::<f64, 3, 7>::zeros();
        j[(0, 0)] = 0.2;
        j[(1, 1)] = 0.2;
        let p = PseudoInverse::new(&j, 0.01, 0.02);
        assert_eq!(p.min_singular_value, 0.0);
        assert!((p.damping - 0.01).abs() < 1e-15);
        assert!((p.damped[(0, 0)] - 0.2 / (0.04 + 1e-4)).abs() < 1e-12);
        assert!((j * p.exact * j - j).norm() < 1e-12);
    }
}
