//! Statistics on nalgebra: Gaussians, PCA, Gaussian mixtures by EM, spread-favouring downsampling,
//! single-linkage groups for starting EM.
//!
//! Data sets are `DMatrix<f64>` with **one sample per row** (n × d), as in NumPy and scikit-learn.

pub mod cluster;
pub mod downsample;
pub mod gmm;
pub mod mvn;
pub mod pca;

pub use downsample::Downsampler;
pub use gmm::{Gmm, GmmInit, GmmParams};
pub use mvn::Gaussian;
pub use pca::Pca;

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
