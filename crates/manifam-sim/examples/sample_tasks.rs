//! Success fractions and failure labels of uniform θ for the three rotation tasks.
//!
//! `cargo run --release -p manifam-sim --example sample_tasks -- [N] [SEED]`
//!
//! Environment: `HAND='{"middle_finger_length": 0.03}'` overrides fields of the default
//! `HandParams` (`ROD=fit` refits the rod to the changed hand); `WS=x_min,x_max,y_min,y_max`
//! replaces the left tip's box of Ω (the right one is its mirror image).
//!
//! Checks that Ω holds the successes (`tasks::edge_shares`): exits with status 1 when, for some
//! task and dimension, the successes in the outer 2.5% of the range on either side reach 15%.
use manifam::{Evaluator, Task};
use manifam_sim::hand2d::{labels, Hand2d};
use manifam_sim::tasks::{edge_shares, Rotate2d, EDGE_BAND, EDGE_SHARE_LIMIT};
use rand::Rng as _;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;

mod common;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let hand = Arc::new(Hand2d::new(common::hand_params_from_env()).expect("hand settles"));
    println!("rest tips {:?}", hand.rest_tips());
    let tasks = Rotate2d::paper_tasks(hand.clone());
    let mut space = tasks[0].space().clone();
    if let Ok(ws) = std::env::var("WS") {
        let v: Vec<f64> = ws.split(',').map(|x| x.parse().unwrap()).collect();
        space = manifam_sim::tasks::Workspace::uniform([v[0], v[1], v[2], v[3]]).space();
    }
    println!(
        "left box {:?} {:?}",
        &space.lower()[..2],
        &space.upper()[..2]
    );
    let mut rng = manifam::rng::from_seed(seed);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let t0 = std::time::Instant::now();
    let rolls: Vec<_> = thetas.par_iter().map(|t| hand.rollout(t, false)).collect();
    let dt = t0.elapsed().as_secs_f64();
    println!("{n} rollouts in {dt:.2} s ({:.0}/s)", n as f64 / dt);
    let mut raw: BTreeMap<&str, usize> = BTreeMap::new();
    for r in &rolls {
        *raw.entry(r.label).or_default() += 1;
    }
    println!("rollout labels {raw:?}");
    let mut hist = [0usize; 24];
    for r in &rolls {
        if r.label == labels::HELD {
            let b = r.final_angle_deg.unwrap();
            let i = (((b + 180.0) / 15.0).floor() as isize).clamp(0, 23) as usize;
            hist[i] += 1;
        }
    }
    println!("held angle histogram (15° bins from -180): {hist:?}");
    let mut crowded = 0;
    for task in &tasks {
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let mut succ = Vec::new();
        let mut swapped = 0;
        for (t, r) in thetas.iter().zip(&rolls) {
            let o = r.outcome(task.range_deg());
            *counts.entry(o.display_label().to_string()).or_default() += 1;
            if o.success {
                succ.push(t.clone());
                if r.final_state[0] > r.final_state[2] {
                    swapped += 1;
                }
            }
        }
        let _ = task.evaluate(&thetas[0]);
        println!(
            "{}: success {:.2}% {counts:?}",
            task.name(),
            100.0 * succ.len() as f64 / n as f64
        );
        let past = succ.iter().filter(|t| t[6] > 0.0).count();
        println!("   successes with p_l4x > 0 (left end point past the centre): {past}; with the tips swapped at the end (x_l > x_r): {swapped}");
        // Successes in the paper's slice (θ[6], θ[7]) = p_l4 on an 8 × 6 grid over Ω (top row = high y).
        let (lo, hi) = (space.lower(), space.upper());
        let mut grid = [[0usize; 8]; 6];
        let mut crossed = 0;
        for t in &succ {
            let i = (((t[6] - lo[6]) / (hi[6] - lo[6]) * 8.0) as usize).min(7);
            let j = (((t[7] - lo[7]) / (hi[7] - lo[7]) * 6.0) as usize).min(5);
            grid[5 - j][i] += 1;
            if t[6] > t[14] {
                crossed += 1;
            }
        }
        println!(
            "   slice p_l4 (x → right, y ↑), {crossed} with crossed end targets p_l4x > p_r4x:"
        );
        for row in grid {
            println!(
                "   {}",
                row.iter().map(|c| format!("{c:5}")).collect::<String>()
            );
        }
        // Does Ω hold the successful region? For each dimension, the share of successes in the
        // outer 2.5% of its range on either side (a uniform spread puts 5% there; 15% is the
        // limit docs/hand2d.md sets).
        let shares = edge_shares(&space, &succ);
        println!(
            "   % of successes in the outer 2.5% per side, by dimension: {}",
            shares
                .iter()
                .enumerate()
                .map(|(d, p)| format!("{}={:.0}", space.names()[d], 100.0 * p))
                .collect::<Vec<_>>()
                .join(" ")
        );
        for (d, p) in shares.iter().enumerate() {
            if *p >= EDGE_SHARE_LIMIT {
                let w = hi[d] - lo[d];
                let low = succ.iter().filter(|t| t[d] < lo[d] + EDGE_BAND * w).count();
                println!(
                    "   {} crowds its bounds: {:.0}% ({low} at the lower, {} at the upper)",
                    space.names()[d],
                    100.0 * p,
                    (p * succ.len() as f64).round() as usize - low
                );
                crowded += 1;
            }
        }
        for t in succ.iter().take(3) {
            println!(
                "   {:?}",
                t.iter().map(|x| (x * 1000.0).round()).collect::<Vec<_>>()
            );
        }
    }
    if crowded > 0 {
        println!("Ω cuts the successes off in {crowded} (task, dimension) pairs (share ≥ {EDGE_SHARE_LIMIT})");
        std::process::exit(1);
    }
    println!("Ω holds the successes: every share below {EDGE_SHARE_LIMIT}");
}
