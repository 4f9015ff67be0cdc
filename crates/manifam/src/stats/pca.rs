//! Principal component analysis (§3.4.1): the eigen-decomposition of the (1/n) covariance of the
//! centred data, eigenvectors sorted by decreasing eigenvalue (nalgebra's `SymmetricEigen`
//! does not sort them), with a deterministic sign per eigenvector.

use crate::error::Result;
use nalgebra::{DMatrix, DVector};

/// A fitted PCA keeping all d directions; [`Pca::reduced`] views the first m.
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    /// Mean of the data, the shift μ_Ω* of the paper.
    pub mean: DVector<f64>,
    /// All d eigenvectors as rows (d × d), sorted by decreasing eigenvalue.
    pub components: DMatrix<f64>,
    /// Eigenvalues (variances along the components), decreasing; length d.
    pub explained_variance: DVector<f64>,
}

impl Pca {
    /// Fits to the rows of `data` (n × d, n ≥ 2).
    pub fn fit(data: &DMatrix<f64>) -> Result<Pca> {
        let _ = data;
        todo!()
    }
    /// Dimension d of the original space.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }
    /// The first m components as rows (m × d): Q_redᵀ of §3.5.1.
    pub fn reduced(&self, m: usize) -> DMatrix<f64> {
        let _ = m;
        todo!()
    }
    /// The remaining d − m components as rows: Q_lostᵀ of §3.5.1.
    pub fn lost(&self, m: usize) -> DMatrix<f64> {
        let _ = m;
        todo!()
    }
    /// Projects rows of `data` (n × d) onto the first m components: f(θ*) = Q_redᵀ (θ − μ), n × m.
    pub fn project(&self, data: &DMatrix<f64>, m: usize) -> DMatrix<f64> {
        let _ = (data, m);
        todo!()
    }
    /// Projects onto the lost components: g(θ*) = Q_lostᵀ (θ − μ), n × (d − m).
    pub fn project_lost(&self, data: &DMatrix<f64>, m: usize) -> DMatrix<f64> {
        let _ = (data, m);
        todo!()
    }
    /// Lifts rows of `z` (n × m) back to Ω: θ = μ + Q_red z.
    pub fn lift(&self, z: &DMatrix<f64>) -> DMatrix<f64> {
        let _ = z;
        todo!()
    }
    /// Fraction of the total variance held by the first m components.
    pub fn explained_fraction(&self, m: usize) -> f64 {
        let _ = m;
        todo!()
    }
}
