//! How thick the success regions of the 2-D hand tasks are: samples uniform θ, keeps the
//! successes, and measures how often perturbed copies θ + N(0, (s·width)²) still succeed, for a
//! few noise levels s (a fraction of each bound's width), with the labels of the failures. Also
//! reports how still the rod is at the end of the successes.
//!
//! `cargo run --release -p manifam-sim --example robustness -- [N] [SEED] [TASK] [COPIES]`
//!
//! TASK is `a`, `b` or `c` (default `a`). Environment: `HAND='{"friction": 1.0}'` overrides fields
//! of the default `HandParams` (JSON), to compare scene variants on the same θ (`ROD=fit` refits the rod); `LEVELS=0.01,0.03`
//! sets the noise levels s; `WS=x_min,x_max,y_min,y_max` replaces the left tip's box of Ω;
//! `DIMS=6,7,14,15` perturbs only those coordinates; `SHOW=DEG` prints, per level, a success and a
//! copy whose final angle moved more than DEG degrees, and three successes all of whose copies
//! succeeded (for `manifam render`).
use manifam::{Outcome, ParamSpace, Task};
use manifam_sim::hand2d::Hand2d;
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;

mod common;

/// The values at `fractions` of `values` (sorted here), or `None` when there are none.
fn quantiles(values: &mut [f64], fractions: &[f64]) -> Option<Vec<f64>> {
    values.sort_by(f64::total_cmp);
    (!values.is_empty()).then(|| {
        fractions
            .iter()
            .map(|f| values[((values.len() - 1) as f64 * f) as usize])
            .collect()
    })
}

/// Ω, with the left tip's box replaced by `WS=x_min,x_max,y_min,y_max` when set.
fn space_of(task: &dyn Task) -> ParamSpace {
    match std::env::var("WS") {
        Ok(ws) => {
            let v: Vec<f64> = ws
                .split(',')
                .map(|x| x.parse().expect("WS: x_min,x_max,y_min,y_max"))
                .collect();
            manifam_sim::tasks::Workspace::uniform([v[0], v[1], v[2], v[3]]).space()
        }
        Err(_) => task.space().clone(),
    }
}

/// The noise width of each coordinate: Ω's width, or 0 outside `DIMS=6,7,14,15` when set.
fn noise_widths(space: &ParamSpace) -> Vec<f64> {
    let mut width = space.widths();
    if let Ok(d) = std::env::var("DIMS") {
        let keep: Vec<usize> = d
            .split(',')
            .map(|x| x.parse().expect("DIMS: indices"))
            .collect();
        for (i, w) in width.iter_mut().enumerate() {
            if !keep.contains(&i) {
                *w = 0.0;
            }
        }
    }
    width
}

/// How still the rod is at the end of the successes: rotation over the last 0.1 s.
fn print_stillness(hand: &Hand2d, succ: &[&Vec<f64>], time_step: f64) {
    let mut drift: Vec<f64> = succ
        .par_iter()
        .map(|t| {
            let r = hand.rollout(t, true);
            let st = &r.trajectory.expect("recorded").states;
            let k = (0.1 / time_step).round() as usize;
            (st[st.len() - 1][8] - st[st.len() - 1 - k][8])
                .to_degrees()
                .abs()
        })
        .collect();
    if let Some(q) = quantiles(&mut drift, &[0.5, 0.9, 1.0]) {
        println!(
            "  |Δβ| over the last 0.1 s of successes (°): median {:.3}, 90% {:.3}, max {:.3}",
            q[0], q[1], q[2]
        );
    }
}

/// Where in the range the successes' final angles fall (6 bins from lo to hi).
fn print_final_angles(hand: &Hand2d, thetas: &[Vec<f64>], outs: &[Outcome], range: (f64, f64)) {
    let mut hist = [0usize; 6];
    for b in thetas
        .iter()
        .zip(outs)
        .filter(|(_, o)| o.success)
        .filter_map(|(t, _)| hand.rollout(t, false).final_angle_deg)
    {
        hist[(((b - range.0) / (range.1 - range.0) * 6.0) as usize).min(5)] += 1;
    }
    println!("  final angles of successes, 6 bins over {range:?}: {hist:?}");
}

/// Formats θ for `manifam render`.
fn fmt_theta(t: &[f64]) -> String {
    t.iter()
        .map(|x| format!("{x:.5}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// The perturbed copies of the successes at noise level `s` and what they do.
#[allow(clippy::too_many_arguments)]
fn noise_level(
    hand: &Hand2d,
    space: &ParamSpace,
    succ: &[&Vec<f64>],
    width: &[f64],
    range: (f64, f64),
    s: f64,
    seed: u64,
    copies: usize,
) {
    let mut prng = manifam::rng::from_seed(seed ^ 0x9e37_79b9 ^ s.to_bits());
    let mut pert = Vec::with_capacity(succ.len() * copies);
    for t in succ {
        for _ in 0..copies {
            let p: Vec<f64> = t
                .iter()
                .zip(width)
                .enumerate()
                .map(|(i, (x, w))| {
                    let z: f64 = StandardNormal.sample(&mut prng);
                    (x + s * w * z).clamp(space.lower()[i], space.upper()[i])
                })
                .collect();
            pert.push(p);
        }
    }
    let rolls: Vec<_> = pert.par_iter().map(|t| hand.rollout(t, false)).collect();
    let po: Vec<_> = rolls.iter().map(|r| r.outcome(range)).collect();
    // How far the final angle of a held copy moves from its original's.
    let base: Vec<f64> = succ
        .par_iter()
        .map(|t| hand.rollout(t, false).final_angle_deg.unwrap_or(f64::NAN))
        .collect();
    let mut dev: Vec<f64> = rolls
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.final_angle_deg.map(|b| (b - base[i / copies]).abs()))
        .collect();
    if let Ok(show) = std::env::var("SHOW") {
        let limit: f64 = show.parse().unwrap_or(15.0);
        // One original and a copy of it whose final angle moved by more than SHOW°, for rendering.
        if let Some((i, _)) = rolls.iter().enumerate().find(|(i, r)| {
            r.final_angle_deg
                .is_some_and(|b| (b - base[i / copies]).abs() > limit)
        }) {
            println!(
                "  orig {} β {:.1}\n  copy {} β {:.1}",
                fmt_theta(succ[i / copies]),
                base[i / copies],
                fmt_theta(&pert[i]),
                rolls[i].final_angle_deg.unwrap()
            );
        }
        for (j, _) in po
            .chunks(copies)
            .enumerate()
            .filter(|(_, c)| c.iter().all(|o| o.success))
            .take(3)
        {
            println!("  robust {} β {:.1}", fmt_theta(succ[j]), base[j]);
        }
    }
    if let Some(q) = quantiles(&mut dev, &[0.5, 0.75, 0.9]) {
        println!(
            "  s = {:6.4}%: |β_copy − β_orig| (°) median {:.2}, 75% {:.2}, 90% {:.2}",
            100.0 * s,
            q[0],
            q[1],
            q[2]
        );
    }
    let mut fl: BTreeMap<String, usize> = BTreeMap::new();
    for o in po.iter().filter(|o| !o.success) {
        *fl.entry(o.display_label().to_string()).or_default() += 1;
    }
    let kept = po.iter().filter(|o| o.success).count();
    // Share of successes whose copies keep succeeding at least 80% of the time.
    let robust = po
        .chunks(copies)
        .filter(|c| c.iter().filter(|o| o.success).count() * 5 >= copies * 4)
        .count();
    println!(
        "  s = {:6.4}%: {:.1}% of {} copies succeed; {:.1}% of successes keep ≥80%; failures {fl:?}",
        100.0 * s,
        100.0 * kept as f64 / po.len().max(1) as f64,
        po.len(),
        100.0 * robust as f64 / succ.len().max(1) as f64
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(4000);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let which = args.get(3).map(String::as_str).unwrap_or("a");
    let copies: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(10);
    let params = common::hand_params_from_env();
    let hand = Arc::new(Hand2d::new(params.clone()).expect("hand settles"));
    let task = common::paper_task(hand.clone(), which);
    let space = space_of(&task);
    let range = task.range_deg();
    let mut rng = manifam::rng::from_seed(seed);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let t0 = std::time::Instant::now();
    let outs: Vec<_> = thetas
        .par_iter()
        .map(|t| hand.rollout(t, false).outcome(range))
        .collect();
    let dt = t0.elapsed().as_secs_f64();
    let mut labels: BTreeMap<String, usize> = BTreeMap::new();
    for o in &outs {
        *labels.entry(o.display_label().to_string()).or_default() += 1;
    }
    let succ: Vec<&Vec<f64>> = thetas
        .iter()
        .zip(&outs)
        .filter(|(_, o)| o.success)
        .map(|(t, _)| t)
        .take(300)
        .collect();
    let n_succ = outs.iter().filter(|o| o.success).count();
    println!(
        "{}: {n} uniform θ in {dt:.1} s ({:.0}/s): {n_succ} successes ({:.2}%) {labels:?}",
        task.name(),
        n as f64 / dt,
        100.0 * n_succ as f64 / n as f64
    );
    print_stillness(&hand, &succ, params.time_step);
    print_final_angles(&hand, &thetas, &outs, range);
    let width = noise_widths(&space);
    let levels: Vec<f64> = match std::env::var("LEVELS") {
        Ok(l) => l
            .split(',')
            .map(|x| x.parse().expect("LEVELS: comma-separated fractions"))
            .collect(),
        Err(_) => vec![0.01, 0.03, 0.05, 0.10],
    };
    for s in levels {
        noise_level(&hand, &space, &succ, &width, range, s, seed, copies);
    }
}
