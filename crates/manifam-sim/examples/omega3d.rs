//! Does Ω contain the successful region of `rotate3d`? Samples θ uniformly in Ω, and for every
//! dimension reports the share of the successes lying in the outer 2.5 % of its range at each
//! end. A uniform spread puts 5 % there (both ends); a share above 3× that (15 %) means the
//! successes pile up against a bound and Ω cuts the region off.
//!
//! `cargo run --release -p manifam-sim --example omega3d -- [N] [SEED] [TASK]`
use manifam::{Evaluator, Task};
use manifam_sim::tasks3d::{default_hand3d, Rotate3d};
use rand::Rng as _;
use rayon::prelude::*;
use std::collections::BTreeMap;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let name = args.get(3).map(String::as_str).unwrap_or("rotate3d");
    let task = Rotate3d::paper_tasks(default_hand3d())
        .into_iter()
        .find(|t| t.name() == name)
        .expect("task is rotate3d or rotate3d-wide");
    let space = task.space().clone();
    let mut rng = manifam::rng::from_seed(seed);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| {
            let u: Vec<f64> = (0..space.dim()).map(|_| rng.random::<f64>()).collect();
            space.from_unit(&u)
        })
        .collect();
    let outcomes: Vec<_> = thetas.par_iter().map(|t| task.evaluate(t)).collect();
    let mut labels = BTreeMap::new();
    for o in &outcomes {
        *labels
            .entry(o.display_label().to_string())
            .or_insert(0usize) += 1;
    }
    let succ: Vec<&Vec<f64>> = thetas
        .iter()
        .zip(&outcomes)
        .filter(|(_, o)| o.success)
        .map(|(t, _)| t)
        .collect();
    println!(
        "{name}: {} of {n} uniform θ succeed ({:.2} %), labels {labels:?}",
        succ.len(),
        100.0 * succ.len() as f64 / n as f64
    );
    if succ.is_empty() {
        return;
    }
    let mut worst: f64 = 0.0;
    println!("dim    low 2.5 %  high 2.5 %  both   (uniform: 5 %, limit 15 %)");
    for j in 0..space.dim() {
        let (lo, hi) = (space.lower()[j], space.upper()[j]);
        let band = 0.025 * (hi - lo);
        let low = succ.iter().filter(|t| t[j] < lo + band).count();
        let high = succ.iter().filter(|t| t[j] > hi - band).count();
        let share = (low + high) as f64 / succ.len() as f64;
        worst = worst.max(share);
        println!(
            "{:5}  {low:9}  {high:10}  {:5.1} %{}",
            space.names()[j],
            100.0 * share,
            if share > 0.15 { "  PILES UP" } else { "" }
        );
    }
    println!("largest edge share {:.1} %", 100.0 * worst);
    for t in &succ {
        let mm: Vec<String> = t.iter().map(|x| format!("{:.1}", x * 1e3)).collect();
        println!("success θ (mm): {}", mm.join(" "));
    }
}
