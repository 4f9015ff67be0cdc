//! Rollouts per second of the 2-D hand on one thread.
//!
//! `cargo bench -p manifam-sim --bench rollout`
//!
//! θ are drawn uniformly from task A's Ω with a fixed seed outside the timed closure; each
//! iteration runs one rollout (1.5 s of simulated time unless ended early, as in a real run).
//! `settled_grasp` runs a rollout that never ends early, for the per-step cost.
use manifam_sim::tasks::{builtin_tasks, default_hand};
use rand::Rng as _;

fn main() {
    divan::main();
}

fn thetas(n: usize) -> Vec<Vec<f64>> {
    let tasks = builtin_tasks();
    let space = tasks[0].space().clone();
    let mut rng = manifam::rng::from_seed(2021);
    (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect()
}

#[divan::bench(sample_count = 20, sample_size = 20)]
fn uniform_theta_task_a(bencher: divan::Bencher) {
    let hand = default_hand();
    let ts = thetas(400);
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % ts.len();
        hand.rollout(divan::black_box(&ts[i]), false).steps
    });
}

#[divan::bench(sample_count = 10, sample_size = 10)]
fn settled_grasp_full_length(bencher: divan::Bencher) {
    let hand = default_hand();
    let [l, r] = hand.rest_tips();
    let theta: Vec<f64> = [l, l, l, l, r, r, r, r].iter().flatten().copied().collect();
    bencher.bench_local(|| hand.rollout(divan::black_box(&theta), false).steps);
}

#[divan::bench(sample_count = 10, sample_size = 5)]
fn recorded_rollout(bencher: divan::Bencher) {
    let hand = default_hand();
    let ts = thetas(8);
    bencher.bench_local(|| hand.rollout(divan::black_box(&ts[0]), true).steps);
}
