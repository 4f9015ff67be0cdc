//! What a batch carries to an evaluator besides its θ: a stable key and one seed per θ.
//!
//! The key of the batch drawn from stream (stage, m, k, iteration, batch) is the text
//! `"{stage}/m{m}/k{k}/i{iteration}/b{batch}"` with the stage's name (`"refine/m4/k5/i2/b0"`):
//! the same in every run of the same configuration and seed, and across resume, so an evaluator
//! can cache or deduplicate by it, and several batches can be in flight at once.
//!
//! The seed of the i-th θ handed to the evaluator (0-based, in batch order, counting only the θ
//! that lie inside Ω, which are the ones evaluated) is, with `mix` SplitMix64's finaliser and
//! `s = manifam::rng::derive_seed(run_seed, key)` the 128-bit seed of the batch's own θ stream:
//!
//! ```text
//! seed_i = mix(mix(lo64(s) ^ hi64(s) ^ 0x7365_6564_735f_7630) ^ mix(i + 0x9e37_79b9_7f4a_7c15)) >> 11
//! ```
//!
//! a whole number below 2⁵³, so that every JSON parser (including those that read numbers as
//! doubles) gets it exactly. Seeds depend only on the run seed, the batch and the position: not
//! on chunking, retries, worker count, concurrency or timing, so a stochastic simulator seeded by
//! them gives a run that resumes byte for byte.
//!
//! With `repeats` = R the batch holds each θ R times in a row; repeat q of its j-th θ gets
//!
//! ```text
//! seed_{j,q} = mix(mix(lo64(s) ^ hi64(s) ^ 0x7365_6564_735f_7630) ^ mix(j + 0x9e37_79b9_7f4a_7c15) ^ t_q) >> 11
//! t_0 = 0,   t_q = mix(q + 0x7265_7065_6174_7321) for q ≥ 1
//! ```
//!
//! so repeat 0 keeps the seed θ j has without repeats (R = 1 is the formula above) and the
//! other repeats get seeds of their own.

use crate::pipeline::Stage;
use crate::rng::{derive_seed, StreamKey};

/// Which batch of which run: the run's seed, the batch's stream key and how many times in a
/// row the batch holds each θ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BatchId {
    /// The run's seed.
    pub run_seed: u64,
    /// The stream the batch's θ were drawn from.
    pub key: StreamKey,
    /// R: consecutive copies of each θ (`PipelineParams::repeats`, ≥ 1).
    pub repeats: usize,
}

impl BatchId {
    /// The batch's key as text (see the module docs).
    pub fn key_text(&self) -> String {
        batch_key(&self.key)
    }
    /// The seeds of the first `n` rows evaluated in this batch (each θ `repeats` rows).
    pub fn seeds(&self, n: usize) -> Vec<u64> {
        repeat_seeds(self.run_seed, &self.key, n, self.repeats)
    }
}

/// A batch as a run hands it to an evaluator: its key, its θ (all inside Ω) and one seed per θ.
#[derive(Debug, Clone, Copy)]
pub struct BatchRequest<'a> {
    /// The batch's key as text, stable across resume (see the module docs).
    pub key: &'a str,
    /// The parameter vectors, in order.
    pub thetas: &'a [Vec<f64>],
    /// One seed per θ, for stochastic evaluators; the same length as `thetas`.
    pub seeds: &'a [u64],
}

/// SplitMix64's finaliser.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The batch's key as the protocol sends it.
pub fn batch_key(key: &StreamKey) -> String {
    let stage = Stage::from_number(key.stage)
        .map(|s| s.as_str().to_string())
        .unwrap_or_else(|| format!("stage{}", key.stage));
    format!(
        "{stage}/m{}/k{}/i{}/b{}",
        key.m, key.k, key.iteration, key.batch
    )
}

/// The seeds of the first `n` θ evaluated in batch `key` of the run with seed `run_seed`.
pub fn theta_seeds(run_seed: u64, key: &StreamKey, n: usize) -> Vec<u64> {
    repeat_seeds(run_seed, key, n, 1)
}

/// The seeds of the first `n` rows of batch `key` when it holds each θ `repeats` times in a row
/// (module docs): row i is repeat i mod R of θ i div R.
pub fn repeat_seeds(run_seed: u64, key: &StreamKey, n: usize, repeats: usize) -> Vec<u64> {
    let s = derive_seed(run_seed, *key);
    let base = mix((s as u64) ^ ((s >> 64) as u64) ^ 0x7365_6564_735f_7630);
    let r = repeats.max(1) as u64;
    (0..n as u64)
        .map(|i| {
            let (j, q) = (i / r, i % r);
            let tweak = if q == 0 {
                0
            } else {
                mix(q.wrapping_add(0x7265_7065_6174_7321))
            };
            mix(base ^ mix(j.wrapping_add(0x9e37_79b9_7f4a_7c15)) ^ tweak) >> 11
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(stage: u64, batch: u64) -> StreamKey {
        StreamKey {
            stage,
            m: 4,
            k: 5,
            iteration: 2,
            batch,
        }
    }

    #[test]
    fn keys_name_the_stage_and_every_index() {
        let k = batch_key(&key(2, 7));
        assert!(k.ends_with("/m4/k5/i2/b7"), "{k}");
        assert_ne!(batch_key(&key(2, 7)), batch_key(&key(3, 7)));
    }

    #[test]
    fn seeds_are_a_prefix_property_distinct_and_exact_in_json() {
        let a = theta_seeds(9, &key(2, 0), 100);
        let b = theta_seeds(9, &key(2, 0), 10);
        assert_eq!(&a[..10], &b[..]);
        let mut sorted = a.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 100);
        assert!(a.iter().all(|&s| s < 1 << 53));
        assert_ne!(a, theta_seeds(10, &key(2, 0), 100));
        assert_ne!(a, theta_seeds(9, &key(2, 1), 100));
    }

    #[test]
    fn repeat_zero_keeps_the_seed_of_its_theta_and_every_repeat_has_its_own() {
        let one = theta_seeds(9, &key(2, 0), 50);
        let three = repeat_seeds(9, &key(2, 0), 150, 3);
        for j in 0..50 {
            assert_eq!(three[3 * j], one[j], "repeat 0 of θ {j}");
        }
        let mut sorted = three.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 150);
        assert!(three.iter().all(|&s| s < 1 << 53));
        let id = BatchId {
            run_seed: 9,
            key: key(2, 0),
            repeats: 3,
        };
        assert_eq!(id.seeds(150), three);
    }
}
