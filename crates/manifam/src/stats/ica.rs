//! Independent axes of a point cloud (FastICA, Hyvärinen 1999): the linear map under which the
//! coordinates are as far from Gaussian as the fourth moment can tell.
//!
//! The points are whitened by their PCA, z = Λ^(−1/2) Qᵀ (θ − μ); an orthogonal W then maximises
//! Σₖ |kurtosis(wₖᵀz)| by the symmetric fixed-point iteration wₖ ← E[z (wₖᵀz)³] − 3wₖ,
//! W ← (WWᵀ)^(−1/2) W, from W = I, for a fixed number of rounds or until W stops moving. For a
//! rotated box the answer is the box's axes, which the PCA alone cannot find when the box's
//! sides are of similar length (their variances are then nearly equal). The result is
//! deterministic: no random start.

use super::Pca;
use nalgebra::DMatrix;

/// Rounds of the fixed-point iteration at most.
const ROUNDS: usize = 200;
/// W has converged when every |wₖ · wₖ(previous)| is within this of 1.
const TOLERANCE: f64 = 1e-9;

/// The map A = W Λ^(−1/2) Qᵀ of the module docs for the rows of `points` (n × d); `None` when
/// the points span fewer than d dimensions.
pub fn independent_axes(points: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let (n, d) = points.shape();
    let pca = Pca::fit(points).ok()?;
    let largest = pca.explained_variance.max();
    if n <= d || pca.explained_variance.min() <= 1e-12 * largest {
        return None;
    }
    let scale = DMatrix::from_diagonal(&pca.explained_variance.map(|v| 1.0 / v.sqrt()));
    let whiten = scale * &pca.components; // d × d, rows of Qᵀ scaled
    let centred = DMatrix::from_fn(n, d, |i, j| points[(i, j)] - pca.mean[j]);
    let z = centred * whiten.transpose(); // n × d
    let mut w = DMatrix::<f64>::identity(d, d);
    for _ in 0..ROUNDS {
        let y = &z * w.transpose(); // n × d: wₖᵀz per point
        let cubed = y.map(|v| v * v * v);
        // Row k: E[z (wₖᵀz)³] − 3 wₖ.
        let next = cubed.transpose() * &z / n as f64 - &w * 3.0;
        let next = symmetric_orthogonal(next)?;
        let moved = (0..d)
            .map(|k| (next.row(k).dot(&w.row(k)).abs() - 1.0).abs())
            .fold(0.0, f64::max);
        w = next;
        if moved < TOLERANCE {
            break;
        }
    }
    Some(w * whiten)
}

/// (M Mᵀ)^(−1/2) M: the orthogonal matrix closest to M.
fn symmetric_orthogonal(m: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let eig = (&m * m.transpose()).symmetric_eigen();
    if eig.eigenvalues.min() <= 0.0 {
        return None;
    }
    let inv_sqrt = DMatrix::from_diagonal(&eig.eigenvalues.map(|v| 1.0 / v.sqrt()));
    Some(&eig.eigenvectors * inv_sqrt * eig.eigenvectors.transpose() * m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_seed;
    use rand::Rng as _;

    /// Uniform points of a box with sides 1.0 and 0.9 (nearly equal variances), rotated by 0.5:
    /// the independent axes are the box's, up to order, sign and scale.
    #[test]
    fn finds_the_axes_of_a_rotated_box() {
        let (c, s) = (0.5_f64.cos(), 0.5_f64.sin());
        let mut rng = from_seed(4);
        let points = DMatrix::from_fn(4_000, 2, |_, _| rng.random::<f64>() - 0.5);
        let boxed = DMatrix::from_fn(points.nrows(), 2, |i, j| {
            let (a, b) = (points[(i, 0)], 0.9 * points[(i, 1)]);
            if j == 0 {
                c * a - s * b
            } else {
                s * a + c * b
            }
        });
        let a = independent_axes(&boxed).unwrap();
        for k in 0..2 {
            let row = a.row(k).normalize();
            let along = (row[0] * c + row[1] * s).abs();
            let across = (-row[0] * s + row[1] * c).abs();
            assert!(
                along.max(across) > 0.999,
                "axis {k}: {row} against the box's ({c}, {s})"
            );
        }
    }
}
