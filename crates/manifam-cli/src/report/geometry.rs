//! The winning model's Gaussians seen from θ space.
//!
//! A family samples z ~ N(μᵢ, r·Σᵢ) in PCA space and lifts θ = θ̄ + Cᵀz, with C the m × d matrix
//! of PCA components (rows) and θ̄ the PCA mean. So component i is N(θ̄ + Cᵀμᵢ, r·CᵀΣᵢC) in θ
//! space, and its marginal on the slice (a, b) is that covariance's 2 × 2 sub-block.
//!
//! A θ is assigned to the strategy with the largest posterior in PCA space,
//! argmaxᵢ ln wᵢ − ½ (z − μᵢ)ᵀ(rΣᵢ)⁻¹(z − μᵢ) − ½ ln det(rΣᵢ), z = C(θ − θ̄): the component that
//! most likely produced it.

use crate::plot::SliceGaussian;
use manifam::family::Family;
use nalgebra::{DMatrix, DVector};

/// The winning model's components prepared for plotting and assignment.
#[derive(Debug, Clone)]
pub struct Strategies {
    pca_mean: DVector<f64>,
    components: DMatrix<f64>,
    weights: Vec<f64>,
    means: Vec<DVector<f64>>,
    /// Unscaled covariances in PCA space.
    covs: Vec<DMatrix<f64>>,
    /// Cholesky factors of r·Σᵢ, `None` when singular.
    chols: Vec<Option<DMatrix<f64>>>,
    r: f64,
}

impl Strategies {
    /// Prepares a family's components at its variance scale.
    pub fn new(family: &Family) -> Strategies {
        let r = family.variance_scale;
        let weights = family.gmm.weights().iter().copied().collect();
        let means: Vec<DVector<f64>> = family.gmm.components().iter().map(|g| g.mean().clone()).collect();
        let covs: Vec<DMatrix<f64>> = family.gmm.components().iter().map(|g| g.cov().clone()).collect();
        let chols = covs.iter().map(|c| nalgebra::Cholesky::new(c * r).map(|ch| ch.l())).collect();
        Strategies { pca_mean: family.pca_mean.clone(), components: family.pca_components.clone(), weights, means, covs, chols, r }
    }

    /// Number of strategies k.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Weight wᵢ.
    pub fn weight(&self, i: usize) -> f64 {
        self.weights[i]
    }

    /// The variance scale r.
    pub fn variance_scale(&self) -> f64 {
        self.r
    }

    /// Component i's marginal on the slice (a, b) at variance scale `scale`.
    pub fn slice(&self, i: usize, (a, b): (usize, usize), scale: f64) -> SliceGaussian {
        let mean = &self.pca_mean + self.components.transpose() * &self.means[i];
        let cov = self.components.transpose() * &self.covs[i] * &self.components * scale;
        SliceGaussian {
            mean: [mean[a], mean[b]],
            cov: [[cov[(a, a)], cov[(a, b)]], [cov[(b, a)], cov[(b, b)]]],
            tag: (i + 1).to_string(),
            highlight: false,
        }
    }

    /// The strategy θ most likely came from (see the module docs); ties go to the lower index.
    pub fn assign(&self, theta: &[f64]) -> usize {
        assert_eq!(theta.len(), self.pca_mean.len(), "θ has {} values, the family {}", theta.len(), self.pca_mean.len());
        let z = &self.components * (DVector::from_column_slice(theta) - &self.pca_mean);
        let mut best = (0, f64::NEG_INFINITY);
        for i in 0..self.len() {
            let Some(l) = &self.chols[i] else { continue };
            let diff = &z - &self.means[i];
            let Some(y) = l.solve_lower_triangular(&diff) else { continue };
            let log_det: f64 = 2.0 * l.diagonal().iter().map(|d| d.ln()).sum::<f64>();
            let score = self.weights[i].ln() - 0.5 * y.norm_squared() - 0.5 * log_det;
            if score > best.1 {
                best = (i, score);
            }
        }
        best.0
    }
}
