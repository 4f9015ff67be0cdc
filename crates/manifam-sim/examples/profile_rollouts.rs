//! Runs rollouts of uniform θ on one thread, for profiling.
//!
//! `cargo run --release -p manifam-sim --example profile_rollouts -- [N]`; `HAND='{"segments":
//! 16}'` changes fields of the default `HandParams`.
use manifam_sim::hand2d::Hand2d;
use manifam_sim::tasks::builtin_tasks;
use rand::Rng as _;

mod common;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let tasks = builtin_tasks();
    let space = tasks[0].space().clone();
    let hand = Hand2d::new(common::hand_params_from_env()).expect("hand settles");
    let mut rng = manifam::rng::from_seed(3);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let t0 = std::time::Instant::now();
    let mut steps = 0;
    for t in &thetas {
        steps += hand.rollout(t, false).steps;
    }
    let dt = t0.elapsed().as_secs_f64();
    let mut w = hand.initial_world().clone();
    let mut rows = 0;
    for _ in 0..100 {
        w.step();
        rows += w.active_rows();
    }
    println!("rows per step at rest: {}", rows as f64 / 100.0);
    println!(
        "{n} rollouts, {steps} steps in {dt:.3} s: {:.1} rollouts/s, {:.2} µs/step",
        n as f64 / dt,
        dt * 1e6 / steps as f64
    );
}
