//! Multivariate normal N(μ, Σ): fit, log-density, Mahalanobis distance, sampling by Cholesky,
//! with a covariance scale (the relaxed N(μ, sΣ) of §3.3, the reduced N(μ, rΣ) of §3.4.3).

use crate::error::Result;
use nalgebra::{DMatrix, DVector};

/// A multivariate normal distribution with its Cholesky factor cached.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    /// Lower Cholesky factor L of `cov` (cov = L Lᵀ).
    chol: DMatrix<f64>,
}

impl Gaussian {
    /// N(mean, cov); errors if cov is not symmetric positive definite or shapes disagree.
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Result<Self> {
        let _ = (mean, cov);
        todo!()
    }
    /// Maximum-likelihood fit (covariance divided by n) to the rows of `data`, with `reg` added
    /// to the diagonal. Errors on fewer than 2 rows.
    pub fn fit(data: &DMatrix<f64>, reg: f64) -> Result<Self> {
        let _ = (data, reg);
        todo!()
    }
    /// Dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }
    /// μ.
    pub fn mean(&self) -> &DVector<f64> {
        &self.mean
    }
    /// Σ.
    pub fn cov(&self) -> &DMatrix<f64> {
        &self.cov
    }
    /// The lower Cholesky factor of Σ.
    pub fn chol(&self) -> &DMatrix<f64> {
        &self.chol
    }
    /// (x − μ)ᵀ Σ⁻¹ (x − μ).
    pub fn mahalanobis_sq(&self, x: &[f64]) -> f64 {
        let _ = x;
        todo!()
    }
    /// log N(x; μ, Σ).
    pub fn log_pdf(&self, x: &[f64]) -> f64 {
        let _ = x;
        todo!()
    }
    /// N(μ, scale · Σ) (scale > 0).
    pub fn scaled(&self, scale: f64) -> Gaussian {
        let _ = scale;
        todo!()
    }
    /// One draw from N(μ, scale · Σ).
    pub fn sample(&self, scale: f64, rng: &mut crate::rng::Rng) -> DVector<f64> {
        let _ = (scale, rng);
        todo!()
    }
    /// `n` draws from N(μ, scale · Σ), one per row.
    pub fn sample_n(&self, n: usize, scale: f64, rng: &mut crate::rng::Rng) -> DMatrix<f64> {
        let _ = (n, scale, rng);
        todo!()
    }
}
