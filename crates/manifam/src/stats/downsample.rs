//! Downsampling that favours spread (§3.4.2): keep n_sub of n points so that the kept set covers
//! the data evenly rather than following where sampling happened to be dense.

use nalgebra::DMatrix;

/// How to choose the kept subset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Downsampler {
    /// The paper's greedy subset of maximal standard deviation.
    MaxStd,
    /// Farthest-point (maximin) selection: each new point is the one farthest from those kept.
    FarthestPoint,
}

impl Downsampler {
    /// Indices (into the rows of `data`) of at most `n_sub` kept points, in selection order.
    /// When `n_sub ≥ n` all indices are returned. Deterministic: the same data gives the same subset.
    pub fn select(&self, data: &DMatrix<f64>, n_sub: usize) -> Vec<usize> {
        let _ = (data, n_sub);
        todo!()
    }
}
