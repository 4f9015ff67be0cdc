//! Statistics on nalgebra: Gaussians, PCA, Gaussian mixtures by EM, spread-favouring downsampling,
//! single-linkage groups for starting EM.
//!
//! Data sets are `DMatrix<f64>` with **one sample per row** (n × d), as in NumPy and scikit-learn.

pub mod binomial;
pub mod cluster;
pub mod downsample;
pub mod gmm;
pub mod histogram;
pub mod ica;
pub mod mvn;
pub mod pca;

pub use binomial::RateInterval;
pub use downsample::Downsampler;
pub use gmm::{Gmm, GmmInit, GmmParams};
pub use histogram::ProductHistogram;
pub use mvn::Gaussian;
pub use pca::Pca;

use nalgebra::DMatrix;

/// The rows of `m` as vectors.
pub(crate) fn rows_of(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// Rows (each of length `d`) back into an n × d matrix.
pub(crate) fn matrix_of(rows: &[Vec<f64>], d: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), d, |i, j| rows[i][j])
}

/// log Σᵢ exp(vᵢ), shifted by the largest term; −∞ when every term is.
pub(crate) fn log_sum_exp(v: &[f64]) -> f64 {
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return max;
    }
    max + v.iter().map(|x| (x - max).exp()).sum::<f64>().ln()
}

/// Index of the largest entry (the first of equal ones; 0 for an empty slice).
pub(crate) fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

/// Runs `f` compiled for AVX2 when the CPU has it (detected at run time), else as built. Pass
/// an `#[inline(always)]` closure so that its body is compiled inside the AVX2 function.
/// Kernels run through here use no fused multiply-add and keep their operation order, so the
/// result is bit-identical either way; only the vector width changes.
#[inline(always)]
pub(crate) fn vectorised<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { avx2(f) };
        }
    }
    f()
}

/// Σ aᵢbᵢ with eight running sums in a fixed order (a single running sum would be one long
/// dependency chain that cannot be vectorised).
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// Σ aᵢ with eight running sums in a fixed order.
#[inline(always)]
pub(crate) fn sum(a: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let ca = a.chunks_exact(8);
    let tail: f64 = ca.remainder().iter().sum();
    for x in ca {
        for l in 0..8 {
            acc[l] += x[l];
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}
