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
