//! Cost of committing one batch to the run store, by batch size and `synchronous` mode.
//!
//! `cargo bench -p manifam-run --bench store` (figures in docs/cli.md, "Store cost").

use manifam::pipeline::StreamKey;
use manifam::Outcome;
use manifam_run::store::{RunMeta, Store};
use rand::{Rng, SeedableRng};

fn main() {
    divan::main();
}

fn batch(n: usize, d: usize) -> (Vec<Vec<f64>>, Vec<Outcome>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let thetas = (0..n)
        .map(|_| (0..d).map(|_| rng.random::<f64>()).collect())
        .collect();
    let outcomes = (0..n)
        .map(|i| Outcome {
            success: i % 3 == 0,
            score: Some(rng.random()),
            label: (i % 3 != 0).then(|| "dropped".to_string()),
        })
        .collect();
    (thetas, outcomes)
}

/// One batch of `n` θ in 16 dimensions, committed in one transaction.
#[divan::bench(args = [100, 500], consts = [false, true])]
fn record_batch<const FULL: bool>(bencher: divan::Bencher, n: usize) {
    let dir = tempfile::tempdir().unwrap();
    let mut store = Store::create(
        &Store::path_in(dir.path()),
        &RunMeta::current(1, "{}".into()),
    )
    .unwrap();
    store.set_synchronous_full(FULL).unwrap();
    let (thetas, outcomes) = batch(n, 16);
    let mut b = 0u64;
    bencher.bench_local(|| {
        b += 1;
        let key = StreamKey {
            stage: 0,
            m: 0,
            k: 0,
            iteration: 0,
            batch: b,
        };
        store.insert_batch(&key, &thetas, &outcomes).unwrap();
    });
}

/// Replaying (looking up) one stored batch of `n` θ.
#[divan::bench(args = [100, 500])]
fn replay_batch(bencher: divan::Bencher, n: usize) {
    let dir = tempfile::tempdir().unwrap();
    let mut store = Store::create(
        &Store::path_in(dir.path()),
        &RunMeta::current(1, "{}".into()),
    )
    .unwrap();
    let (thetas, outcomes) = batch(n, 16);
    for b in 0..50 {
        store
            .insert_batch(
                &StreamKey {
                    stage: 0,
                    m: 0,
                    k: 0,
                    iteration: 0,
                    batch: b,
                },
                &thetas,
                &outcomes,
            )
            .unwrap();
    }
    bencher.bench_local(|| {
        store
            .batch(&StreamKey {
                stage: 0,
                m: 0,
                k: 0,
                iteration: 0,
                batch: 25,
            })
            .unwrap()
    });
}
