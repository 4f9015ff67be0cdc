//! An evaluator that succeeds at most a fixed fraction of the time, even deep inside its region:
//! no model can reach a success target above that fraction.
//!
//! The "noise" of [`Noisy`] is a deterministic hash of θ's bits, so the same θ always gives the
//! same outcome and runs stay reproducible. [`Flaky`] draws it from each evaluation's seed
//! instead, so the same θ succeeds or fails at random, reproducibly by the run's seed.

use super::KnownAnswer;
use crate::batch::BatchRequest;
use crate::evaluator::{Evaluator, EvaluatorError, Outcome};
use crate::space::ParamSpace;
use crate::task::Task;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// The [`Task`] and [`KnownAnswer`] of a wrapper around a known task: everything is the inner
/// task's except the success ceiling, which the wrapper's success probability lowers.
macro_rules! wraps_known_task {
    ($wrapper:ident, $probability:ident) => {
        impl<T: KnownAnswer> Task for $wrapper<T> {
            fn name(&self) -> &str {
                &self.name
            }
            fn description(&self) -> &str {
                &self.description
            }
            fn space(&self) -> &ParamSpace {
                self.inner.space()
            }
            fn slice_dims(&self) -> (usize, usize) {
                self.inner.slice_dims()
            }
        }

        impl<T: KnownAnswer> KnownAnswer for $wrapper<T> {
            fn true_mode(&self, theta: &[f64]) -> Option<usize> {
                self.inner.true_mode(theta)
            }
            fn n_modes(&self) -> usize {
                self.inner.n_modes()
            }
            fn success_volume_fraction(&self) -> f64 {
                self.inner.success_volume_fraction()
            }
            fn mode_shares(&self) -> Vec<f64> {
                self.inner.mode_shares()
            }
            fn sample_region(&self, n: usize, rng: &mut crate::rng::Rng) -> DMatrix<f64> {
                self.inner.sample_region(n, rng)
            }
            fn success_ceiling(&self) -> f64 {
                self.$probability * self.inner.success_ceiling()
            }
        }
    };
}

/// Wraps a known task: a θ in the inner region succeeds only when a hash of θ, read as a number in
/// [0, 1), falls below `p_max`.
#[derive(Debug, Clone)]
pub struct Noisy<T> {
    inner: T,
    p_max: f64,
    name: String,
    description: String,
}

impl<T: KnownAnswer> Noisy<T> {
    /// Wraps `inner`, succeeding at most a fraction `p_max` ∈ (0, 1] of its region.
    pub fn new(inner: T, p_max: f64) -> Self {
        assert!(p_max > 0.0 && p_max <= 1.0, "p_max must lie in (0, 1]");
        let name = format!("noisy-{}", inner.name());
        let description = format!(
            "{}; at most {:.0} % of it succeeds",
            inner.description(),
            100.0 * p_max
        );
        Noisy {
            inner,
            p_max,
            name,
            description,
        }
    }
}

/// SplitMix64-style hash of θ's bit patterns to [0, 1).
fn unit_hash(theta: &[f64]) -> f64 {
    let mut h: u64 = 0x243f_6a88_85a3_08d3;
    for v in theta {
        h ^= v.to_bits();
        h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h ^= h >> 31;
    }
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// `noisy-ring6`: [`super::ring6`] succeeding at most 90 % of the time.
pub fn noisy_ring6() -> Noisy<super::Ring> {
    Noisy::new(super::ring6(), 0.9)
}

impl<T: KnownAnswer> Evaluator for Noisy<T> {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        let o = self.inner.evaluate(theta);
        if o.success && unit_hash(theta) >= self.p_max {
            Outcome::failure("noise")
        } else {
            o
        }
    }
}

wraps_known_task!(Noisy, p_max);

/// Wraps a known task: a θ in the inner region succeeds with probability `p_in` at each
/// evaluation, the coin drawn from the evaluation's seed ([`crate::batch`]), so the same θ
/// succeeds sometimes and fails sometimes, and a run with `repeats` > 1 sees each θ's repeats
/// disagree. Outside the region θ always fails. Evaluated without a seed
/// ([`Evaluator::evaluate`]) the coin is a hash of θ, as in [`Noisy`].
///
/// The true success rate of samples is `p_in` times the share of them inside the region.
#[derive(Debug, Clone)]
pub struct Flaky<T> {
    inner: T,
    p_in: f64,
    name: String,
    description: String,
}

impl<T: KnownAnswer> Flaky<T> {
    /// Wraps `inner`, each evaluation inside its region succeeding with probability
    /// `p_in` ∈ (0, 1].
    pub fn new(inner: T, p_in: f64) -> Self {
        assert!(p_in > 0.0 && p_in <= 1.0, "p_in must lie in (0, 1]");
        let name = format!("flaky-{}", inner.name());
        let description = format!(
            "{}; each evaluation inside it succeeds with probability {p_in}",
            inner.description()
        );
        Flaky {
            inner,
            p_in,
            name,
            description,
        }
    }

    /// The probability that an evaluation inside the region succeeds.
    pub fn p_in(&self) -> f64 {
        self.p_in
    }

    fn with_coin(&self, theta: &[f64], coin: f64) -> Outcome {
        let o = self.inner.evaluate(theta);
        if o.success && coin >= self.p_in {
            Outcome::failure("noise")
        } else {
            o
        }
    }
}

/// A seed's coin in [0, 1): SplitMix64's finaliser of the seed, top 53 bits.
fn seed_coin(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// `flaky-ring6`: [`super::ring6`], each evaluation inside the ring succeeding with
/// probability 0.95.
pub fn flaky_ring6() -> Flaky<super::Ring> {
    Flaky::new(super::ring6(), 0.95)
}

impl<T: KnownAnswer> Evaluator for Flaky<T> {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        self.with_coin(theta, unit_hash(theta))
    }

    fn evaluate_request(&self, request: &BatchRequest<'_>) -> Result<Vec<Outcome>, EvaluatorError> {
        Ok(request
            .thetas
            .par_iter()
            .zip(request.seeds)
            .map(|(t, &s)| self.with_coin(t, seed_coin(s)))
            .collect())
    }
}

wraps_known_task!(Flaky, p_in);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flaky_coins_follow_the_seeds() {
        let task = flaky_ring6();
        let theta = vec![vec![0.8, 0.5, 0.5, 0.5, 0.5, 0.5]; 4000];
        let seeds: Vec<u64> = (0..4000).collect();
        let out = task
            .evaluate_request(&BatchRequest {
                key: "k",
                thetas: &theta,
                seeds: &seeds,
            })
            .unwrap();
        let rate = out.iter().filter(|o| o.success).count() as f64 / 4000.0;
        // 4000 coins at p = 0.95: standard error 0.0034.
        assert!((rate - 0.95).abs() < 0.015, "{rate}");
        let again = task
            .evaluate_request(&BatchRequest {
                key: "k",
                thetas: &theta,
                seeds: &seeds,
            })
            .unwrap();
        assert_eq!(out, again);
        let outside = task
            .evaluate_request(&BatchRequest {
                key: "k",
                thetas: &[vec![0.5; 6]],
                seeds: &[1],
            })
            .unwrap();
        assert!(!outside[0].success);
    }
}
