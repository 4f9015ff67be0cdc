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
//! is of the θ that succeed in either. `FLIPS=1` prints every flipped θ: its index, the label
//! (why the rollout ended: `held`, `lost_contact`, `dropped`, `finger_collision`) and final angle
//! in both settings, the steps run, and a class: `threshold` when both hold the rod and the angles
//! differ by less than 2° (an outcome at the range's bound, moved across it), `angle` when both
//! hold it with angles further apart, and `ending` when the rollouts ended differently (a contact
//! lost, the rod dropped, fingers collided).
use manifam::Task;
use manifam_sim::hand2d::{labels, Hand2d, HandParams, Rollout};
use manifam_sim::tasks::Rotate2d;
use rand::Rng as _;
use rayon::prelude::*;

mod common;

fn run(p: &HandParams, thetas: &[Vec<f64>]) -> Vec<Rollout> {
    let hand = Hand2d::new(p.clone()).expect("hand settles");
    thetas.par_iter().map(|t| hand.rollout(t, false)).collect()
}

/// Kinds of flip: an angle moved across a bound by under 2°, moved further, a different ending.
const CLASSES: [&str; 3] = ["threshold", "angle", "ending"];

fn flip_class(a: &Rollout, b: &Rollout) -> usize {
    match (a.label, b.label, a.final_angle_deg, b.final_angle_deg) {
        (la, lb, Some(x), Some(y)) if la == lb && la == labels::HELD => {
            if (x - y).abs() < 2.0 {
                0
            } else {
                1
            }
        }
        _ => 2,
    }
}

fn angle(r: &Rollout) -> String {
    r.final_angle_deg.map_or("–".into(), |b| format!("{b:.2}°"))
}

/// When the two settings' rod angles first part by more than 1° (their drawing frames are 20 ms
/// apart in both, since `frame_interval` scales with the step), and the largest gap before one
/// rollout ends.
fn divergence(a: &Hand2d, b: &Hand2d, theta: &[f64]) -> String {
    let (ta, tb) = (a.rollout(theta, true), b.rollout(theta, true));
    let (fa, fb) = (ta.trajectory.unwrap().frames, tb.trajectory.unwrap().frames);
    let gaps: Vec<(f64, f64)> = fa
        .iter()
        .zip(&fb)
        .map(|(x, y)| (x.time, (x.rod[2] - y.rod[2]).abs().to_degrees()))
        .collect();
    let max = gaps.iter().map(|g| g.1).fold(0.0, f64::max);
    match gaps.iter().find(|g| g.1 > 1.0) {
        Some((t, _)) => format!("angles part by 1° at t = {t:.2} s, at most {max:.1}°"),
        None => format!("angles within 1° throughout (at most {max:.2}°)"),
    }
}

fn main() {
    let show_flips = std::env::var("FLIPS").is_ok_and(|v| v == "1");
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
    let mut variants = base.refinements().to_vec();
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
    let base_hand = Hand2d::new(base.clone()).expect("hand settles");
    for (name, p) in variants {
        let other_hand = Hand2d::new(p.clone()).expect("hand settles");
        let other = run(&p, &thetas);
        for task in &tasks {
            let r = task.range_deg();
            let (mut flips, mut union, mut succ) = (0, 0, 0);
            let mut d = Vec::new();
            let mut classes = [0usize; 3];
            for (i, (a, b)) in reference.iter().zip(&other).enumerate() {
                let (sa, sb) = (a.outcome(r).success, b.outcome(r).success);
                succ += sa as usize;
                if sa || sb {
                    union += 1;
                    flips += (sa != sb) as usize;
                    if sa != sb {
                        let class = flip_class(a, b);
                        classes[class] += 1;
                        if show_flips {
                            println!(
                                "  flip {} θ#{i}: {} {} ({} steps) → {} {} ({} steps): {}, {}",
                                task.name(),
                                a.label,
                                angle(a),
                                a.steps,
                                b.label,
                                angle(b),
                                b.steps,
                                CLASSES[class],
                                divergence(&base_hand, &other_hand, &thetas[i])
                            );
                        }
                    }
                    if let (Some(x), Some(y)) = (a.final_angle_deg, b.final_angle_deg) {
                        d.push((x - y).abs());
                    }
                }
            }
            d.sort_by(f64::total_cmp);
            let med = d.get(d.len() / 2).copied().unwrap_or(f64::NAN);
            println!(
                "{name:9} {}: {flips} flips of {union} successes in either ({:.1}%; {} threshold, {} angle, {} ending), {succ} reference successes, median |Δβ| {med:.3}°",
                task.name(),
                100.0 * flips as f64 / union.max(1) as f64,
                classes[0],
                classes[1],
                classes[2]
            );
        }
    }
}
