//! Step 3 (§3.5.1): the selection of the winner among the candidates ([`select`]) and the
//! squared distance SS between a candidate and the test set Θ_test.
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

use super::exec::{matrix_of, Executor};
use super::initial::Initial;
use super::params::{DistanceReading, Selection};
use super::Candidate;
use crate::stats::{Gmm, Pca};
use nalgebra::DMatrix;

/// Step 3's result: every candidate with its scores, the winner, and the test set they were
/// scored on.
#[derive(Debug, Clone, PartialEq)]
pub struct Selected {
    /// Every candidate in the order built; kept ones carry their SS and log-likelihood.
    pub candidates: Vec<Candidate>,
    /// Index of the winner in `candidates`; `None` when no candidate reached the target.
    pub best: Option<usize>,
    /// The test set Θ_test (rows of d).
    pub test_set: DMatrix<f64>,
}

impl Selected {
    /// The winning candidate, if any.
    pub fn best_candidate(&self) -> Option<&Candidate> {
        self.best.map(|i| &self.candidates[i])
    }
}

/// Selects the winner (§3.5.1): Θ_test is a downsample of every success the executor has seen;
/// every kept candidate gets its SS on it (both readings of Σ_lost) and its log-likelihood (of
/// `initial`'s held-out successes under the log-likelihood rule, [`Initial::held_out`]; of
/// Θ_test under SS), and the kept candidate with the smallest score by the selection rule wins
/// (first on ties). Makes no evaluations; reports the winner (or that there is none) as a
/// message.
pub fn select(ctx: &mut Executor, initial: &Initial, mut candidates: Vec<Candidate>) -> Selected {
    let p = ctx.params;
    let (reading, rule) = (p.distance(), p.selection());
    let test = test_set(ctx);
    let held_out = initial.held_out(rule);
    let scored = if held_out.nrows() > 0 {
        &held_out
    } else {
        &test
    };
    let mut scores = Vec::with_capacity(candidates.len());
    for c in candidates.iter_mut() {
        let ss_std = score(c, &test, DistanceReading::Std);
        let ss_var = score(c, &test, DistanceReading::Variance);
        let chosen = match reading {
            DistanceReading::Std => ss_std,
            DistanceReading::Variance => ss_var,
        };
        scores.push(selection_score(c, &test, &held_out, rule, reading));
        if c.discarded.is_none() {
            c.log_likelihood = Some(log_likelihood(
                &c.model.pca,
                c.model.m,
                &c.model.gmm,
                c.r,
                scored,
            ));
            c.squared_distance_std = Some(ss_std);
            c.squared_distance_variance = Some(ss_var);
            c.squared_distance = Some(chosen);
            c.family.squared_distance = Some(chosen);
        }
    }
    let best = best_of(&candidates, &scores);
    match best {
        Some(i) => {
            let c = &candidates[i];
            ctx.message(format!(
                "best model: m = {}, k = {}, r = {:.4}, success rate {:.3}",
                c.m, c.k, c.r, c.success_rate
            ));
        }
        None => {
            let seen = candidates
                .iter()
                .map(|c| c.success_rate)
                .fold(0.0, f64::max);
            ctx.message(format!(
                "no model reached the target success rate {:.3} ± {:.3}: the best rate seen was {seen:.3}",
                p.c_succ_rate, p.eps_succ
            ));
        }
    }
    Selected {
        candidates,
        best,
        test_set: test,
    }
}

/// Θ_test: a downsample of every success seen so far.
pub(crate) fn test_set(ctx: &Executor) -> DMatrix<f64> {
    let all = matrix_of(&ctx.all_successes, ctx.d());
    let idx = ctx.params.downsampler().select(&all, ctx.params.n_test);
    all.select_rows(&idx)
}

/// The selection score, smaller is better: SS to Θ_test, or minus the mean log-density of the
/// held-out successes (with SS breaking ties between candidates without a density, m < d).
pub(crate) fn selection_score(
    c: &Candidate,
    test: &DMatrix<f64>,
    held_out: &DMatrix<f64>,
    rule: Selection,
    reading: DistanceReading,
) -> (f64, f64) {
    let ss = score(c, test, reading);
    match rule {
        Selection::SquaredDistance => (ss, 0.0),
        Selection::LogLikelihood => {
            let ll = log_likelihood(&c.model.pca, c.model.m, &c.model.gmm, c.r, held_out);
            (-ll, ss)
        }
    }
}

fn score(c: &Candidate, test: &DMatrix<f64>, reading: DistanceReading) -> f64 {
    squared_distance(&c.model.pca, c.model.m, &c.model.gmm, c.r, test, reading)
}

/// Index of the candidate with the highest success rate (first on ties); `None` without any.
pub(crate) fn closest_to_target(built: &[Candidate]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, c) in built.iter().enumerate() {
        if best.is_none_or(|j| c.success_rate > built[j].success_rate) {
            best = Some(i);
        }
    }
    best
}

/// Index of the kept candidate with the smallest score (first on ties).
pub(crate) fn best_of(built: &[Candidate], scores: &[(f64, f64)]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, c) in built.iter().enumerate() {
        if c.discarded.is_none() && best.is_none_or(|j| scores[i] < scores[j]) {
            best = Some(i);
        }
    }
    best
}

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
