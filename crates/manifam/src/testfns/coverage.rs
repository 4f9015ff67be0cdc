//! How much of a known success region a model's samples reach, and what an oracle reaches.
//!
//! **Coverage** of N model samples: draw N exact points E uniformly from the true region and an
//! independent exact sample F of the same size; δ = median over e ∈ E of the distance from e to
//! its nearest point of F. Coverage is the fraction of E whose nearest *successful* model sample
//! lies within δ, divided by 0.5, the fraction F itself reaches at that δ: F scores exactly 1,
//! another exact sample ≈ 1. δ is calibrated per task and N by F; a sampler that reaches only a
//! slice of each mode, or puts too little density somewhere, scores less, while its mode shares
//! can still be right. (A δ of twice the median, first used, let exact and badly broken samplers
//! alike score ≈ 1 in 12–16 dimensions: [`coverage_at`] with `delta_scale` = 2.)
//!
//! The **oracle** is a full-covariance mixture with k = 7 fitted to 5 000 exact samples of the
//! region, its covariances scaled by the one r that brings its samples to the success target.

use super::KnownAnswer;
use crate::error::Result;
use crate::rng::{from_seed, Rng};
use crate::stats::{Gmm, GmmParams};
use nalgebra::DMatrix;
use rayon::prelude::*;

/// For each row of `points`, the Euclidean distance to its nearest row of `among` (∞ when
/// `among` is empty).
pub fn nearest_distances(points: &DMatrix<f64>, among: &DMatrix<f64>) -> Vec<f64> {
    assert_eq!(points.ncols(), among.ncols(), "dimensions differ");
    let d = points.ncols();
    // Row-major copies: each distance reads two contiguous rows.
    let rows = |m: &DMatrix<f64>| -> Vec<f64> {
        let mut v = Vec::with_capacity(m.nrows() * d);
        for i in 0..m.nrows() {
            v.extend(m.row(i).iter());
        }
        v
    };
    let (p, a) = (rows(points), rows(among));
    p.par_chunks(d.max(1))
        .map(|x| {
            a.chunks(d.max(1))
                .map(|y| x.iter().zip(y).map(|(u, v)| (u - v) * (u - v)).sum::<f64>())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Coverage (module docs) of `samples` (rows, N × d) whose outcomes are `successes`; the exact
/// points come from `seed`.
pub fn coverage(
    task: &dyn KnownAnswer,
    samples: &DMatrix<f64>,
    successes: &[bool],
    seed: u64,
) -> f64 {
    coverage_at(task, samples, successes, seed, 1.0) / 0.5
}

/// The fraction of the exact points E within δ = `delta_scale` × the median nearest-neighbour
/// distance (E to F) of a successful sample. [`coverage`] is this at `delta_scale` = 1, divided
/// by the 0.5 that F itself scores there; `delta_scale` = 2 is the wider δ first used, under
/// which an exact sampler scores ≈ 1 and so do badly broken models in 12–16 dimensions
/// (docs/method.md).
pub fn coverage_at(
    task: &dyn KnownAnswer,
    samples: &DMatrix<f64>,
    successes: &[bool],
    seed: u64,
    delta_scale: f64,
) -> f64 {
    assert_eq!(samples.nrows(), successes.len(), "one outcome per sample");
    let n = samples.nrows();
    if n == 0 {
        return 0.0;
    }
    let mut rng = from_seed(seed);
    let exact = task.sample_region(n, &mut rng);
    let independent = task.sample_region(n, &mut rng);
    let delta = median(nearest_distances(&exact, &independent)) * delta_scale;
    let ok: Vec<usize> = (0..n).filter(|&i| successes[i]).collect();
    let hits = samples.select_rows(&ok);
    let near = nearest_distances(&exact, &hits);
    near.iter().filter(|&&r| r <= delta).count() as f64 / n as f64
}

/// Outcomes of the task for every row (θ outside Ω fail).
pub fn outcomes(task: &dyn KnownAnswer, samples: &DMatrix<f64>) -> Vec<bool> {
    (0..samples.nrows())
        .into_par_iter()
        .map(|i| {
            let t: Vec<f64> = samples.row(i).iter().copied().collect();
            task.space().contains(&t) && task.evaluate(&t).success
        })
        .collect()
}

/// What the oracle reached.
#[derive(Debug, Clone)]
pub struct Oracle {
    /// The mixture fitted to exact samples, covariances unscaled.
    pub gmm: Gmm,
    /// The variance scale that meets the target.
    pub r: f64,
    /// Success rate of `n` fresh samples at r.
    pub success_rate: f64,
    /// Coverage of those samples.
    pub coverage: f64,
    /// The fraction of the exact points within the wider δ = 2 × the median nearest-neighbour
    /// distance of those samples ([`coverage_at`] with `delta_scale` = 2).
    pub coverage_wide: f64,
}

fn rate_at(task: &dyn KnownAnswer, gmm: &Gmm, r: f64, n: usize, rng: &mut Rng) -> f64 {
    let (x, _) = gmm.sample(n, r, rng);
    let ok = outcomes(task, &x);
    ok.iter().filter(|&&b| b).count() as f64 / n as f64
}

/// The oracle of the module docs for success target `target`, measured on `n` samples.
pub fn oracle(task: &dyn KnownAnswer, target: f64, n: usize, seed: u64) -> Result<Oracle> {
    let mut rng = from_seed(seed);
    let exact = task.sample_region(5_000, &mut rng);
    let gmm = GmmParams {
        n_init: 2,
        ..GmmParams::new(7)
    }
    .fit(&exact, &mut rng)?;
    // Bisection on log r over [1e-3, 1]: the largest r whose rate reaches the target.
    let probe = 4_000;
    let mut r = 1.0;
    if rate_at(task, &gmm, 1.0, probe, &mut rng) < target {
        let (mut lo, mut hi) = (1e-3f64.ln(), 0.0f64);
        for _ in 0..14 {
            let mid = 0.5 * (lo + hi);
            if rate_at(task, &gmm, mid.exp(), probe, &mut rng) >= target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        r = lo.exp();
    }
    let (x, _) = gmm.sample(n, r, &mut rng);
    let ok = outcomes(task, &x);
    let success_rate = ok.iter().filter(|&&b| b).count() as f64 / n as f64;
    let coverage_wide = coverage_at(task, &x, &ok, seed ^ 0x5eed, 2.0);
    let coverage = coverage(task, &x, &ok, seed ^ 0x5eed);
    Ok(Oracle {
        gmm,
        r,
        success_rate,
        coverage,
        coverage_wide,
    })
}

#[cfg(test)]
mod tests {
    use super::super::{balls8, mode_histogram};
    use super::*;

    /// Exact samples cover ≈ 1; the same number of samples squeezed onto a thin slice of each
    /// mode keep the mode shares but lose most of the coverage.
    #[test]
    fn a_thin_slice_keeps_the_shares_but_loses_coverage() {
        let task = balls8();
        let n = 3_000;
        let exact = task.sample_region(n, &mut from_seed(1));
        let all = vec![true; n];
        let full = coverage(&task, &exact, &all, 7);
        assert!(full > 0.9, "exact samples cover {full}");

        // Squeeze every point towards its piece's centre along the last six local axes: the
        // points stay in their mode (the slab is symmetric about 0) but fill a tenth of its width: a 2-D slice of an 8-D mode.
        let mut slice = exact.clone();
        for i in 0..n {
            let t: Vec<f64> = exact.row(i).iter().copied().collect();
            let p = &task.pieces()[task.true_mode(&t).unwrap()];
            let d = t.len();
            let mut y: Vec<f64> = (0..d)
                .map(|j| {
                    (0..d)
                        .map(|r| p.rotation[(r, j)] * (t[r] - p.centre[r]))
                        .sum()
                })
                .collect();
            for v in y[2..].iter_mut() {
                *v *= 0.1;
            }
            for r in 0..d {
                slice[(i, r)] =
                    p.centre[r] + (0..d).map(|c| p.rotation[(r, c)] * y[c]).sum::<f64>();
            }
        }
        let hist_full = mode_histogram(&task, &exact);
        let hist_slice = mode_histogram(&task, &slice);
        assert_eq!(
            hist_full, hist_slice,
            "the slice keeps every point in its mode"
        );
        let thin = coverage(&task, &slice, &all, 7);
        assert!(
            thin < 0.5 * full,
            "a thin slice covers {thin} against {full}"
        );

        // Failed samples do not count.
        let none = coverage(&task, &exact, &vec![false; n], 7);
        assert_eq!(none, 0.0);
    }

    /// In 16 dimensions, exact samples of all but the largest mode (62 % of the volume) lose
    /// most of the coverage. With δ = twice the median nearest-neighbour distance they kept
    /// ≈ 1 (the nearest sample of another mode lies within that δ).
    #[test]
    fn dropping_a_mode_in_16_dimensions_loses_coverage() {
        let task = super::super::ellipsoids16();
        let n = 2_000;
        let all = vec![true; n];
        let exact = task.sample_region(n, &mut from_seed(1));
        let full = coverage(&task, &exact, &all, 7);
        assert!(full > 0.9, "exact samples cover {full}");
        let shares = task.mode_shares();
        let largest = (0..shares.len())
            .max_by(|&a, &b| shares[a].total_cmp(&shares[b]))
            .unwrap();
        let pool = task.sample_region(4 * n, &mut from_seed(2));
        let rest: Vec<usize> = (0..pool.nrows())
            .filter(|&i| {
                task.true_mode(&pool.row(i).iter().copied().collect::<Vec<_>>()) != Some(largest)
            })
            .take(n)
            .collect();
        assert_eq!(rest.len(), n);
        let dropped = coverage(&task, &pool.select_rows(&rest), &all, 7);
        assert!(
            dropped < 0.6 * full,
            "without its largest mode a sample covers {dropped} against {full}"
        );
    }

    #[test]
    fn the_oracle_meets_its_target_and_covers() {
        let task = balls8();
        let o = oracle(&task, 0.97, 3_000, 5).unwrap();
        assert!((o.success_rate - 0.97).abs() < 0.02, "{}", o.success_rate);
        assert!(o.coverage > 0.3, "oracle coverage {}", o.coverage);
    }
}
