//! Random streams. The generator is `rand_pcg::Pcg64` (PCG XSL-RR 128/64), named here so stored
//! results stay reproducible across `rand` versions.
//!
//! Every batch of work gets its own stream derived from (seed, stage, m, k, iteration, batch), so
//! the order in which batches finish, and the thread count, never change a result.

use rand::SeedableRng;
pub use rand_pcg::Pcg64 as Rng;

/// Where a random stream is used: which pipeline stage, for which model, at which step.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct StreamKey {
    /// Stage number (see `pipeline::Stage`).
    pub stage: u64,
    /// PCA dimension m of the model, 0 outside model building.
    pub m: u64,
    /// Number of Gaussians k of the model, 0 outside model building.
    pub k: u64,
    /// Iteration within the stage.
    pub iteration: u64,
    /// Batch within the iteration.
    pub batch: u64,
}

/// SplitMix64's finaliser: a bijective mix with good avalanche.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A 128-bit seed for `key` under the run seed `seed`.
pub fn derive_seed(seed: u64, key: StreamKey) -> u128 {
    let mut h = mix64(seed ^ 0x6d61_6e69_6661_6d00);
    for part in [key.stage, key.m, key.k, key.iteration, key.batch] {
        h = mix64(h ^ mix64(part.wrapping_add(0x9e37_79b9_7f4a_7c15)));
    }
    let lo = mix64(h ^ 0x0123_4567_89ab_cdef);
    ((h as u128) << 64) | lo as u128
}

/// The generator for `key` under `seed`.
pub fn stream(seed: u64, key: StreamKey) -> Rng {
    let s = derive_seed(seed, key);
    let mut bytes = [0u8; 32];
    bytes[..16].copy_from_slice(&s.to_le_bytes());
    bytes[16..].copy_from_slice(&mix64(s as u64 ^ (s >> 64) as u64).to_le_bytes().repeat(2));
    Rng::from_seed(bytes)
}

/// A generator from a plain seed, for callers outside the pipeline (tests, `sample`).
pub fn from_seed(seed: u64) -> Rng {
    stream(
        seed,
        StreamKey {
            stage: u64::MAX,
            m: 0,
            k: 0,
            iteration: 0,
            batch: 0,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    fn key(batch: u64) -> StreamKey {
        StreamKey {
            stage: 1,
            m: 3,
            k: 7,
            iteration: 2,
            batch,
        }
    }

    /// The stream of a key is part of every stored result: recorded values pin it, so a change
    /// to the derivation or the generator (which would make stored runs irreproducible) fails
    /// here. Drawing the same key twice gives the same values.
    #[test]
    fn same_key_same_stream() {
        let first4 = |seed, k| {
            let mut r = stream(seed, k);
            [0; 4].map(|_: u64| r.random::<u64>())
        };
        let recorded: [u64; 4] = [
            182_932_305_083_547_690,
            6_074_127_354_367_015_199,
            17_494_744_904_163_929_991,
            7_916_904_559_813_371_336,
        ];
        assert_eq!(first4(7, key(0)), recorded);
        assert_eq!(first4(7, key(0)), first4(7, key(0)));
    }

    #[test]
    fn different_keys_and_seeds_differ() {
        let first = |seed, k| stream(seed, k).random::<u64>();
        assert_ne!(first(7, key(0)), first(7, key(1)));
        assert_ne!(first(7, key(0)), first(8, key(0)));
        let swapped = StreamKey {
            stage: 1,
            m: 7,
            k: 3,
            iteration: 2,
            batch: 0,
        };
        assert_ne!(first(7, key(0)), first(7, swapped));
    }
}
