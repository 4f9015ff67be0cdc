//! The winning model's Gaussians seen from θ space.
//!
//! A family samples z ~ N(μᵢ, r·Σᵢ) in PCA space and lifts θ = θ̄ + Cᵀz, with C the m × d matrix
//! of PCA components (rows) and θ̄ the PCA mean. So component i is N(θ̄ + Cᵀμᵢ, r·CᵀΣᵢC) in θ
//! space, and its marginal on the slice (a, b) is that covariance's 2 × 2 sub-block.
//!
//! A θ is assigned to a strategy by [`Family::strategy_of`], the rule planners use: the component
//! with the largest posterior at the family's variance scale, the one that most likely produced it.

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
    r: f64,
    family: Family,
}

impl Strategies {
    /// Prepares a family's components at its variance scale.
    pub fn new(family: &Family) -> Strategies {
        let r = family.variance_scale;
        let weights = family.gmm.weights().iter().copied().collect();
        let means: Vec<DVector<f64>> = family
            .gmm
            .components()
            .iter()
            .map(|g| g.mean().clone())
            .collect();
        let covs: Vec<DMatrix<f64>> = family
            .gmm
            .components()
            .iter()
            .map(|g| g.cov().clone())
            .collect();
        Strategies {
            pca_mean: family.pca_mean.clone(),
            components: family.pca_components.clone(),
            weights,
            means,
            covs,
            r,
            family: family.clone(),
        }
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

    /// The strategy θ most likely came from ([`Family::strategy_of`]).
    pub fn assign(&self, theta: &[f64]) -> usize {
        assert_eq!(
            theta.len(),
            self.pca_mean.len(),
            "θ has {} values, the family {}",
            theta.len(),
            self.pca_mean.len()
        );
        self.family.strategy_of(theta)
    }
}
