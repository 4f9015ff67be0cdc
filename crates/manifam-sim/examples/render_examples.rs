//! Finds successful θ for each task by uniform sampling and renders them.
//!
//! `cargo run --release -p manifam-sim --example render_examples -- OUT_DIR [N] [SEED]`
//! writes `OUT_DIR/rotate2d-{a,b,c}.png` (filmstrip), `.gif` (animation) and
//! `OUT_DIR/rotate2d-a-overlay.gif` (several successes of task A overlaid), and prints the
//! successes' left end points p_l4 = (θ[6], θ[7]).
use manifam::Task;
use manifam_sim::render;
use manifam_sim::tasks::{default_hand, Rotate2d};
use rand::Rng as _;
use rayon::prelude::*;
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(args.get(1).expect("give an output directory"));
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3000);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    std::fs::create_dir_all(&out).expect("create the output directory");
    let hand = default_hand();
    let tasks = Rotate2d::paper_tasks(hand.clone());
    let space = tasks[0].space().clone();
    let mut rng = manifam::rng::from_seed(seed);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let rolls: Vec<_> = thetas.par_iter().map(|t| hand.rollout(t, false)).collect();
    for task in &tasks {
        let succ: Vec<&Vec<f64>> = thetas
            .iter()
            .zip(&rolls)
            .filter(|(_, r)| r.outcome(task.range_deg()).success)
            .map(|(t, _)| t)
            .collect();
        println!("{}: {} successes of {n}", task.name(), succ.len());
        for t in &succ {
            println!(
                "  p_l4 = ({:.1}, {:.1}) mm, p_r4 = ({:.1}, {:.1}) mm",
                t[6] * 1e3,
                t[7] * 1e3,
                t[14] * 1e3,
                t[15] * 1e3
            );
        }
        if let Some(t) = succ.first() {
            let (_, r) = task.record(t);
            let tr = r.trajectory.unwrap();
            render::filmstrip_png(&tr, &out.join(format!("{}.png", task.name())), 6).unwrap();
            render::animation_gif(&tr, &out.join(format!("{}.gif", task.name()))).unwrap();
        }
        if task.name() == "rotate2d-a" && succ.len() > 1 {
            let trs: Vec<_> = succ
                .iter()
                .take(6)
                .map(|t| task.record(t).1.trajectory.unwrap())
                .collect();
            render::overlay_gif(&trs, &out.join("rotate2d-a-overlay.gif")).unwrap();
        }
    }
}
