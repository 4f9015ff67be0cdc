//! An evaluator that succeeds at most a fixed fraction of the time, even deep inside its region:
//! no model can reach a success target above that fraction.
//!
//! The "noise" is a deterministic hash of θ's bits, so the same θ always gives the same outcome
//! and runs stay reproducible.

use super::KnownAnswer;
use crate::evaluator::{Evaluator, Outcome};
use crate::space::ParamSpace;
use crate::task::Task;
use nalgebra::DMatrix;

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

impl<T: KnownAnswer> Task for Noisy<T> {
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

impl<T: KnownAnswer> KnownAnswer for Noisy<T> {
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
        self.p_max * self.inner.success_ceiling()
    }
}
