//! Whether the successes of a rotation task form more than one family: sorts the successes of
//! uniform θ by where the left tip's end point p_l4 = (θ[6], θ[7]) lies in the paper's slice, and
//! measures how often the straight segment between two successes succeeds all along (7 interior
//! points), within a region and across regions, per bin of segment length. Two regions are
//! separate families when segments across them fail where segments of the same length within a
//! region succeed. Also counts successes whose tips end swapped (x_l > x_r), the paper's
//! swapped-finger family.
//!
//! `cargo run --release -p manifam-sim --example families -- [N] [SEED] [TASK] [PAIRS]`
//!
//! TASK is `a`, `b` or `c` (default `a`); PAIRS random partners per success (default 6).
//! Environment: `HAND` and `ROD=fit` as in `sample_tasks`; `RENDER=DIR` writes a filmstrip of
//! the first success of each region to DIR.
use manifam::{Evaluator, Task};
use manifam_sim::hand2d::Hand2d;
use rand::Rng as _;
use rayon::prelude::*;
use std::sync::Arc;

mod common;

/// Regions of the slice, by the left tip's end point (m).
const REGIONS: [&str; 4] = ["conventional", "top-right", "far-left", "elsewhere"];

fn region(theta: &[f64]) -> usize {
    let (x, y) = (theta[6], theta[7]);
    if x > -0.030 && y < 0.065 {
        0 // the left tip ends past the middle, low: the bulk of the successes
    } else if x > 0.012 && y > 0.090 {
        1 // the left finger leans across high, like the paper's top-right region
    } else if x < -0.060 {
        2 // the left finger pulled back outside its base
    } else {
        3
    }
}

/// Segment length bins, in Ω scaled to the unit cube.
const BINS: [f64; 4] = [0.0, 0.75, 1.25, 1.75];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20000);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let which = args.get(3).map(String::as_str).unwrap_or("a");
    let pairs_per: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(6);
    let hand = Arc::new(Hand2d::new(common::hand_params_from_env()).expect("hand settles"));
    let task = common::paper_task(hand.clone(), which);
    let space = task.space().clone();
    let mut rng = manifam::rng::from_seed(seed);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let rolls: Vec<_> = thetas.par_iter().map(|t| hand.rollout(t, false)).collect();
    let mut succ = Vec::new();
    let mut swapped = vec![0usize; REGIONS.len()];
    for (t, r) in thetas.iter().zip(&rolls) {
        if r.outcome(task.range_deg()).success {
            let g = region(t);
            if r.final_state[0] > r.final_state[2] {
                swapped[g] += 1;
            }
            succ.push((t.clone(), g));
        }
    }
    println!(
        "{}: {} successes of {n} uniform θ (seed {seed})",
        task.name(),
        succ.len()
    );
    for (g, name) in REGIONS.iter().enumerate() {
        let count = succ.iter().filter(|s| s.1 == g).count();
        println!(
            "  {name:>12}: {count:4} successes, {} with the tips ended swapped",
            swapped[g]
        );
    }
    if let Ok(dir) = std::env::var("RENDER") {
        for (g, name) in REGIONS.iter().enumerate() {
            if let Some((t, _)) = succ.iter().find(|s| s.1 == g) {
                let traj = hand.rollout(t, true).trajectory.expect("recorded");
                let path = std::path::Path::new(&dir).join(format!("{}-{name}.png", task.name()));
                manifam_sim::render::filmstrip_png(&traj, &path, 6).expect("filmstrip written");
                println!(
                    "  {name}: {} ({})",
                    path.display(),
                    t.iter()
                        .map(|x| format!("{x:.5}"))
                        .collect::<Vec<_>>()
                        .join(",")
                );
            }
        }
    }
    let width: Vec<f64> = space
        .upper()
        .iter()
        .zip(space.lower())
        .map(|(u, l)| u - l)
        .collect();
    let length = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .zip(&width)
            .map(|((x, y), w)| ((x - y) / w).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    println!(
        "  straight segments that succeed all along, by length (unit-cube Ω): {:?}",
        BINS
    );
    for (a, b) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)] {
        let from: Vec<&Vec<f64>> = succ.iter().filter(|s| s.1 == a).map(|s| &s.0).collect();
        let to: Vec<&Vec<f64>> = succ.iter().filter(|s| s.1 == b).map(|s| &s.0).collect();
        if from.is_empty() || to.len() < 1 + usize::from(a == b) {
            continue;
        }
        let mut pairs = Vec::new();
        for (i, p) in from.iter().enumerate() {
            for _ in 0..pairs_per {
                let j = rng.random_range(0..to.len());
                if a != b || j != i {
                    pairs.push((*p, to[j]));
                }
            }
        }
        if pairs.is_empty() {
            continue;
        }
        let passed: Vec<(f64, bool)> = pairs
            .par_iter()
            .map(|(p, q)| {
                let ok = (1..=7).all(|s| {
                    let f = s as f64 / 8.0;
                    let x: Vec<f64> = p
                        .iter()
                        .zip(q.iter())
                        .map(|(u, v)| u + f * (v - u))
                        .collect();
                    task.evaluate(&x).success
                });
                (length(p, q), ok)
            })
            .collect();
        let cells: Vec<String> = BINS
            .iter()
            .enumerate()
            .map(|(i, lo)| {
                let hi = BINS.get(i + 1).copied().unwrap_or(f64::INFINITY);
                let in_bin: Vec<bool> = passed
                    .iter()
                    .filter(|(l, _)| *l >= *lo && *l < hi)
                    .map(|p| p.1)
                    .collect();
                format!(
                    "{}/{}",
                    in_bin.iter().filter(|&&ok| ok).count(),
                    in_bin.len()
                )
            })
            .collect();
        println!(
            "  {:>12} – {:<12} {}",
            REGIONS[a],
            REGIONS[b],
            cells.join("  ")
        );
    }
}
