//! The result: a manipulation family, a GMM in a PCA-reduced space, saved as `manifam.family.v1`.
//!
//! A sample is z ~ N(μᵢ, r·Σᵢ) in PCA space, lifted as θ = pca.mean + componentsᵀ z. Each Gaussian is
//! one strategy; its weight says how much of the family it holds.

use crate::error::Result;
use crate::stats::Gmm;
use nalgebra::{DMatrix, DVector};
use std::path::Path;

/// The `format` field of a family file.
pub const FORMAT: &str = "manifam.family.v1";

/// A manipulation family: a Gaussian mixture over a PCA-reduced subspace of Ω.
#[derive(Debug, Clone, PartialEq)]
pub struct Family {
    /// Parameter names, one per dimension of Ω.
    pub names: Vec<String>,
    /// Lower bounds of Ω.
    pub lower: Vec<f64>,
    /// Upper bounds of Ω.
    pub upper: Vec<f64>,
    /// PCA mean (length d).
    pub pca_mean: DVector<f64>,
    /// PCA components as rows (m × d).
    pub pca_components: DMatrix<f64>,
    /// Variance along each kept component (length m).
    pub explained_variance: DVector<f64>,
    /// The fitted mixture in PCA space, covariances unscaled.
    pub gmm: Gmm,
    /// Variance scale r applied when sampling.
    pub variance_scale: f64,
    /// Measured success rate at r, when known.
    pub success_rate: Option<f64>,
    /// Squared distance to the test set, when known.
    pub squared_distance: Option<f64>,
    /// Seed of the run that made it.
    pub seed: u64,
    /// Name of the task.
    pub task: String,
}

impl Family {
    /// Dimension d of Ω.
    pub fn dim(&self) -> usize {
        self.pca_mean.len()
    }
    /// PCA dimension m.
    pub fn m(&self) -> usize {
        self.pca_components.nrows()
    }
    /// Number of strategies (Gaussians) k.
    pub fn k(&self) -> usize {
        self.gmm.k()
    }
    /// `n` actions θ (rows, n × d), from the whole family or from one strategy.
    /// Errors if `strategy` is out of range.
    pub fn sample(&self, n: usize, strategy: Option<usize>, rng: &mut crate::rng::Rng) -> Result<DMatrix<f64>> {
        let _ = (n, strategy, rng);
        todo!()
    }
    /// Log-density of θ under the scaled mixture, in PCA coordinates.
    pub fn log_density(&self, theta: &[f64]) -> f64 {
        let _ = theta;
        todo!()
    }
    /// The strategy (Gaussian) θ belongs to.
    pub fn strategy_of(&self, theta: &[f64]) -> usize {
        let _ = theta;
        todo!()
    }
    /// Serialises as `manifam.family.v1` JSON (pretty, deterministic).
    pub fn to_json(&self) -> String {
        todo!()
    }
    /// Parses and validates a `manifam.family.v1` document.
    pub fn from_json(text: &str) -> Result<Family> {
        let _ = text;
        todo!()
    }
    /// Writes atomically (temporary file, then rename), so a crash never leaves half a file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let _ = path;
        todo!()
    }
    /// Reads and validates a family file; errors name the file and the problem.
    pub fn load(path: &Path) -> Result<Family> {
        let _ = path;
        todo!()
    }
}
