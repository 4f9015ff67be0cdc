//! Multivariate normal N(μ, Σ): fit, log-density, Mahalanobis distance, sampling by Cholesky,
//! with a covariance scale (the relaxed N(μ, sΣ) of §3.3, the reduced N(μ, rΣ) of §3.4.3).
//!
//! With the lower Cholesky factor Σ = L Lᵀ:
//! - the squared Mahalanobis distance is (x − μ)ᵀ Σ⁻¹ (x − μ) = ‖y‖² where L y = x − μ;
//! - log N(x; μ, Σ) = −½ (d ln 2π + ‖y‖²) − Σⱼ ln Lⱼⱼ;
//! - a draw from N(μ, sΣ) is μ + √s · L z with z ~ N(0, I) (`rand_distr::StandardNormal`, drawn
//!   in coordinate order, so a draw is deterministic per generator).
//!
//! The maximum-likelihood fit divides by n (as `numpy.cov(bias=True)` and scikit-learn do):
//! μ = (1/n) Σᵢ xᵢ, Σ = (1/n) Σᵢ (xᵢ − μ)(xᵢ − μ)ᵀ + reg · I.
//!
//! ```
//! use manifam::stats::Gaussian;
//! use nalgebra::{DMatrix, DVector};
//! let g = Gaussian::new(DVector::from_vec(vec![1.0, 2.0]), DMatrix::from_diagonal_element(2, 2, 4.0)).unwrap();
//! assert!((g.mahalanobis_sq(&[3.0, 2.0]) - 1.0).abs() < 1e-12);
//! let mut rng = manifam::rng::from_seed(7);
//! let draws = g.sample_n(1000, 0.25, &mut rng); // N(μ, Σ/4)
//! assert_eq!(draws.shape(), (1000, 2));
//! ```

use crate::error::{Error, Result};
use nalgebra::{Cholesky, DMatrix, DVector};
use rand::Rng as _;
use rand_distr::StandardNormal;

/// ln(2π).
pub(crate) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// A multivariate normal distribution with its Cholesky factor cached.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    /// Lower Cholesky factor L of `cov` (cov = L Lᵀ).
    chol: DMatrix<f64>,
}

/// The lower Cholesky factor of `cov`, or `None` when `cov` is not positive definite.
pub(crate) fn cholesky_lower(cov: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    if cov.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let l = Cholesky::new(cov.clone())?.unpack();
    // nalgebra accepts a zero pivot only if it does not divide by it; a zero diagonal is singular.
    if l.diagonal().iter().any(|&v| v <= 0.0 || !v.is_finite()) {
        return None;
    }
    Some(l)
}

/// The maximum-likelihood covariance (divided by n) of the rows of `data` (n × d); zeros for
/// fewer than 2 rows.
pub(crate) fn ml_covariance(data: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, d) = data.shape();
    if n < 2 {
        return DMatrix::zeros(d, d);
    }
    let mean = data.row_mean();
    let mut centred = data.clone();
    for (j, mut col) in centred.column_iter_mut().enumerate() {
        col.add_scalar_mut(-mean[j]);
    }
    centred.tr_mul(&centred) / n as f64
}

impl Gaussian {
    /// N(mean, cov); errors if cov is not symmetric positive definite or shapes disagree.
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Result<Self> {
        let d = mean.len();
        if d == 0 {
            return Err(Error::invalid(
                "mean",
                "a Gaussian needs dimension at least 1",
            ));
        }
        if cov.shape() != (d, d) {
            return Err(Error::invalid(
                "cov",
                format!(
                    "covariance is {}×{} but the mean has length {d}: pass a {d}×{d} matrix",
                    cov.nrows(),
                    cov.ncols()
                ),
            ));
        }
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "mean",
                "the mean has a NaN or infinite entry",
            ));
        }
        let scale = cov.amax().max(f64::MIN_POSITIVE);
        for i in 0..d {
            for j in 0..i {
                if (cov[(i, j)] - cov[(j, i)]).abs() > 1e-9 * scale {
                    return Err(Error::invalid(
                        "cov",
                        format!("covariance is not symmetric at ({i}, {j}): symmetrise it, e.g. (Σ + Σᵀ)/2"),
                    ));
                }
            }
        }
        let chol = cholesky_lower(&cov).ok_or_else(|| {
            Error::numerical(
                "Gaussian::new",
                "covariance is not positive definite: add a small regulariser to its diagonal",
            )
        })?;
        Ok(Gaussian { mean, cov, chol })
    }

    /// Builds from parts already checked by the caller (`chol` is the lower factor of `cov`).
    pub(crate) fn from_parts(mean: DVector<f64>, cov: DMatrix<f64>, chol: DMatrix<f64>) -> Self {
        debug_assert_eq!(cov.shape(), chol.shape());
        Gaussian { mean, cov, chol }
    }

    /// Maximum-likelihood fit (covariance divided by n) to the rows of `data`, with `reg` added
    /// to the diagonal. Errors on fewer than 2 rows.
    pub fn fit(data: &DMatrix<f64>, reg: f64) -> Result<Self> {
        let (n, d) = data.shape();
        if n < 2 {
            return Err(Error::invalid(
                "data",
                format!("fitting a Gaussian needs at least 2 rows, got {n}"),
            ));
        }
        if d == 0 {
            return Err(Error::invalid("data", "data has no columns"));
        }
        if !(reg >= 0.0 && reg.is_finite()) {
            return Err(Error::invalid(
                "reg",
                format!("regulariser must be finite and ≥ 0, got {reg}"),
            ));
        }
        if data.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid("data", "data has a NaN or infinite entry"));
        }
        let mean = data.row_mean().transpose();
        let mut cov = ml_covariance(data);
        cov.fill_lower_triangle_with_upper_triangle();
        for i in 0..d {
            cov[(i, i)] += reg;
        }
        let chol = cholesky_lower(&cov).ok_or_else(|| {
            Error::numerical(
                "Gaussian::fit",
                format!("the sample covariance is singular (the {n} rows span fewer than {d} dimensions): raise reg above {reg}"),
            )
        })?;
        Ok(Gaussian { mean, cov, chol })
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
    /// Σⱼ ln Lⱼⱼ = ½ ln det Σ.
    pub(crate) fn half_log_det(&self) -> f64 {
        self.chol.diagonal().iter().map(|v| v.ln()).sum()
    }
    /// (x − μ)ᵀ Σ⁻¹ (x − μ).
    pub fn mahalanobis_sq(&self, x: &[f64]) -> f64 {
        let d = self.dim();
        assert_eq!(
            x.len(),
            d,
            "point has length {} but the Gaussian has dimension {d}",
            x.len()
        );
        // Forward substitution L y = x − μ, without allocating a matrix.
        let mut y = vec![0.0; d];
        let mut acc = 0.0;
        for i in 0..d {
            let mut s = x[i] - self.mean[i];
            for (j, yj) in y.iter().enumerate().take(i) {
                s -= self.chol[(i, j)] * yj;
            }
            y[i] = s / self.chol[(i, i)];
            acc += y[i] * y[i];
        }
        acc
    }
    /// log N(x; μ, Σ).
    pub fn log_pdf(&self, x: &[f64]) -> f64 {
        -0.5 * (self.dim() as f64 * LN_2PI + self.mahalanobis_sq(x)) - self.half_log_det()
    }
    /// N(μ, scale · Σ) (scale > 0).
    pub fn scaled(&self, scale: f64) -> Gaussian {
        assert!(
            scale > 0.0 && scale.is_finite(),
            "covariance scale must be finite and > 0, got {scale}"
        );
        Gaussian {
            mean: self.mean.clone(),
            cov: &self.cov * scale,
            chol: &self.chol * scale.sqrt(),
        }
    }
    /// One draw from N(μ, scale · Σ).
    pub fn sample(&self, scale: f64, rng: &mut crate::rng::Rng) -> DVector<f64> {
        assert!(
            scale > 0.0 && scale.is_finite(),
            "covariance scale must be finite and > 0, got {scale}"
        );
        let d = self.dim();
        let z = DVector::from_fn(d, |_, _| rng.sample::<f64, _>(StandardNormal));
        let mut x = self.mean.clone();
        // x = μ + √s L z; L is lower triangular, so only j ≤ i contributes.
        let s = scale.sqrt();
        for i in 0..d {
            let mut acc = 0.0;
            for j in 0..=i {
                acc += self.chol[(i, j)] * z[j];
            }
            x[i] += s * acc;
        }
        x
    }
    /// `n` draws from N(μ, scale · Σ), one per row.
    pub fn sample_n(&self, n: usize, scale: f64, rng: &mut crate::rng::Rng) -> DMatrix<f64> {
        assert!(
            scale > 0.0 && scale.is_finite(),
            "covariance scale must be finite and > 0, got {scale}"
        );
        let d = self.dim();
        // z is d × n, one draw per column, filled column by column: row r of the result uses the
        // r-th group of d normals, the same as n calls of `sample`.
        let z = DMatrix::from_fn(d, n, |_, _| rng.sample::<f64, _>(StandardNormal));
        let lz = (&self.chol * scale.sqrt()) * z;
        let mut out = lz.transpose();
        for (j, mut col) in out.column_iter_mut().enumerate() {
            col.add_scalar_mut(self.mean[j]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn example() -> Gaussian {
        let mean = DVector::from_vec(vec![1.0, -2.0, 0.5]);
        let cov = DMatrix::from_row_slice(3, 3, &[4.0, 1.2, -0.8, 1.2, 2.0, 0.3, -0.8, 0.3, 1.0]);
        Gaussian::new(mean, cov).unwrap()
    }

    #[test]
    fn cholesky_reconstructs_cov() {
        let g = example();
        let l = g.chol();
        assert_relative_eq!(l * l.transpose(), g.cov().clone(), epsilon = 1e-12);
        assert_relative_eq!(l[(0, 1)], 0.0);
    }

    #[test]
    fn log_pdf_matches_explicit_formula() {
        let g = example();
        let x = [0.3, -1.0, 2.0];
        let diff = DVector::from_row_slice(&x) - g.mean();
        let inv = g.cov().clone().try_inverse().unwrap();
        let maha = (diff.transpose() * &inv * &diff)[0];
        assert_relative_eq!(g.mahalanobis_sq(&x), maha, max_relative = 1e-12);
        let expected =
            -0.5 * (3.0 * (2.0 * std::f64::consts::PI).ln() + g.cov().determinant().ln() + maha);
        assert_relative_eq!(g.log_pdf(&x), expected, max_relative = 1e-12);
    }

    #[test]
    fn standard_normal_density_at_zero() {
        let g = Gaussian::new(DVector::zeros(2), DMatrix::identity(2, 2)).unwrap();
        assert_relative_eq!(
            g.log_pdf(&[0.0, 0.0]),
            -(2.0 * std::f64::consts::PI).ln(),
            max_relative = 1e-14
        );
    }

    #[test]
    fn rejects_bad_covariances() {
        let m = DVector::zeros(2);
        assert!(Gaussian::new(m.clone(), DMatrix::identity(3, 3)).is_err());
        assert!(Gaussian::new(
            m.clone(),
            DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.4, 1.0])
        )
        .is_err());
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(matches!(
            Gaussian::new(m.clone(), singular),
            Err(Error::Numerical { .. })
        ));
        let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(matches!(
            Gaussian::new(m, indefinite),
            Err(Error::Numerical { .. })
        ));
    }

    #[test]
    fn fit_is_the_biased_sample_covariance() {
        // Four points with known mean (1, 2) and covariance: x ∈ {0, 2}, y = x + {±1}.
        let data = DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 2.0, 4.0]);
        let g = Gaussian::fit(&data, 0.0).unwrap();
        assert_relative_eq!(
            g.mean().clone(),
            DVector::from_vec(vec![1.0, 2.0]),
            epsilon = 1e-15
        );
        let expected = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 2.0]);
        assert_relative_eq!(g.cov().clone(), expected, epsilon = 1e-15);
        let reg = Gaussian::fit(&data, 0.5).unwrap();
        assert_relative_eq!(reg.cov()[(0, 0)], 1.5, epsilon = 1e-15);
        assert_relative_eq!(reg.cov()[(0, 1)], 1.0, epsilon = 1e-15);
        assert!(Gaussian::fit(&DMatrix::zeros(1, 2), 0.0).is_err());
        // Collinear points: singular without a regulariser.
        let line = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 1.0, 2.0, 2.0]);
        assert!(matches!(
            Gaussian::fit(&line, 0.0),
            Err(Error::Numerical { .. })
        ));
        assert!(Gaussian::fit(&line, 1e-6).is_ok());
    }

    #[test]
    fn samples_have_the_scaled_moments() {
        let g = example();
        let mut rng = crate::rng::from_seed(11);
        let n = 200_000;
        let scale = 0.3;
        let draws = g.sample_n(n, scale, &mut rng);
        let fitted = Gaussian::fit(&draws, 0.0).unwrap();
        // Standard error of a mean is sqrt(var / n) ≈ 0.0025 here; of a covariance about twice that.
        for i in 0..3 {
            assert_relative_eq!(fitted.mean()[i], g.mean()[i], epsilon = 0.015);
            for j in 0..3 {
                assert_relative_eq!(
                    fitted.cov()[(i, j)],
                    scale * g.cov()[(i, j)],
                    epsilon = 0.02
                );
            }
        }
    }

    #[test]
    fn sample_n_matches_repeated_sample_and_is_deterministic() {
        let g = example();
        let many = g.sample_n(5, 2.0, &mut crate::rng::from_seed(3));
        let mut rng = crate::rng::from_seed(3);
        for r in 0..5 {
            let one = g.sample(2.0, &mut rng);
            for c in 0..3 {
                assert_relative_eq!(many[(r, c)], one[c], max_relative = 1e-12);
            }
        }
        let again = g.sample_n(5, 2.0, &mut crate::rng::from_seed(3));
        assert!(many
            .iter()
            .zip(again.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn scaled_scales_cov_and_factor() {
        let g = example();
        let s = g.scaled(0.25);
        assert_relative_eq!(s.cov().clone(), g.cov() * 0.25, epsilon = 1e-15);
        assert_relative_eq!(
            s.chol() * s.chol().transpose(),
            s.cov().clone(),
            epsilon = 1e-12
        );
        // Mahalanobis distance under sΣ is the distance under Σ divided by s.
        let x = [2.0, 0.0, 0.0];
        assert_relative_eq!(
            s.mahalanobis_sq(&x),
            g.mahalanobis_sq(&x) / 0.25,
            max_relative = 1e-12
        );
    }
}
