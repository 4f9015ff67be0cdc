//! Test tasks with known answers, reusable by tests, benchmarks and examples (in the spirit of
//! argmin's `argmin-testfunctions`).
//!
//! Each task knows its true success region exactly: the fraction of Ω it fills
//! ([`KnownAnswer::success_volume_fraction`]), how that volume splits into modes
//! ([`KnownAnswer::mode_shares`]) and which mode a θ belongs to ([`KnownAnswer::true_mode`]).
//! Their success fractions under uniform sampling are small (0.1 % to 1 %), as in real tasks.
//!
//! | name | d | modes | success fraction | shape |
//! | --- | --- | --- | --- | --- |
//! | `ellipsoids16` | 16 | 3 (62 / 30 / 8 %) | ≈ 0.18 % | rotated 4-D ellipsoids × boxes in 12 loose dimensions |
//! | `regions12` | 12 | 3 (78 / 18 / 4 %) | ≈ 0.12 % | the same construction in 12-D |
//! | `ring6` | 6 | 6 equal sectors of one ring | ≈ 0.62 % | annulus × a band that bends with the angle × boxes |
//! | `noisy-ring6` | 6 | as `ring6` | as `ring6` | `ring6`, but at most 90 % of its region succeeds |
//!
//! [`flaky_ring6`] (not in the lists, for tests of `repeats`) is `ring6` whose every evaluation
//! inside the ring succeeds with probability 0.95, the coin drawn from the evaluation's seed.
//!
//! ```
//! use manifam::testfns::{ring6, KnownAnswer};
//! use manifam::Evaluator;
//! let ring = ring6();
//! let theta = [0.8, 0.5, 0.5, 0.5, 0.5, 0.5]; // on the ring at angle 0
//! assert!(ring.evaluate(&theta).success);
//! assert_eq!(ring.true_mode(&theta), Some(0));
//! ```

mod coverage;
mod ellipsoids;
mod noisy;
mod ring;
mod rotated;

pub use coverage::{coverage, coverage_at, nearest_distances, oracle, outcomes, Oracle};
pub use ellipsoids::{ellipsoids16, regions12, EllipsoidMode, EllipsoidUnion};
pub use noisy::{flaky_ring6, noisy_ring6, Flaky, Noisy};
pub use ring::{ring6, Ring};
pub use rotated::{
    annulus10, balls8, basins8, noisy_balls8, random_rotation, Piece, RotatedUnion, Shape,
};

use crate::task::Task;
use nalgebra::DMatrix;

/// A task whose true success region is known in closed form.
pub trait KnownAnswer: Task {
    /// The mode (connected piece, or sector of a curved region) θ belongs to; `None` outside the
    /// true success region.
    fn true_mode(&self, theta: &[f64]) -> Option<usize>;
    /// Number of modes.
    fn n_modes(&self) -> usize;
    /// Volume of the true success region as a fraction of Ω's volume (the success rate of uniform
    /// sampling over Ω).
    fn success_volume_fraction(&self) -> f64;
    /// Share of the success volume held by each mode (sums to 1).
    fn mode_shares(&self) -> Vec<f64>;
    /// `n` points drawn uniformly from the true success region (rows, n × d).
    fn sample_region(&self, n: usize, rng: &mut crate::rng::Rng) -> DMatrix<f64>;
    /// The fraction of the true region that succeeds (1 unless the evaluator fails at random
    /// inside it): a model whose samples all lie in the region succeeds at this rate.
    fn success_ceiling(&self) -> f64 {
        1.0
    }
}

/// Every built-in test task as a [`Task`], for the command line to list and run by name.
pub fn builtin_tasks() -> Vec<Box<dyn Task>> {
    builtin_known()
        .into_iter()
        .map(|t| t as Box<dyn Task>)
        .collect()
}

/// Every built-in test task with its known answer.
pub fn builtin_known() -> Vec<Box<dyn KnownAnswer>> {
    vec![
        Box::new(ellipsoids16()),
        Box::new(regions12()),
        Box::new(ring6()),
        Box::new(noisy_ring6()),
        Box::new(balls8()),
        Box::new(basins8()),
        Box::new(annulus10()),
        Box::new(noisy_balls8()),
    ]
}

/// Volume of the unit ball in ℝⁿ: V₀ = 1, V₁ = 2, Vₙ = 2π/n · Vₙ₋₂.
pub fn unit_ball_volume(n: usize) -> f64 {
    match n {
        0 => 1.0,
        1 => 2.0,
        _ => 2.0 * std::f64::consts::PI / n as f64 * unit_ball_volume(n - 2),
    }
}

/// Per-mode share of `n` points (rows of `thetas`), with the share outside every mode last:
/// a vector of length `n_modes + 1`.
pub fn mode_histogram(task: &dyn KnownAnswer, thetas: &DMatrix<f64>) -> Vec<f64> {
    let mut counts = vec![0usize; task.n_modes() + 1];
    let mut row = vec![0.0; thetas.ncols()];
    for i in 0..thetas.nrows() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = thetas[(i, j)];
        }
        match task.true_mode(&row) {
            Some(m) => counts[m] += 1,
            None => counts[task.n_modes()] += 1,
        }
    }
    let n = thetas.nrows().max(1) as f64;
    counts.into_iter().map(|c| c as f64 / n).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_seed;
    use crate::Evaluator;
    use approx::assert_relative_eq;
    use rand::Rng as _;

    #[test]
    fn ball_volumes_match_closed_forms() {
        let pi = std::f64::consts::PI;
        assert_relative_eq!(unit_ball_volume(2), pi, epsilon = 1e-12);
        assert_relative_eq!(unit_ball_volume(3), 4.0 / 3.0 * pi, epsilon = 1e-12);
        assert_relative_eq!(unit_ball_volume(4), pi * pi / 2.0, epsilon = 1e-12);
    }

    /// Uniform Monte Carlo over Ω agrees with each task's closed-form volume and mode shares.
    #[test]
    fn volumes_and_shares_agree_with_monte_carlo() {
        for task in builtin_known() {
            let f = task.success_volume_fraction();
            assert!(
                (0.0004..=0.01).contains(&f),
                "{}: success fraction {f} outside [0.04 %, 1 %]",
                task.name()
            );
            let shares = task.mode_shares();
            assert_relative_eq!(shares.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
            let d = task.space().dim();
            let n = 2_000_000;
            let mut rng = from_seed(11);
            let mut in_region = vec![0usize; task.n_modes()];
            let mut u = vec![0.0; d];
            for _ in 0..n {
                for v in u.iter_mut() {
                    *v = rng.random::<f64>();
                }
                let theta = task.space().from_unit(&u);
                if let Some(m) = task.true_mode(&theta) {
                    in_region[m] += 1;
                }
            }
            let hits: usize = in_region.iter().sum();
            let est = hits as f64 / n as f64;
            // 5 binomial standard errors.
            let se = (f * (1.0 - f) / n as f64).sqrt();
            assert!(
                (est - f).abs() < 5.0 * se,
                "{}: MC fraction {est}, closed form {f}",
                task.name()
            );
            for (m, &c) in in_region.iter().enumerate() {
                let p = shares[m];
                let se = (p * (1.0 - p) / hits as f64).sqrt();
                assert!(
                    (c as f64 / hits as f64 - p).abs() < 5.0 * se + 1e-3,
                    "{} mode {m}",
                    task.name()
                );
            }
        }
    }

    /// Region samples lie in the region, hit each mode at its share, and succeed unless noisy.
    #[test]
    fn region_samples_follow_the_shares() {
        for task in builtin_known() {
            let mut rng = from_seed(5);
            let pts = task.sample_region(20_000, &mut rng);
            let hist = mode_histogram(task.as_ref(), &pts);
            assert_eq!(
                hist[task.n_modes()],
                0.0,
                "{}: region sample outside the region",
                task.name()
            );
            for (m, p) in task.mode_shares().iter().enumerate() {
                assert!(
                    (hist[m] - p).abs() < 0.02,
                    "{} mode {m}: {} vs {p}",
                    task.name(),
                    hist[m]
                );
            }
            let thetas: Vec<Vec<f64>> = (0..pts.nrows())
                .map(|i| pts.row(i).iter().copied().collect())
                .collect();
            let rate = thetas.iter().filter(|t| task.evaluate(t).success).count() as f64
                / thetas.len() as f64;
            if task.name().starts_with("noisy") {
                assert!(
                    (rate - 0.9).abs() < 0.02,
                    "{}: success rate in region {rate}",
                    task.name()
                );
            } else {
                assert_eq!(rate, 1.0, "{}", task.name());
            }
        }
    }

    #[test]
    fn builtin_names_are_unique() {
        let names: Vec<String> = builtin_tasks()
            .iter()
            .map(|t| t.name().to_string())
            .collect();
        for (i, n) in names.iter().enumerate() {
            assert!(!names[..i].contains(n), "{n} twice");
        }
        assert!(
            names.contains(&"ellipsoids16".to_string()) && names.contains(&"ring6".to_string())
        );
    }
}
