//! Confidence intervals for success rates measured on samples of a model.
//!
//! A rate measured from n fresh θ, each evaluated R times, is the mean of n per-θ success
//! fractions yᵢ = hᵢ / R. Its interval is the Wilson score interval at 95 % (two-sided,
//! z = 1.96) computed with the effective number of independent trials of this clustered
//! binomial sample (Kish's design effect):
//!
//! ```text
//! n_eff = p̂(1 − p̂) / (s² / n),   s² = Σ (yᵢ − p̂)² / (n − 1),   clamped to [n, n·R]
//! ```
//!
//! With R = 1 (or θ whose repeats always agree) n_eff = n, the plain Wilson interval of n
//! trials; with outcomes that are independent of θ it approaches n·R. When p̂ is 0 or 1 (no
//! spread to measure) n_eff = n, the cautious end.

use serde::{Deserialize, Serialize};

/// z of the two-sided 95 % interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// A success rate's 95 % interval and the trials it counts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RateInterval {
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
    /// Effective number of independent trials (n_eff in the module docs).
    pub trials: f64,
}

/// The Wilson score interval of rate `p` from `n` trials (n may be fractional) at `z`.
pub fn wilson(p: f64, n: f64, z: f64) -> (f64, f64) {
    if n <= 0.0 {
        return (0.0, 1.0);
    }
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The mean success rate of θ evaluated `repeats` times each, `hits[i]` of θ i's repeats
/// succeeding, with its 95 % interval (module docs).
pub fn repeated_rate(hits: &[usize], repeats: usize) -> (f64, RateInterval) {
    let n = hits.len();
    let r = repeats.max(1) as f64;
    if n == 0 {
        return (
            0.0,
            RateInterval {
                low: 0.0,
                high: 1.0,
                trials: 0.0,
            },
        );
    }
    let nf = n as f64;
    let p = hits.iter().sum::<usize>() as f64 / (nf * r);
    let spread = p * (1.0 - p);
    let trials = if repeats <= 1 || n < 2 || spread <= 0.0 {
        nf
    } else {
        let s2 = hits
            .iter()
            .map(|&h| (h as f64 / r - p).powi(2))
            .sum::<f64>()
            / (nf - 1.0);
        if s2 > 0.0 {
            (spread * nf / s2).clamp(nf, nf * r)
        } else {
            nf * r
        }
    };
    let (low, high) = wilson(p, trials, Z95);
    (p, RateInterval { low, high, trials })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_textbook_value() {
        // 90 successes in 100 trials: 95 % Wilson interval 0.8256–0.9448 (Newcombe 1998's formula).
        let (lo, hi) = wilson(0.9, 100.0, Z95);
        assert!(
            (lo - 0.8256).abs() < 1e-3 && (hi - 0.9448).abs() < 1e-3,
            "{lo} {hi}"
        );
        // All successes: the upper end is 1, the lower end n / (n + z²).
        let (lo, hi) = wilson(1.0, 50.0, Z95);
        assert_eq!(hi, 1.0);
        assert!((lo - 50.0 / (50.0 + Z95 * Z95)).abs() < 1e-12);
    }

    #[test]
    fn single_evaluations_count_each_theta_once() {
        let hits: Vec<usize> = (0..200).map(|i| usize::from(i % 10 != 0)).collect();
        let (p, iv) = repeated_rate(&hits, 1);
        assert_eq!(p, 0.9);
        assert_eq!(iv.trials, 200.0);
        assert_eq!((iv.low, iv.high), wilson(0.9, 200.0, Z95));
    }

    #[test]
    fn repeats_that_agree_add_no_trials_and_independent_ones_do() {
        // Each θ always succeeds or always fails: repeats tell nothing new.
        let agree: Vec<usize> = (0..200).map(|i| if i % 10 != 0 { 4 } else { 0 }).collect();
        assert_eq!(repeated_rate(&agree, 4).1.trials, 200.0);
        // Every θ succeeds 3 times of 4 with the spread of independent draws (1, 2, 3, 4 hits
        // in binomial proportions would do; here an even mix of 2, 3 and 4 with mean 3).
        let mixed: Vec<usize> = (0..300).map(|i| 2 + i % 3).collect();
        let (p, iv) = repeated_rate(&mixed, 4);
        assert_eq!(p, 0.75);
        assert!(iv.trials > 200.0 && iv.trials <= 1200.0, "{}", iv.trials);
        assert!(iv.high - iv.low < wilson(0.75, 300.0, Z95).1 - wilson(0.75, 300.0, Z95).0);
    }

    /// Batches like a validation of a noisy task: 90 % of θ inside the region succeed with
    /// probability 0.95 per evaluation, 10 % never; 300 θ × 3 repeats. The true rate is 0.855.
    fn coverage(trials: impl Fn(&[usize], usize) -> RateInterval) -> f64 {
        use rand::Rng as _;
        let mut rng = crate::rng::from_seed(11);
        let truth = 0.9 * 0.95;
        let batches = 2_000;
        let mut covered = 0;
        for _ in 0..batches {
            let hits: Vec<usize> = (0..300)
                .map(|_| {
                    let p = if rng.random::<f64>() < 0.9 { 0.95 } else { 0.0 };
                    (0..3).filter(|_| rng.random::<f64>() < p).count()
                })
                .collect();
            let iv = trials(&hits, 3);
            covered += usize::from(iv.low <= truth && truth <= iv.high);
        }
        covered as f64 / batches as f64
    }

    #[test]
    fn the_interval_of_repeated_evaluations_covers_the_truth_at_its_level() {
        let ours = coverage(|h, r| repeated_rate(h, r).1);
        assert!((0.93..=0.97).contains(&ours), "coverage {ours}");
        // Counting every repeat as an independent trial would claim too much.
        let naive = coverage(|h, r| {
            let n = (h.len() * r) as f64;
            let p = h.iter().sum::<usize>() as f64 / n;
            let (low, high) = wilson(p, n, Z95);
            RateInterval {
                low,
                high,
                trials: n,
            }
        });
        assert!(naive < 0.9, "naive coverage {naive}");
    }
}
