//! The parts of the volume proposal fitted to step 1's successes (docs/method.md, "The success
//! volume").
//!
//! Step 1's successes are spread over every part of S that step 1 found, each part in about its
//! share of the volume, also where the model is thin. Each success goes to the model Gaussian
//! of highest wᵢ N(θ; μᵢ, Cᵢ) (the first on ties), or to a group of its own when that Gaussian's
//! Mahalanobis² exceeds the χ²_d 0.999 quantile (a part the model misses). A group of at least
//! [`MIN_GROUP`] successes then gets one part, chosen by how it would weigh held-out successes:
//! the group is split into even and odd positions, each candidate is fitted to the even ones,
//! and the one with the smallest mean of 1 / q over the odd ones wins (q the candidate mixed
//! 0.8 : 0.2 with the group's Gaussian widened by 2, as the final mixture backs every part up).
//! That mean is, up to the group's unknown volume, the relative second moment of the weights the
//! part would give, so the choice is the one the estimate's precision asks for. The candidates:
//! the group's own Gaussian (maximum likelihood) and the model Gaussian that claimed it (a model
//! fitted in m < d PCA directions can be too thin in the others, the group's own fit too narrow
//! where step 1's chains did not reach the region's edges), each widened by 1.5, 2, 3 or 4, and a product of
//! per-axis histograms ([`ProductHistogram`]) in Ω's axes, the group's principal axes or its
//! independent axes ([`independent_axes`]); the winner is refitted to the whole group.

use super::Part;
use crate::pipeline::initial::chi2_999;
use crate::stats::ica::independent_axes;
use crate::stats::{log_sum_exp, Gaussian, Pca, ProductHistogram};
use nalgebra::DMatrix;

/// Fewest successes of a group for a part of its own (half of them score the candidates).
pub const MIN_GROUP: usize = 20;
/// Factors on the group's Gaussian among the candidates.
const WIDENINGS: [f64; 4] = [1.5, 2.0, 3.0, 4.0];
/// Pseudo-count added to every bin of a histogram.
const PSEUDO_COUNT: f64 = 0.5;

/// The frames a product of histograms can take.
#[derive(Debug, Clone, Copy)]
enum Frame {
    /// Ω's coordinate axes.
    Axes,
    /// The points' principal axes.
    Principal,
    /// The points' independent axes.
    Independent,
}

impl Frame {
    /// The map θ − c ↦ u of this frame for `points`; `None` when it cannot be formed.
    fn map(self, points: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let d = points.ncols();
        match self {
            Frame::Axes => Some(DMatrix::identity(d, d)),
            Frame::Principal => Pca::fit(points).ok().map(|p| p.components),
            Frame::Independent => independent_axes(points),
        }
    }

    fn histogram(self, points: &DMatrix<f64>) -> Option<ProductHistogram> {
        let n = points.nrows();
        ProductHistogram::fit(points, self.map(points)?, bins(n), margin(n), PSEUDO_COUNT)
    }
}

/// Bins per axis of a histogram over `n` points: about 20 points per bin, 2 to 25 bins.
fn bins(n: usize) -> usize {
    ((n as f64 / 20.0).round() as usize).clamp(2, 25)
}

/// Margin on each side of a histogram's range over `n` points, as a share of the range: twice
/// the expected gap between the true edge and the outermost of n uniform points.
fn margin(n: usize) -> f64 {
    2.0 / n as f64
}

/// The parts of the module docs for the model's Gaussians (`fitted`, in Ω, with `weights`) and
/// step 1's `successes`, each with the number of successes of its group.
pub fn fit_parts(
    fitted: &[Gaussian],
    weights: &[f64],
    successes: &[Vec<f64>],
) -> Vec<(Part, usize)> {
    let mut out = Vec::new();
    // Group g < fitted.len() is claimed by model Gaussian g; the last is the unexplained one.
    for (g, rows) in groups(fitted, weights, successes).into_iter().enumerate() {
        let n = rows.len();
        if n < MIN_GROUP {
            continue;
        }
        let d = successes[rows[0]].len();
        let pick = |parity: Option<usize>| {
            let r: Vec<usize> = rows
                .iter()
                .enumerate()
                .filter(|(i, _)| parity.is_none_or(|p| i % 2 == p))
                .map(|(_, &j)| j)
                .collect();
            DMatrix::from_fn(r.len(), d, |i, k| successes[r[i]][k])
        };
        let all = pick(None);
        // The group's own Gaussian (it also backs up the candidates when scoring them).
        let Ok(reference) = Gaussian::fit(&all, 1e-9) else {
            continue;
        };
        let (train, test) = (pick(Some(0)), pick(Some(1)));
        let backup = reference.scaled(2.0);
        let score = |log_q: &dyn Fn(&[f64]) -> f64| {
            (0..test.nrows())
                .map(|i| {
                    let theta: Vec<f64> = test.row(i).iter().copied().collect();
                    let terms = [
                        0.8f64.ln() + log_q(&theta),
                        0.2f64.ln() + backup.log_pdf(&theta),
                    ];
                    (-log_sum_exp(&terms)).exp()
                })
                .sum::<f64>()
                / test.nrows() as f64
        };
        let mut best: Option<(Part, f64)> = None;
        let claiming = fitted.get(g);
        let mut consider = |part: Part, s: f64| {
            if best.as_ref().is_none_or(|(_, b)| s < *b) {
                best = Some((part, s));
            }
        };
        for w in WIDENINGS {
            let gauss = reference.scaled(w);
            let s = score(&|t| gauss.log_pdf(t));
            consider(Part::Gaussian(gauss), s);
            if let Some(m) = claiming {
                let gauss = m.scaled(w);
                let s = score(&|t| gauss.log_pdf(t));
                consider(Part::Gaussian(gauss), s);
            }
        }
        for frame in [Frame::Axes, Frame::Principal, Frame::Independent] {
            let Some(h) = frame.histogram(&train) else {
                continue;
            };
            let s = score(&|t| h.log_pdf(t));
            if let Some(full) = frame.histogram(&all) {
                consider(Part::Histogram(full), s);
            }
        }
        if let Some((part, _)) = best {
            out.push((part, n));
        }
    }
    out
}

/// Indices of the successes per group: one per model Gaussian, the last for the unexplained.
pub fn groups(fitted: &[Gaussian], weights: &[f64], successes: &[Vec<f64>]) -> Vec<Vec<usize>> {
    let mut claimed: Vec<Vec<usize>> = vec![Vec::new(); fitted.len() + 1];
    let Some(d) = fitted.first().map(Gaussian::dim) else {
        return claimed;
    };
    let far = chi2_999(d);
    for (j, theta) in successes.iter().enumerate() {
        let mut best = 0;
        let mut best_score = f64::NEG_INFINITY;
        for (i, (g, w)) in fitted.iter().zip(weights).enumerate() {
            let score = w.ln() + g.log_pdf(theta);
            if score > best_score {
                best = i;
                best_score = score;
            }
        }
        if fitted[best].mahalanobis_sq(theta) > far {
            best = fitted.len();
        }
        claimed[best].push(j);
    }
    claimed
}
