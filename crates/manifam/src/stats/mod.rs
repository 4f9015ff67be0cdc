//! Statistics on nalgebra: Gaussians, PCA, Gaussian mixtures by EM, spread-favouring downsampling.
//!
//! Data sets are `DMatrix<f64>` with **one sample per row** (n × d), as in NumPy and scikit-learn.

pub mod downsample;
pub mod gmm;
pub mod mvn;
pub mod pca;

pub use downsample::Downsampler;
pub use gmm::{Gmm, GmmInit, GmmParams};
pub use mvn::Gaussian;
pub use pca::Pca;

/// Σ aᵢbᵢ with four running sums (a fixed order the compiler can vectorise; a single running
/// sum would be one long dependency chain).
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Σ aᵢ with four running sums.
pub(crate) fn sum(a: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let ca = a.chunks_exact(4);
    let tail: f64 = ca.remainder().iter().sum();
    for x in ca {
        for l in 0..4 {
            acc[l] += x[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}
