//! Convergence of the 2-D hand's outcomes in the numerical settings: success labels flipped among
//! the successes, and the median change of the final angle, when the step halves, the joints
//! per finger double or the solver sweeps double.
//!
//! `cargo run --release -p manifam-sim --example convergence -- [N] [SEED]`
//!
//! `HAND='{"segments": 12}'` overrides fields of the default `HandParams` for the reference
//! setting; each refinement starts from it. `ALSO='{"foam_modulus": 3e5}'` adds one more
//! comparison, the reference with those fields changed (to see how sensitive the labels are to a
//! physical parameter). `REFINE=2N` (a comma-separated list of `h/2`, `2N`, `2 sweeps`) runs only
//! those refinements. A flip counts θ that succeed in one setting and not the other; the share
//! is of the θ that succeed in either.
use manifam::Task;
use manifam_sim::hand2d::{Hand2d, HandParams, Rollout};
use manifam_sim::tasks::Rotate2d;
use rand::Rng as _;
use rayon::prelude::*;

mod common;

fn run(p: &HandParams, thetas: &[Vec<f64>]) -> Vec<Rollout> {
    let hand = Hand2d::new(p.clone()).expect("hand settles");
    thetas.par_iter().map(|t| hand.rollout(t, false)).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let base = common::hand_params_from_env();
    let hand = std::sync::Arc::new(Hand2d::new(base.clone()).expect("hand settles"));
    let tasks = Rotate2d::paper_tasks(hand);
    let space = tasks[0].space().clone();
    let mut rng = manifam::rng::from_seed(seed);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let t0 = std::time::Instant::now();
    let reference = run(&base, &thetas);
    println!(
        "reference N = {}, h = {} s, sweeps = {}: {n} rollouts in {:.1} s",
        base.segments,
        base.time_step,
        base.solver_sweeps,
        t0.elapsed().as_secs_f64()
    );
    let mut variants = vec![
        (
            "h/2",
            HandParams {
                time_step: base.time_step / 2.0,
                frame_interval: 2 * base.frame_interval,
                ..base.clone()
            },
        ),
        (
            "2N",
            HandParams {
                segments: 2 * base.segments,
                ..base.clone()
            },
        ),
        (
            "2 sweeps",
            HandParams {
                solver_sweeps: 2 * base.solver_sweeps,
                ..base.clone()
            },
        ),
    ];
    if let Ok(only) = std::env::var("REFINE") {
        let only: Vec<&str> = only.split(',').map(str::trim).collect();
        for name in &only {
            assert!(
                ["h/2", "2N", "2 sweeps"].contains(name),
                "REFINE: unknown refinement {name:?}; use h/2, 2N or 2 sweeps"
            );
        }
        variants.retain(|(name, _)| only.contains(name));
    }
    if let Ok(also) = std::env::var("ALSO") {
        let mut v = serde_json::to_value(&base).expect("params serialise");
        let o: serde_json::Value = serde_json::from_str(&also).expect("ALSO must be a JSON object");
        for (k, x) in o.as_object().expect("ALSO must be a JSON object") {
            assert!(v.get(k).is_some(), "unknown HandParams field {k}");
            v[k] = x.clone();
        }
        variants.push(("ALSO", serde_json::from_value(v).expect("valid HandParams")));
    }
    for (name, p) in variants {
        let other = run(&p, &thetas);
        for task in &tasks {
            let r = task.range_deg();
            let (mut flips, mut union, mut succ) = (0, 0, 0);
            let mut d = Vec::new();
            for (a, b) in reference.iter().zip(&other) {
                let (sa, sb) = (a.outcome(r).success, b.outcome(r).success);
                succ += sa as usize;
                if sa || sb {
                    union += 1;
                    flips += (sa != sb) as usize;
                    if let (Some(x), Some(y)) = (a.final_angle_deg, b.final_angle_deg) {
                        d.push((x - y).abs());
                    }
                }
            }
            d.sort_by(f64::total_cmp);
            let med = d.get(d.len() / 2).copied().unwrap_or(f64::NAN);
            println!(
                "{name:9} {}: {flips} flips of {union} successes in either ({:.1}%), {succ} reference successes, median |Δβ| {med:.3}°",
                task.name(),
                100.0 * flips as f64 / union.max(1) as f64
            );
        }
    }
}
