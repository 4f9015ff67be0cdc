//! Principal component analysis (§3.4.1): the eigen-decomposition of the (1/n) covariance of the
//! centred data, eigenvectors sorted by decreasing eigenvalue (nalgebra's `SymmetricEigen`
//! does not sort them), with a deterministic sign per eigenvector.
//!
//! With μ the mean of the rows θᵢ and C = (1/n) Σᵢ (θᵢ − μ)(θᵢ − μ)ᵀ = Q Λ Qᵀ, λ₁ ≥ … ≥ λ_d:
//! - the reduced coordinates are f(θ) = Q_redᵀ (θ − μ), Q_red the first m columns of Q;
//! - the lost coordinates are g(θ) = Q_lostᵀ (θ − μ), the other d − m;
//! - the lift is θ = μ + Q_red z, so `lift(project(θ, d)) = θ`;
//! - the explained fraction of the first m is (λ₁ + … + λ_m) / (λ₁ + … + λ_d).
//!
//! Each eigenvector's sign is chosen so that its coefficient of largest magnitude is positive
//! (the first such coefficient on ties), which makes the fit independent of the eigen-solver's sign
//! choices. Eigenvalues below zero from round-off are reported as 0. Equal eigenvalues keep
//! the solver's order (a stable sort), their eigenvectors are any basis of the eigenspace.
//!
//! ```
//! use manifam::stats::Pca;
//! use nalgebra::DMatrix;
//! // Points on the line y = 2x: one direction holds all the variance.
//! let data = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 2.0, 2.0, 4.0]);
//! let pca = Pca::fit(&data).unwrap();
//! assert!((pca.explained_fraction(1) - 1.0).abs() < 1e-12);
//! let z = pca.project(&data, 1);
//! assert!((pca.lift(&z) - &data).amax() < 1e-12);
//! ```

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rayon::prelude::*;

/// Index of the coefficient of largest magnitude (the first on ties).
fn largest(v: &[f64]) -> usize {
    let mut pivot = 0;
    for i in 1..v.len() {
        if v[i].abs() > v[pivot].abs() {
            pivot = i;
        }
    }
    pivot
}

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
        let (n, d) = data.shape();
        if n < 2 {
            return Err(Error::invalid(
                "data",
                format!("PCA needs at least 2 rows, got {n}"),
            ));
        }
        if d == 0 {
            return Err(Error::invalid("data", "PCA needs at least one column"));
        }
        if data.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid("data", "data has a NaN or infinite entry"));
        }
        let mean = DVector::from_iterator(
            d,
            data.column_iter()
                .map(|c| crate::stats::sum(c.as_slice()) / n as f64),
        );
        // Column-major data: each dimension is contiguous over points. Chunks of points are
        // centred into a small buffer and give partial sums of the lower triangle of Σ (x−μ)(x−μ)ᵀ,
        // added in chunk order (independent of the thread count).
        const CHUNK: usize = 512;
        let all = data.as_slice();
        let tri = d * (d + 1) / 2;
        let partial: Vec<Vec<f64>> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ci| {
                let (s, len) = (ci * CHUNK, CHUNK.min(n - ci * CHUNK));
                let mut c = vec![0.0; d * len];
                let mut acc = vec![0.0; tri];
                crate::stats::vectorised(
                    #[inline(always)]
                    || {
                        for j in 0..d {
                            for (cv, &x) in c[j * len..(j + 1) * len]
                                .iter_mut()
                                .zip(&all[j * n + s..j * n + s + len])
                            {
                                *cv = x - mean[j];
                            }
                        }
                        let mut t = 0;
                        for a in 0..d {
                            for b in 0..=a {
                                acc[t] = crate::stats::dot(
                                    &c[a * len..(a + 1) * len],
                                    &c[b * len..(b + 1) * len],
                                );
                                t += 1;
                            }
                        }
                    },
                );
                acc
            })
            .collect();
        let mut tot = vec![0.0; tri];
        for p in &partial {
            for (t, v) in tot.iter_mut().zip(p) {
                *t += v;
            }
        }
        let mut cov = DMatrix::zeros(d, d);
        let mut t = 0;
        for a in 0..d {
            for b in 0..=a {
                cov[(a, b)] = tot[t] / n as f64;
                cov[(b, a)] = cov[(a, b)];
                t += 1;
            }
        }
        let eig = SymmetricEigen::try_new(cov, f64::EPSILON, 0).ok_or_else(|| {
            Error::numerical(
                "Pca::fit",
                "the symmetric eigen-solver did not converge: rescale the data",
            )
        })?;
        let mut order: Vec<usize> = (0..d).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let mut components = DMatrix::zeros(d, d);
        let mut explained_variance = DVector::zeros(d);
        for (row, &src) in order.iter().enumerate() {
            let v = eig.eigenvectors.column(src);
            let mut pivot = 0;
            for i in 1..d {
                if v[i].abs() > v[pivot].abs() {
                    pivot = i;
                }
            }
            let sign = if v[pivot] < 0.0 { -1.0 } else { 1.0 };
            for i in 0..d {
                components[(row, i)] = sign * v[i];
            }
            explained_variance[row] = eig.eigenvalues[src].max(0.0);
        }
        Ok(Pca {
            mean,
            components,
            explained_variance,
        })
    }
    /// A basis that starts with given directions: rows `leading` (g × d, orthonormal, g ≤ d)
    /// come first, in their order, then the principal components of the data within their
    /// orthogonal complement, by decreasing variance. `explained_variance` holds the data's
    /// variance along every row (so it is decreasing only after the first g). Any m ≥ g then
    /// keeps the leading directions, whatever their variance: the pipeline puts the directions
    /// that separate groups of successes there, which plain PCA ranks last when they have little
    /// variance. Signs follow the rule of [`Pca::fit`]. Panics if `leading` has the wrong width
    /// or is not orthonormal (1e-8).
    pub fn fit_leading(data: &DMatrix<f64>, leading: &DMatrix<f64>) -> Result<Pca> {
        let full = Pca::fit(data)?;
        let d = full.dim();
        let g = leading.nrows();
        assert!(
            leading.ncols() == d && g <= d,
            "leading directions are {}×{}, expected g×{d} with g ≤ {d}",
            g,
            leading.ncols()
        );
        assert!(
            (leading * leading.transpose() - DMatrix::<f64>::identity(g, g)).amax() < 1e-8,
            "leading directions must be orthonormal rows"
        );
        if g == 0 {
            return Ok(full);
        }
        // The covariance from the full fit, C = Qᵀ Λ Q.
        let q = &full.components;
        let cov = q.transpose() * DMatrix::from_diagonal(&full.explained_variance) * q;
        // P C P − c·GᵀG: the leading span gets eigenvalue −c, below every eigenvalue (≥ 0) of the
        // complement, so the top d − g eigenvectors span the complement exactly, even when
        // the data have no variance in some of its directions.
        let p = DMatrix::<f64>::identity(d, d) - leading.transpose() * leading;
        let c = cov.trace() + 1.0;
        let mut a = &p * &cov * &p - leading.transpose() * leading * c;
        a = (&a + a.transpose()) * 0.5;
        let eig = SymmetricEigen::try_new(a, f64::EPSILON, 0).ok_or_else(|| {
            Error::numerical(
                "Pca::fit_leading",
                "the symmetric eigen-solver did not converge: rescale the data",
            )
        })?;
        let mut order: Vec<usize> = (0..d).collect();
        order.sort_by(|&x, &y| eig.eigenvalues[y].total_cmp(&eig.eigenvalues[x]));
        let mut components = DMatrix::zeros(d, d);
        let mut explained_variance = DVector::zeros(d);
        let rows = (0..g).map(|i| leading.row(i).transpose()).chain(
            order
                .iter()
                .take(d - g)
                .map(|&i| eig.eigenvectors.column(i).into_owned()),
        );
        for (row, v) in rows.enumerate() {
            let sign = if v[largest(v.as_slice())] < 0.0 {
                -1.0
            } else {
                1.0
            };
            for i in 0..d {
                components[(row, i)] = sign * v[i];
            }
            explained_variance[row] = (v.transpose() * &cov * &v)[(0, 0)].max(0.0);
        }
        Ok(Pca {
            mean: full.mean,
            components,
            explained_variance,
        })
    }
    /// Dimension d of the original space.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }
    /// The first m components as rows (m × d): Q_redᵀ of §3.5.1.
    pub fn reduced(&self, m: usize) -> DMatrix<f64> {
        assert!(
            m <= self.dim(),
            "m = {m} exceeds the dimension {}",
            self.dim()
        );
        self.components.rows(0, m).into_owned()
    }
    /// The remaining d − m components as rows: Q_lostᵀ of §3.5.1.
    pub fn lost(&self, m: usize) -> DMatrix<f64> {
        assert!(
            m <= self.dim(),
            "m = {m} exceeds the dimension {}",
            self.dim()
        );
        self.components.rows(m, self.dim() - m).into_owned()
    }
    fn centre(&self, data: &DMatrix<f64>) -> DMatrix<f64> {
        assert_eq!(
            data.ncols(),
            self.dim(),
            "data has {} columns but the PCA has dimension {}",
            data.ncols(),
            self.dim()
        );
        let mut centred = data.clone();
        for (j, mut col) in centred.column_iter_mut().enumerate() {
            col.add_scalar_mut(-self.mean[j]);
        }
        centred
    }
    /// Projects rows of `data` (n × d) onto the first m components: f(θ*) = Q_redᵀ (θ − μ), n × m.
    pub fn project(&self, data: &DMatrix<f64>, m: usize) -> DMatrix<f64> {
        assert!(
            m <= self.dim(),
            "m = {m} exceeds the dimension {}",
            self.dim()
        );
        self.centre(data) * self.components.rows(0, m).transpose()
    }
    /// Projects onto the lost components: g(θ*) = Q_lostᵀ (θ − μ), n × (d − m).
    pub fn project_lost(&self, data: &DMatrix<f64>, m: usize) -> DMatrix<f64> {
        assert!(
            m <= self.dim(),
            "m = {m} exceeds the dimension {}",
            self.dim()
        );
        self.centre(data) * self.components.rows(m, self.dim() - m).transpose()
    }
    /// Lifts rows of `z` (n × m) back to Ω: θ = μ + Q_red z.
    pub fn lift(&self, z: &DMatrix<f64>) -> DMatrix<f64> {
        let m = z.ncols();
        assert!(
            m <= self.dim(),
            "z has {m} columns, more than the dimension {}",
            self.dim()
        );
        let mut out = z * self.components.rows(0, m);
        for (j, mut col) in out.column_iter_mut().enumerate() {
            col.add_scalar_mut(self.mean[j]);
        }
        out
    }
    /// Fraction of the total variance held by the first m components.
    /// Data with zero variance hold all of it in any m ≥ 0 components: the result is then 1.
    pub fn explained_fraction(&self, m: usize) -> f64 {
        assert!(
            m <= self.dim(),
            "m = {m} exceeds the dimension {}",
            self.dim()
        );
        let total = self.explained_variance.sum();
        if total <= 0.0 {
            return 1.0;
        }
        (self.explained_variance.rows(0, m).sum() / total).min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::Gaussian;
    use approx::assert_relative_eq;

    /// A rotation of ℝ³ by an angle about a fixed axis (Rodrigues' formula).
    fn rotation() -> DMatrix<f64> {
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let k = [1.0 / 3f64.sqrt(); 3];
        let kx = DMatrix::from_row_slice(
            3,
            3,
            &[0.0, -k[2], k[1], k[2], 0.0, -k[0], -k[1], k[0], 0.0],
        );
        DMatrix::identity(3, 3) + &kx * s + &kx * &kx * (1.0 - c)
    }

    #[test]
    fn recovers_a_known_spectrum() {
        // Population covariance R diag(9, 4, 1) Rᵀ: eigenvalues 9, 4, 1 and eigenvectors R's columns.
        let r = rotation();
        let cov =
            &r * DMatrix::from_diagonal(&DVector::from_vec(vec![9.0, 4.0, 1.0])) * r.transpose();
        let cov = (&cov + cov.transpose()) * 0.5;
        let g = Gaussian::new(DVector::from_vec(vec![1.0, 2.0, 3.0]), cov).unwrap();
        let n = 100_000;
        let data = g.sample_n(n, 1.0, &mut crate::rng::from_seed(5));
        let pca = Pca::fit(&data).unwrap();
        // Sample eigenvalues have relative standard error sqrt(2/n) ≈ 0.0045.
        for (i, want) in [9.0, 4.0, 1.0].into_iter().enumerate() {
            assert_relative_eq!(pca.explained_variance[i], want, max_relative = 0.03);
            let v = pca.components.row(i).transpose();
            let cos = (v.dot(&r.column(i))).abs();
            assert_relative_eq!(cos, 1.0, epsilon = 0.01);
        }
        assert_relative_eq!(pca.explained_fraction(1), 9.0 / 14.0, epsilon = 0.01);
        assert_relative_eq!(pca.explained_fraction(3), 1.0, epsilon = 1e-12);
        assert_relative_eq!(pca.explained_fraction(0), 0.0);
    }

    #[test]
    fn eigenvalues_match_the_sample_covariance_exactly() {
        let data = DMatrix::from_fn(50, 4, |i, j| {
            ((i * 7 + j * 3) % 11) as f64 + 0.1 * (i as f64).sin() * j as f64
        });
        let pca = Pca::fit(&data).unwrap();
        let sample = Gaussian::fit(&data, 0.0).unwrap();
        // Q Λ Qᵀ reproduces the covariance; components are orthonormal.
        let q = pca.components.transpose();
        let rebuilt = &q * DMatrix::from_diagonal(&pca.explained_variance) * q.transpose();
        assert_relative_eq!(rebuilt, sample.cov().clone(), epsilon = 1e-10);
        assert_relative_eq!(
            &pca.components * &q,
            DMatrix::identity(4, 4),
            epsilon = 1e-12
        );
        for i in 1..4 {
            assert!(pca.explained_variance[i - 1] >= pca.explained_variance[i]);
        }
        for i in 0..4 {
            let row = pca.components.row(i);
            let big = row
                .iter()
                .copied()
                .fold(0.0f64, |a, v| if v.abs() > a.abs() { v } else { a });
            assert!(
                big > 0.0,
                "row {i}'s largest coefficient should be positive"
            );
        }
    }

    #[test]
    fn sign_is_deterministic_under_data_negation() {
        // Negating the data keeps the covariance, so the fitted components must be identical.
        let data = DMatrix::from_fn(40, 3, |i, j| ((i * (j + 2)) % 13) as f64 * (1.0 + j as f64));
        let a = Pca::fit(&data).unwrap();
        let b = Pca::fit(&(-&data)).unwrap();
        assert_relative_eq!(a.components, b.components, epsilon = 1e-10);
    }

    #[test]
    fn project_lift_and_lost_are_consistent() {
        let data = DMatrix::from_fn(30, 4, |i, j| {
            ((i * 5 + j * j) % 7) as f64 - 0.3 * j as f64 + (i as f64 * 0.1).cos()
        });
        let pca = Pca::fit(&data).unwrap();
        let full = pca.project(&data, 4);
        assert_relative_eq!(pca.lift(&full), data.clone(), epsilon = 1e-10);
        let z = pca.project(&data, 2);
        let g = pca.project_lost(&data, 2);
        assert_eq!(z.shape(), (30, 2));
        assert_eq!(g.shape(), (30, 2));
        // Reduced and lost coordinates together give the full rotation.
        assert_relative_eq!(
            z.columns(0, 2).into_owned(),
            full.columns(0, 2).into_owned(),
            epsilon = 1e-12
        );
        assert_relative_eq!(g, full.columns(2, 2).into_owned(), epsilon = 1e-12);
        // Projected coordinates are centred, uncorrelated, with the eigenvalues as variances.
        let cov = Gaussian::fit(&full, 0.0).unwrap();
        for i in 0..4 {
            assert_relative_eq!(cov.mean()[i], 0.0, epsilon = 1e-10);
            assert_relative_eq!(
                cov.cov()[(i, i)],
                pca.explained_variance[i],
                epsilon = 1e-10
            );
        }
        assert_relative_eq!(cov.cov()[(0, 1)], 0.0, epsilon = 1e-10);
        assert_eq!(pca.reduced(3).shape(), (3, 4));
        assert_eq!(pca.lost(3).shape(), (1, 4));
    }

    #[test]
    fn rejects_too_few_rows_and_nan() {
        assert!(Pca::fit(&DMatrix::zeros(1, 3)).is_err());
        let mut data = DMatrix::zeros(3, 2);
        data[(1, 1)] = f64::NAN;
        assert!(Pca::fit(&data).is_err());
    }

    #[test]
    fn leading_directions_come_first_and_the_rest_is_pca_of_the_complement() {
        // Variances 9, 4, 1 along R's columns; lead with the least-variance direction.
        let r = rotation();
        let cov =
            &r * DMatrix::from_diagonal(&DVector::from_vec(vec![9.0, 4.0, 1.0])) * r.transpose();
        let g = Gaussian::new(DVector::zeros(3), (&cov + cov.transpose()) * 0.5).unwrap();
        let data = g.sample_n(50_000, 1.0, &mut crate::rng::from_seed(8));
        let lead = DMatrix::from_row_slice(1, 3, r.column(2).as_slice());
        let pca = Pca::fit_leading(&data, &lead).unwrap();
        assert_relative_eq!(
            &pca.components * pca.components.transpose(),
            DMatrix::identity(3, 3),
            epsilon = 1e-10
        );
        assert_relative_eq!(
            pca.components.row(0).dot(&lead.row(0)).abs(),
            1.0,
            epsilon = 1e-12
        );
        // The complement's components are the other two axes, by decreasing variance.
        assert_relative_eq!(
            pca.components.row(1).transpose().dot(&r.column(0)).abs(),
            1.0,
            epsilon = 0.01
        );
        assert_relative_eq!(
            pca.components.row(2).transpose().dot(&r.column(1)).abs(),
            1.0,
            epsilon = 0.01
        );
        for (i, want) in [1.0, 9.0, 4.0].into_iter().enumerate() {
            assert_relative_eq!(pca.explained_variance[i], want, max_relative = 0.03);
        }
        // Projection and lift still invert each other; no leading direction is plain PCA.
        assert_relative_eq!(
            pca.lift(&pca.project(&data, 3)),
            data.clone(),
            epsilon = 1e-10
        );
        assert_eq!(
            Pca::fit_leading(&data, &DMatrix::zeros(0, 3)).unwrap(),
            Pca::fit(&data).unwrap()
        );
    }

    #[test]
    fn constant_data_explains_everything() {
        let pca = Pca::fit(&DMatrix::from_element(5, 2, 3.0)).unwrap();
        assert_relative_eq!(pca.explained_fraction(0), 1.0);
        assert_relative_eq!(pca.explained_variance.amax(), 0.0);
    }
}
