//! Downsampling that favours spread (§3.4.2): keep n_sub of n points so that the kept set covers
//! the data evenly rather than following where sampling happened to be dense.
//!
//! Both rules start from the point farthest (Euclidean) from the mean of all points and then add
//! one point at a time; ties go to the lowest row index, so the subset depends only on the data.
//!
//! - [`Downsampler::MaxStd`], the paper's rule ("greedily select a subset
//!   Θ_sub = argmax std(Θ_sub) of size n_sub", §3.4.2). We read std(Θ_sub) as the total
//!   per-dimension standard deviation S(K) = Σⱼ σⱼ(K) (population σ, dividing by |K|), and at
//!   each step add the point p ∉ K maximising S(K ∪ {p}). With the running mean m̄ⱼ and sum of
//!   squared deviations Mⱼ of K (|K| = c), adding p gives
//!   σⱼ² = (Mⱼ + c/(c+1) · (pⱼ − m̄ⱼ)²) / (c + 1) (Welford's update), so a step costs O(n·d) and
//!   the whole selection O(n·n_sub·d).
//! - [`Downsampler::FarthestPoint`], farthest-point (maximin) selection (Gonzalez, 1985): each new
//!   point maximises its distance to the nearest kept point. A running array of each point's
//!   squared distance to the kept set makes the selection O(n·n_sub·d).
//!
//! Candidates are scored in parallel over fixed chunks of rows and the arg-max is reduced in row
//! order, so the result does not depend on the thread count.
//!
//! ```
//! use manifam::stats::Downsampler;
//! use nalgebra::DMatrix;
//! // A dense cluster near 0 and two outliers: both rules keep the outliers first.
//! let mut rows = vec![0.0; 40];
//! for (i, v) in rows.iter_mut().enumerate() { *v = 0.01 * i as f64; }
//! rows.extend([5.0, -5.0]);
//! let data = DMatrix::from_column_slice(42, 1, &rows);
//! let kept = Downsampler::FarthestPoint.select(&data, 3);
//! assert_eq!(&kept[..2], &[41, 40]); // −5 is farthest from the mean (≈ 0.19), then 5
//! ```

use nalgebra::DMatrix;
use rayon::prelude::*;

/// Rows scored per parallel task.
const CHUNK: usize = 2048;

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
        let n = data.nrows();
        if n_sub >= n {
            return (0..n).collect();
        }
        if n_sub == 0 {
            return Vec::new();
        }
        let first = farthest_from_mean(data);
        match self {
            Downsampler::MaxStd => max_std(data, n_sub, first),
            Downsampler::FarthestPoint => farthest_point(data, n_sub, first),
        }
    }
}

/// The row farthest from the mean of all rows (lowest index on ties).
fn farthest_from_mean(data: &DMatrix<f64>) -> usize {
    let mean = data.row_mean();
    let mut dist = vec![0.0; data.nrows()];
    for (j, col) in data.column_iter().enumerate() {
        for (d, &x) in dist.iter_mut().zip(col.iter()) {
            *d += (x - mean[j]) * (x - mean[j]);
        }
    }
    argmax(&dist)
}

/// Index of the largest value, lowest index on ties; NaN never wins.
fn argmax(values: &[f64]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] || values[best].is_nan() {
            best = i;
        }
    }
    best
}

/// Parallel arg-max over fixed chunks, reduced in chunk order (independent of the thread count).
fn par_argmax(values: &[f64]) -> usize {
    values
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let i = argmax(chunk);
            (c * CHUNK + i, chunk[i])
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold((0usize, f64::NEG_INFINITY), |best, cand| {
            if cand.1 > best.1 {
                cand
            } else {
                best
            }
        })
        .0
}

fn max_std(data: &DMatrix<f64>, n_sub: usize, first: usize) -> Vec<usize> {
    let (n, d) = data.shape();
    // Column-major storage: dimension j of all rows is all[j·n .. (j+1)·n].
    let all = data.as_slice();
    let mut kept = Vec::with_capacity(n_sub);
    let mut taken = vec![false; n];
    let mut mean: Vec<f64> = (0..d).map(|j| data[(first, j)]).collect();
    let mut m2 = vec![0.0; d];
    kept.push(first);
    taken[first] = true;
    let mut score = vec![0.0; n];
    while kept.len() < n_sub {
        let c = kept.len() as f64;
        let w = c / (c + 1.0);
        let inv = 1.0 / (c + 1.0);
        score
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(ci, chunk)| {
                let (start, len) = (ci * CHUNK, chunk.len());
                crate::stats::vectorised(
                    #[inline(always)]
                    || {
                        chunk.fill(0.0);
                        // Column-major data: each dimension's values are contiguous, so this loop vectorises.
                        for j in 0..d {
                            let col = &all[j * n + start..j * n + start + len];
                            let (mj, m2j) = (mean[j], m2[j]);
                            for (s, &x) in chunk.iter_mut().zip(col) {
                                let dx = x - mj;
                                *s += ((m2j + w * dx * dx) * inv).sqrt();
                            }
                        }
                        for (s, &t) in chunk.iter_mut().zip(&taken[start..start + len]) {
                            if t {
                                *s = f64::NEG_INFINITY;
                            }
                        }
                    },
                );
            });
        let p = par_argmax(&score);
        for j in 0..d {
            let x = data[(p, j)];
            let dx = x - mean[j];
            mean[j] += dx / (c + 1.0);
            m2[j] += w * dx * dx;
        }
        kept.push(p);
        taken[p] = true;
    }
    kept
}

fn farthest_point(data: &DMatrix<f64>, n_sub: usize, first: usize) -> Vec<usize> {
    let (n, d) = data.shape();
    // Column-major storage: dimension j of all rows is all[j·n .. (j+1)·n].
    let all = data.as_slice();
    let mut kept = Vec::with_capacity(n_sub);
    let mut min_dist = vec![f64::INFINITY; n];
    let mut p = first;
    loop {
        kept.push(p);
        if kept.len() == n_sub {
            return kept;
        }
        let centre: Vec<f64> = (0..d).map(|j| data[(p, j)]).collect();
        min_dist[p] = f64::NEG_INFINITY;
        min_dist
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(ci, chunk)| {
                let (start, len) = (ci * CHUNK, chunk.len());
                crate::stats::vectorised(
                    #[inline(always)]
                    || {
                        let mut dist = vec![0.0; len];
                        for (j, &cj) in centre.iter().enumerate() {
                            let col = &all[j * n + start..j * n + start + len];
                            for (s, &x) in dist.iter_mut().zip(col) {
                                *s += (x - cj) * (x - cj);
                            }
                        }
                        // Kept points hold −∞ and stay there.
                        for (m, &s) in chunk.iter_mut().zip(&dist) {
                            if s < *m {
                                *m = s;
                            }
                        }
                    },
                );
            });
        p = par_argmax(&min_dist);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    fn cloud(n: usize, d: usize, seed: u64) -> DMatrix<f64> {
        use rand::Rng as _;
        let mut rng = crate::rng::from_seed(seed);
        DMatrix::from_fn(n, d, |_, _| rng.random::<f64>())
    }

    /// Σⱼ σⱼ of the selected rows, computed directly.
    fn total_std(data: &DMatrix<f64>, idx: &[usize]) -> f64 {
        let k = idx.len() as f64;
        (0..data.ncols())
            .map(|j| {
                let m = idx.iter().map(|&i| data[(i, j)]).sum::<f64>() / k;
                (idx.iter().map(|&i| (data[(i, j)] - m).powi(2)).sum::<f64>() / k).sqrt()
            })
            .sum()
    }

    #[test]
    fn small_requests_and_all_points() {
        let data = cloud(10, 2, 1);
        for rule in [Downsampler::MaxStd, Downsampler::FarthestPoint] {
            assert_eq!(rule.select(&data, 20), (0..10).collect::<Vec<_>>());
            assert!(rule.select(&data, 0).is_empty());
            let one = rule.select(&data, 1);
            assert_eq!(one, vec![farthest_from_mean(&data)]);
        }
    }

    #[test]
    fn selections_are_distinct_and_sized() {
        let data = cloud(5000, 4, 2);
        for rule in [Downsampler::MaxStd, Downsampler::FarthestPoint] {
            let kept = rule.select(&data, 300);
            assert_eq!(kept.len(), 300);
            assert_eq!(kept.iter().collect::<BTreeSet<_>>().len(), 300);
        }
    }

    #[test]
    fn max_std_takes_the_best_step_by_brute_force() {
        let data = cloud(200, 3, 3);
        let kept = Downsampler::MaxStd.select(&data, 12);
        for step in 1..kept.len() {
            let prefix = &kept[..step];
            let chosen = {
                let mut with = prefix.to_vec();
                with.push(kept[step]);
                total_std(&data, &with)
            };
            for p in (0..200).filter(|p| !prefix.contains(p)) {
                let mut with = prefix.to_vec();
                with.push(p);
                assert!(
                    total_std(&data, &with) <= chosen + 1e-12,
                    "step {step}: row {p} beats the chosen row"
                );
            }
        }
    }

    #[test]
    fn farthest_point_is_maximin_by_brute_force() {
        let data = cloud(300, 2, 4);
        let kept = Downsampler::FarthestPoint.select(&data, 15);
        let dist = |a: usize, b: usize| {
            (0..2)
                .map(|j| (data[(a, j)] - data[(b, j)]).powi(2))
                .sum::<f64>()
        };
        for step in 1..kept.len() {
            let prefix = &kept[..step];
            let to_set = |p: usize| {
                prefix
                    .iter()
                    .map(|&q| dist(p, q))
                    .fold(f64::INFINITY, f64::min)
            };
            let chosen = to_set(kept[step]);
            for p in (0..300).filter(|p| !prefix.contains(p)) {
                assert!(to_set(p) <= chosen + 1e-15);
            }
        }
    }

    #[test]
    fn spread_beats_density() {
        // 950 points in a tight cluster near 0, 50 spread over [0, 10]: a spread-favouring subset
        // of 50 should draw most of its points from the spread group.
        let mut rows = Vec::new();
        for i in 0..950 {
            rows.push(0.001 * (i % 97) as f64);
        }
        for i in 0..50 {
            rows.push(10.0 * i as f64 / 49.0);
        }
        let data = DMatrix::from_column_slice(1000, 1, &rows);
        let kept = Downsampler::FarthestPoint.select(&data, 50);
        let spread = kept.iter().filter(|&&i| i >= 950).count();
        assert!(spread >= 45, "only {spread} of 50 from the spread group");
        // MaxStd maximises σ: its subset's σ beats that of a random one by far.
        let kept = Downsampler::MaxStd.select(&data, 50);
        assert!(total_std(&data, &kept) > 4.0);
    }

    #[test]
    fn duplicates_do_not_repeat_indices() {
        let data = DMatrix::from_row_slice(6, 1, &[1.0, 1.0, 1.0, 2.0, 2.0, 2.0]);
        for rule in [Downsampler::MaxStd, Downsampler::FarthestPoint] {
            let kept = rule.select(&data, 5);
            assert_eq!(kept.iter().collect::<BTreeSet<_>>().len(), 5);
        }
    }

    #[test]
    fn independent_of_thread_count() {
        let data = cloud(9000, 5, 6);
        for rule in [Downsampler::MaxStd, Downsampler::FarthestPoint] {
            let one = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .unwrap()
                .install(|| rule.select(&data, 80));
            let three = rayon::ThreadPoolBuilder::new()
                .num_threads(3)
                .build()
                .unwrap()
                .install(|| rule.select(&data, 80));
            assert_eq!(one, three);
        }
    }
}
