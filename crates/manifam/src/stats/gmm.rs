//! Gaussian mixtures with full covariances fitted by EM (scikit-learn's `GaussianMixture`
//! semantics): k-means++ initialisation, several restarts, a covariance regulariser, tolerance on
//! the change of mean log-likelihood, an iteration cap, log-sum-exp throughout.
//! Also the paper's inverse model (§3.4.2) and variance scaling (§3.4.3).

use crate::error::Result;
use crate::stats::mvn::Gaussian;
use nalgebra::{DMatrix, DVector};

/// How EM starts.
#[derive(Debug, Clone, PartialEq)]
pub enum GmmInit {
    /// k-means++ seeding followed by Lloyd iterations, then responsibilities from the clusters
    /// (scikit-learn's `init_params="k-means++"` / `"kmeans"`).
    KMeansPlusPlus,
    /// Start from given parameters (used to compare with scikit-learn from identical starts).
    Given {
        /// Mixture weights, length k, summing to 1.
        weights: Vec<f64>,
        /// Means, k rows of m.
        means: Vec<Vec<f64>>,
        /// Covariances, k matrices m × m.
        covariances: Vec<DMatrix<f64>>,
    },
}

/// Hyper-parameters of the EM fit.
#[derive(Debug, Clone, PartialEq)]
pub struct GmmParams {
    /// Number of components k (≥ 1). No default.
    pub k: usize,
    /// Cap on EM iterations per restart. Default 100 (scikit-learn's).
    pub max_iter: usize,
    /// Convergence tolerance on the change of mean log-likelihood per sample. Default 1e-3.
    pub tol: f64,
    /// Added to every covariance diagonal. Default 1e-6.
    pub reg_covar: f64,
    /// Restarts; the best mean log-likelihood is kept. Default 1.
    pub n_init: usize,
    /// Initialisation. Default k-means++.
    pub init: GmmInit,
}

impl GmmParams {
    /// Defaults for `k` components.
    pub fn new(k: usize) -> Self {
        GmmParams { k, max_iter: 100, tol: 1e-3, reg_covar: 1e-6, n_init: 1, init: GmmInit::KMeansPlusPlus }
    }
    /// Checks every field; one error per rejected value.
    pub fn validate(&self) -> Result<()> {
        todo!()
    }
    /// Fits to the rows of `data` (n × m). Errors when n < k or the parameters are invalid.
    pub fn fit(&self, data: &DMatrix<f64>, rng: &mut crate::rng::Rng) -> Result<Gmm> {
        let _ = (data, rng);
        todo!()
    }
}

/// A fitted (or constructed) Gaussian mixture Σᵢ wᵢ N(μᵢ, Σᵢ).
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    weights: DVector<f64>,
    components: Vec<Gaussian>,
    /// Mean log-likelihood per sample on the training data at the end of the fit (NaN if built by hand).
    pub mean_log_likelihood: f64,
    /// EM iterations of the kept restart.
    pub n_iter: usize,
    /// Whether the kept restart converged within `max_iter`.
    pub converged: bool,
}

impl Gmm {
    /// A mixture from parts; errors if the weights are not positive and summing to 1 (±1e-9,
    /// then renormalised) or the components differ in dimension.
    pub fn new(weights: Vec<f64>, components: Vec<Gaussian>) -> Result<Gmm> {
        let _ = (weights, components);
        todo!()
    }
    /// Number of components k.
    pub fn k(&self) -> usize {
        self.components.len()
    }
    /// Dimension m.
    pub fn dim(&self) -> usize {
        self.components[0].dim()
    }
    /// Weights wᵢ.
    pub fn weights(&self) -> &DVector<f64> {
        &self.weights
    }
    /// The Gaussians.
    pub fn components(&self) -> &[Gaussian] {
        &self.components
    }
    /// log p(x) by log-sum-exp.
    pub fn log_density(&self, x: &[f64]) -> f64 {
        let _ = x;
        todo!()
    }
    /// log p(x) for every row of `data`.
    pub fn log_density_rows(&self, data: &DMatrix<f64>) -> DVector<f64> {
        let _ = data;
        todo!()
    }
    /// Responsibilities p(i | x), n × k.
    pub fn responsibilities(&self, data: &DMatrix<f64>) -> DMatrix<f64> {
        let _ = data;
        todo!()
    }
    /// The most responsible component for x.
    pub fn predict(&self, x: &[f64]) -> usize {
        let _ = x;
        todo!()
    }
    /// The same Gaussians with weights 1/wᵢ normalised: the inverse model D′ of §3.4.2.
    pub fn inverse(&self) -> Gmm {
        todo!()
    }
    /// The same mixture with every covariance multiplied by `r` (§3.4.3).
    pub fn scaled(&self, r: f64) -> Gmm {
        let _ = r;
        todo!()
    }
    /// `n` draws (rows) from the mixture with covariances scaled by `scale`, and the component
    /// each came from. Component counts are drawn first, so the result is deterministic per rng.
    pub fn sample(&self, n: usize, scale: f64, rng: &mut crate::rng::Rng) -> (DMatrix<f64>, Vec<usize>) {
        let _ = (n, scale, rng);
        todo!()
    }
    /// `n` draws from component `i` alone, covariance scaled by `scale`.
    pub fn sample_component(&self, i: usize, n: usize, scale: f64, rng: &mut crate::rng::Rng) -> DMatrix<f64> {
        let _ = (i, n, scale, rng);
        todo!()
    }
}
