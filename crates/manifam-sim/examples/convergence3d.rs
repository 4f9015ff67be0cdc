//! Convergence of `rotate3d` over 300 θ (validation check 7 at the size the issue asks for):
//! halving h, doubling the joints N and doubling the sweeps (with a tenfold tighter stopping
//! tolerance) each against the production scene: flips among the successes (failures turning
//! into successes count too) and the median and largest |Δangle| over the successes.
//!
//! `cargo run --release -p manifam-sim --example convergence3d -- [N] [SEED] [KEY=VALUE ...]`
//!
//! The θ set is `tasks3d::convergence_thetas(N, SEED)` (default 300 θ, seed 1): the sample
//! successes and copies nudged by up to ±1 mm per tendon, as `tests/hand3d_task_convergence.rs`
//! uses. Keys set the production scene as in
//! `profile_rollouts3d` (`dt`, `segments`, `sweeps`, `tol`, `hold`, `ramp`).
use manifam_sim::hand3d::scene::{Hand3d, SceneParams};
use manifam_sim::tasks3d::{convergence_thetas, Rotate3d};
use rayon::prelude::*;
use std::sync::Arc;

fn set(p: &mut SceneParams, key: &str, value: &str) {
    let v: f64 = value.parse().expect("numeric value");
    match key {
        "dt" => p.dt = v,
        "segments" => p.segments = v as usize,
        "sweeps" => p.sweeps = v as usize,
        "tol" => p.solver_tolerance = v,
        "hold" => p.hold_time = v,
        "ramp" => p.ramp_time = v,
        _ => panic!("unknown key {key}"),
    }
}

/// (success, angle in degrees, steps) of every θ.
fn run(p: &SceneParams, thetas: &[Vec<f64>]) -> Vec<(bool, f64, usize)> {
    let task = Rotate3d::new(
        "rotate3d",
        Arc::new(Hand3d::new(p.clone()).unwrap()),
        (18.0, 36.0),
    )
    .unwrap();
    thetas
        .par_iter()
        .map(|t| {
            let (o, r) = task.record(t, None);
            (o.success, r.angle_deg, r.steps)
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(300);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut base = SceneParams::default();
    for kv in args.iter().skip(3) {
        let (k, v) = kv.split_once('=').expect("KEY=VALUE");
        set(&mut base, k, v);
    }
    let thetas = convergence_thetas(n, seed);
    let t0 = std::time::Instant::now();
    let prod = run(&base, &thetas);
    let succ: Vec<usize> = (0..n).filter(|&i| prod[i].0).collect();
    let steps: usize = prod.iter().map(|r| r.2).sum();
    println!(
        "production (h = {} ms, N = {}, {} sweeps, tolerance {:e} m/s): {} successes of {n}, {:.0} steps per rollout ({:.1} s)",
        base.dt * 1e3,
        base.segments,
        base.sweeps,
        base.solver_tolerance,
        succ.len(),
        steps as f64 / n as f64,
        t0.elapsed().as_secs_f64()
    );
    let variants = base.refinements();
    for (name, p) in variants {
        let other = run(&p, &thetas);
        let lost = succ.iter().filter(|&&i| !other[i].0).count();
        let gained = (0..n).filter(|&i| !prod[i].0 && other[i].0).count();
        let mut d: Vec<f64> = succ
            .iter()
            .map(|&i| (other[i].1 - prod[i].1).abs())
            .collect();
        d.sort_by(f64::total_cmp);
        let flips = lost + gained;
        println!(
            "{name}: {flips} flips ({lost} lost, {gained} gained) of {} successes = {:.1} %, |Δangle| median {:.3}°, 90 % {:.3}°, max {:.3}°",
            succ.len(),
            100.0 * flips as f64 / succ.len().max(1) as f64,
            d.get(d.len() / 2).copied().unwrap_or(f64::NAN),
            d.get(9 * d.len() / 10).copied().unwrap_or(f64::NAN),
            d.last().copied().unwrap_or(f64::NAN)
        );
    }
}
