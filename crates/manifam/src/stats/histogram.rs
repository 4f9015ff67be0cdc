//! A flat-topped density on ℝᵈ: the product of one histogram per axis of a rotated frame.
//!
//! With A an invertible d × d matrix and c a centre, a point θ has the coordinates
//! u = A (θ − c), and p(θ) = |det A| Πₖ hₖ(uₖ), with hₖ a histogram density (piecewise constant,
//! zero outside its bins). So p is a density on ℝᵈ, and a draw (each uₖ from its hₖ,
//! θ = c + A⁻¹u) has exactly the density [`ProductHistogram::log_pdf`] computes. Uniform on a box
//! whose axes A's rows pick out, it is the ideal importance density for a box-shaped region,
//! where a Gaussian's density falls off towards the box's corners.

use crate::rng::Rng;
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;

/// One axis: equal-width bins from `low`, each with its probability.
#[derive(Debug, Clone, PartialEq)]
struct AxisHistogram {
    low: f64,
    width: f64,
    /// ln(probability / width) per bin.
    log_density: Vec<f64>,
    /// Running sum of the bin probabilities (the last is 1).
    cumulative: Vec<f64>,
}

impl AxisHistogram {
    /// `bins` equal bins over the values' range widened by `margin` times its span on each
    /// side, each bin's probability ∝ its count + `pseudo_count` (so no bin inside the range is
    /// empty).
    fn fit(values: &[f64], bins: usize, margin: f64, pseudo_count: f64) -> AxisHistogram {
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        // A degenerate axis (all values equal) still gets a tiny positive width.
        let span = (hi - lo).max(1e-9 * (1.0 + lo.abs()));
        let low = lo - margin * span;
        let width = span * (1.0 + 2.0 * margin) / bins as f64;
        let mut counts = vec![pseudo_count; bins];
        for v in values {
            let b = (((v - low) / width).floor() as usize).min(bins - 1);
            counts[b] += 1.0;
        }
        let total: f64 = counts.iter().sum();
        let mut acc = 0.0;
        let cumulative = counts
            .iter()
            .map(|c| {
                acc += c / total;
                acc
            })
            .collect();
        AxisHistogram {
            low,
            width,
            log_density: counts.iter().map(|c| (c / total / width).ln()).collect(),
            cumulative,
        }
    }

    fn log_pdf(&self, u: f64) -> f64 {
        let t = (u - self.low) / self.width;
        if !(t >= 0.0 && t < self.log_density.len() as f64) {
            return f64::NEG_INFINITY;
        }
        self.log_density[t as usize]
    }

    fn sample(&self, rng: &mut Rng) -> f64 {
        let p: f64 = rng.random();
        let last = self.cumulative.len() - 1;
        let b = self.cumulative.partition_point(|c| *c <= p).min(last);
        self.low + (b as f64 + rng.random::<f64>()) * self.width
    }
}

/// The product density of the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct ProductHistogram {
    centre: DVector<f64>,
    /// The map A to the histogram coordinates u = A (θ − c).
    map: DMatrix<f64>,
    inverse: DMatrix<f64>,
    /// ln |det A|, the Jacobian of θ ↦ u.
    log_det: f64,
    axes: Vec<AxisHistogram>,
}

impl ProductHistogram {
    /// Fits one histogram per coordinate of u = A (θ − c) to the points (rows of `points`,
    /// n ≥ 1), c their mean and A = `map` (invertible d × d; `None` when it is singular):
    /// `bins` bins per coordinate (≥ 1) over the points' range widened by `margin` times its
    /// span on each side, `pseudo_count` added to every bin.
    pub fn fit(
        points: &DMatrix<f64>,
        map: DMatrix<f64>,
        bins: usize,
        margin: f64,
        pseudo_count: f64,
    ) -> Option<ProductHistogram> {
        let (n, d) = points.shape();
        assert!(n >= 1 && bins >= 1, "a histogram needs points and bins");
        assert_eq!(map.shape(), (d, d), "the map must be d × d");
        let inverse = map.clone().try_inverse()?;
        let log_det = map.clone().lu().determinant().abs().ln();
        if !log_det.is_finite() {
            return None;
        }
        let centre = points.row_mean().transpose();
        let centred = DMatrix::from_fn(n, d, |i, j| points[(i, j)] - centre[j]);
        let u = centred * map.transpose(); // n × d: the coordinates u of every point
        let axes = (0..d)
            .map(|k| {
                let values: Vec<f64> = u.column(k).iter().copied().collect();
                AxisHistogram::fit(&values, bins, margin, pseudo_count)
            })
            .collect();
        Some(ProductHistogram {
            centre,
            map,
            inverse,
            log_det,
            axes,
        })
    }

    /// Dimension d.
    pub fn dim(&self) -> usize {
        self.centre.len()
    }

    /// ln p(θ) (−∞ outside the bins).
    pub fn log_pdf(&self, theta: &[f64]) -> f64 {
        let x = DVector::from_column_slice(theta) - &self.centre;
        let u = &self.map * x;
        let mut total = self.log_det;
        for (a, v) in self.axes.iter().zip(u.iter()) {
            total += a.log_pdf(*v);
            if total == f64::NEG_INFINITY {
                break;
            }
        }
        total
    }

    /// Mean of ln p over the rows of `points`: how well the product fits them (higher is closer).
    pub fn mean_log_pdf(&self, points: &DMatrix<f64>) -> f64 {
        let n = points.nrows();
        (0..n)
            .map(|i| {
                let theta: Vec<f64> = points.row(i).iter().copied().collect();
                self.log_pdf(&theta)
            })
            .sum::<f64>()
            / n as f64
    }

    /// One draw.
    pub fn sample(&self, rng: &mut Rng) -> Vec<f64> {
        let u = DVector::from_iterator(self.dim(), self.axes.iter().map(|a| a.sample(rng)));
        (&self.centre + &self.inverse * u).iter().copied().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_seed;

    /// Points spread evenly over [0, 2] × [0, 1].
    fn grid_points() -> DMatrix<f64> {
        let mut rows = Vec::new();
        for i in 0..200 {
            for j in 0..100 {
                rows.push(2.0 * (i as f64 + 0.5) / 200.0);
                rows.push((j as f64 + 0.5) / 100.0);
            }
        }
        DMatrix::from_row_slice(20_000, 2, &rows)
    }

    #[test]
    fn fitted_to_a_box_it_is_flat_on_the_box_and_integrates_to_one() {
        let p =
            ProductHistogram::fit(&grid_points(), DMatrix::identity(2, 2), 5, 0.01, 0.0).unwrap();
        // Flat inside: the density is 1 / area up to the margins and the grid's ±1 point per bin.
        for theta in [[1.0, 0.5], [0.05, 0.05], [1.95, 0.95]] {
            let inside = p.log_pdf(&theta).exp();
            assert!((inside - 0.5).abs() < 0.04, "{theta:?}: {inside}");
        }
        assert_eq!(p.log_pdf(&[3.0, 0.5]), f64::NEG_INFINITY);
        // Riemann sum over a fine grid covering the support.
        let h = 0.005;
        let mut total = 0.0;
        for i in -100..600 {
            for j in -100..300 {
                total += p.log_pdf(&[i as f64 * h, j as f64 * h]).exp() * h * h;
            }
        }
        assert!((total - 1.0).abs() < 0.01, "integral {total}");
    }

    #[test]
    fn draws_follow_the_density_in_a_rotated_frame() {
        let (c, s) = (0.6_f64.cos(), 0.6_f64.sin());
        let rows = DMatrix::from_row_slice(2, 2, &[c, s, -s, c]);
        let p = ProductHistogram::fit(&grid_points(), rows * 3.0, 8, 0.05, 0.5).unwrap();
        let mut rng = from_seed(3);
        let draws: Vec<Vec<f64>> = (0..4_000).map(|_| p.sample(&mut rng)).collect();
        assert!(draws.iter().all(|d| p.log_pdf(d).is_finite()));
        // The mean of 1/p over draws from p is the support's area: the product of each axis's
        // bin span, divided by the Jacobian |det A| = 9.
        let span: f64 = p
            .axes
            .iter()
            .map(|a| a.width * a.log_density.len() as f64)
            .product();
        let area = span / 9.0;
        let mean = draws.iter().map(|d| (-p.log_pdf(d)).exp()).sum::<f64>() / 4_000.0;
        assert!((mean / area - 1.0).abs() < 0.05, "{mean} against {area}");
    }
}
