//! Step 3 (§3.5.1): the squared distance SS between a candidate and the test set Θ_test.
//!
//! For a candidate with PCA (μ, Q = [Q_red | Q_lost]) and mixture Σᵢ wᵢ N(μᵢ, Σᵢ) at scale r,
//! with f(θ) = Q_redᵀ(θ − μ) and g(θ) = Q_lostᵀ(θ − μ):
//!
//! SS = Σ_{θ ∈ Θ_test} [ minᵢ (f − μᵢ)ᵀ (rΣᵢ)⁻¹ (f − μᵢ) + (g − μ̄)ᵀ Σ_lost⁻¹ (g − μ̄) ],
//!
//! where μ̄ and σ̄ are the mean and standard deviation of g over Θ_test and Σ_lost is diag(σ̄)
//! ([`DistanceReading::Std`], as printed) or diag(σ̄²) ([`DistanceReading::Variance`]).
//! The in-model term uses each candidate's own PCA and its **scaled** mixture GMM(μ, rΣ):
//! that is the model the family file hands out, so a model that had to shrink to reach the
//! success target is charged for the coverage it lost. A lost direction with σ̄ = 0 costs 0.

use super::params::DistanceReading;
use crate::stats::{Gmm, Pca};
use nalgebra::DMatrix;

/// The in-model and out-of-model sums of SS, for a candidate (PCA kept to `m`, unscaled `gmm`,
/// scale `r`) and the test set (rows of d).
pub fn squared_distance_terms(
    pca: &Pca,
    m: usize,
    gmm: &Gmm,
    r: f64,
    test: &DMatrix<f64>,
    reading: DistanceReading,
) -> (f64, f64) {
    let f = pca.project(test, m);
    let mut inside = 0.0;
    let mut row = vec![0.0; m];
    for i in 0..f.nrows() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = f[(i, j)];
        }
        let best = gmm
            .components()
            .iter()
            .map(|g| g.mahalanobis_sq(&row))
            .fold(f64::INFINITY, f64::min);
        inside += best / r;
    }
    let d = pca.dim();
    let mut outside = 0.0;
    if m < d {
        let g = pca.project_lost(test, m);
        let n = g.nrows() as f64;
        for j in 0..g.ncols() {
            let col = g.column(j);
            let mean = col.sum() / n;
            let var = col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            let denom = match reading {
                DistanceReading::Std => var.sqrt(),
                DistanceReading::Variance => var,
            };
            if denom > 0.0 {
                outside += col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / denom;
            }
        }
    }
    (inside, outside)
}

/// SS of §3.5.1 (the sum of [`squared_distance_terms`]).
pub fn squared_distance(
    pca: &Pca,
    m: usize,
    gmm: &Gmm,
    r: f64,
    test: &DMatrix<f64>,
    reading: DistanceReading,
) -> f64 {
    let (a, b) = squared_distance_terms(pca, m, gmm, r, test, reading);
    a + b
}

/// Mean log-density of the test set under the model as sampled: θ = μ + Qᵀz with z from the
/// mixture at scale r. With m = d the basis is orthonormal, so the density of θ is that of z;
/// with m < d the samples lie on an m-dimensional slice and have no density in Ω (−∞).
///
/// The default variant's selection rule: a model that had to shrink, or that misses part of
/// the region, puts little density on the test points there and scores lower.
pub fn log_likelihood(pca: &Pca, m: usize, gmm: &Gmm, r: f64, test: &DMatrix<f64>) -> f64 {
    if m < pca.dim() || test.nrows() == 0 {
        return f64::NEG_INFINITY;
    }
    let z = pca.project(test, m);
    gmm.scaled(r).log_density_rows(&z).mean()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::Gaussian;
    use approx::assert_relative_eq;
    use nalgebra::DVector;

    /// Hand-computed case: d = 2, the PCA is the identity about the origin, m = 1.
    #[test]
    fn matches_a_hand_computation() {
        let pca = Pca {
            mean: DVector::from_vec(vec![0.0, 0.0]),
            components: DMatrix::identity(2, 2),
            explained_variance: DVector::from_vec(vec![2.0, 1.0]),
        };
        // Two components on the kept axis: N(−1, 0.5) and N(2, 2).
        let g = |m: f64, v: f64| {
            Gaussian::new(DVector::from_vec(vec![m]), DMatrix::from_element(1, 1, v)).unwrap()
        };
        let gmm = Gmm::new(vec![0.5, 0.5], vec![g(-1.0, 0.5), g(2.0, 2.0)]).unwrap();
        let test = DMatrix::from_row_slice(3, 2, &[0.0, 1.0, 2.0, -1.0, -1.0, 3.0]);
        // In-model at r = 0.5: x = 0 → min(1/0.5, 4/2) = 2, x = 2 → min(9/0.5, 0) = 0,
        // x = −1 → min(0, 9/2) = 0; divided by r: (2 + 0 + 0) / 0.5 = 4.
        // Lost coordinates g = (1, −1, 3): mean 1, deviations² (0, 4, 4), variance 8/3.
        // Std reading: 8 / √(8/3); variance reading: 8 / (8/3) = 3 = n·(d − m).
        let (inside, out_std) =
            squared_distance_terms(&pca, 1, &gmm, 0.5, &test, DistanceReading::Std);
        assert_relative_eq!(inside, 4.0, epsilon = 1e-12);
        assert_relative_eq!(out_std, 8.0 / (8.0f64 / 3.0).sqrt(), epsilon = 1e-12);
        let (_, out_var) =
            squared_distance_terms(&pca, 1, &gmm, 0.5, &test, DistanceReading::Variance);
        assert_relative_eq!(out_var, 3.0, epsilon = 1e-12);
        assert_relative_eq!(
            squared_distance(&pca, 1, &gmm, 0.5, &test, DistanceReading::Variance),
            7.0,
            epsilon = 1e-12
        );
    }

    /// A wide model scores a spread test set higher than a shrunk one; m < d scores −∞.
    #[test]
    fn log_likelihood_prefers_the_model_that_reaches_the_test_points() {
        let pca = Pca {
            mean: DVector::zeros(2),
            components: DMatrix::identity(2, 2),
            explained_variance: DVector::from_vec(vec![1.0, 1.0]),
        };
        let gmm = Gmm::new(
            vec![1.0],
            vec![Gaussian::new(DVector::zeros(2), DMatrix::identity(2, 2)).unwrap()],
        )
        .unwrap();
        let test = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, -1.0, 1.0, 0.0, -1.5]);
        let wide = log_likelihood(&pca, 2, &gmm, 1.0, &test);
        let narrow = log_likelihood(&pca, 2, &gmm, 0.1, &test);
        assert!(wide > narrow, "{wide} vs {narrow}");
        // Hand value: mean of −log 2π − ‖x‖²/2 over the three points.
        let expect = -(2.0 * std::f64::consts::PI).ln() - (1.0 + 2.0 + 2.25) / 6.0;
        assert_relative_eq!(wide, expect, epsilon = 1e-12);
        assert_eq!(log_likelihood(&pca, 1, &gmm, 1.0, &test), f64::NEG_INFINITY);
    }

    #[test]
    fn full_dimension_has_no_out_of_model_term() {
        let pca = Pca {
            mean: DVector::zeros(1),
            components: DMatrix::identity(1, 1),
            explained_variance: DVector::from_vec(vec![1.0]),
        };
        let gmm = Gmm::new(
            vec![1.0],
            vec![Gaussian::new(DVector::zeros(1), DMatrix::identity(1, 1)).unwrap()],
        )
        .unwrap();
        let test = DMatrix::from_row_slice(2, 1, &[1.0, -2.0]);
        assert_relative_eq!(
            squared_distance(&pca, 1, &gmm, 1.0, &test, DistanceReading::Std),
            5.0,
            epsilon = 1e-12
        );
    }
}
