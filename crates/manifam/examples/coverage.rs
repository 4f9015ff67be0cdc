//! Measures how much of each test task's success region the chosen model covers.
//!
//! Per task and seed: the model's success rate on fresh samples (for a noisy task also the
//! noise-free rate, the success ceiling times the fraction of samples in the true region),
//! the modes receiving ≥ 1 % of the samples, the mode shares, the coverage
//! ([`manifam::testfns::coverage`]), the oracle's coverage ([`manifam::testfns::oracle`]) and
//! the run's evaluations.
//!
//! ```text
//! cargo run -p manifam --release --example coverage -- [--quick] [--seeds 1,2,3]
//!     [--tasks balls8,basins8] [--variant manifam|paper] [--m-set 8]
//! ```
//!
//! The success target is 0.97, or 0.85 for tasks whose evaluator fails at random inside the
//! region (`noisy-*`).

use manifam::pipeline::{run, NoHooks, PipelineParams, Variant};
use manifam::testfns::{builtin_known, coverage, mode_histogram, oracle, outcomes, KnownAnswer};

/// Fresh samples per measurement.
const N: usize = 4_000;

/// The success target for a task: 0.85 where 10 % of the region fails at random.
fn target(task: &dyn KnownAnswer) -> f64 {
    if task.success_ceiling() < 1.0 {
        0.85
    } else {
        0.97
    }
}

fn arg(args: &[String], key: &str) -> Option<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1).cloned())
}

fn list<T: std::str::FromStr>(text: &str) -> Vec<T> {
    text.split(',')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().ok().expect("a comma-separated list"))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let seeds: Vec<u64> = arg(&args, "--seeds").map_or(vec![1, 2, 3], |s| list(&s));
    let names: Option<Vec<String>> = arg(&args, "--tasks").map(|s| list(&s));
    let variant = match arg(&args, "--variant").as_deref() {
        Some("paper") => Variant::Paper,
        _ => Variant::Manifam,
    };
    let m_set: Vec<usize> = arg(&args, "--m-set").map_or(Vec::new(), |s| list(&s));
    println!("| task | seed | target | success rate | noise-free rate | modes ≥ 1 % | shares (true) | coverage | oracle | ratio | (m, k) | target met | evaluations |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for task in builtin_known() {
        if names
            .as_ref()
            .is_some_and(|n| !n.iter().any(|x| x == task.name()))
        {
            continue;
        }
        let c = target(task.as_ref());
        let oracle = oracle(task.as_ref(), c, N, 99).expect("oracle fit");
        eprintln!(
            "{}: d = {}, success fraction {:.5}, shares {:?}; oracle r = {:.4}, rate {:.3}, coverage {:.3}",
            task.name(),
            task.space().dim(),
            task.success_volume_fraction(),
            task.mode_shares(),
            oracle.r,
            oracle.success_rate,
            oracle.coverage
        );
        for &seed in &seeds {
            let base = if quick {
                PipelineParams::quick()
            } else {
                PipelineParams::default()
            };
            let params = PipelineParams {
                variant,
                c_succ_rate: c,
                m_set: m_set.clone(),
                ..base
            };
            let res = run(
                task.space(),
                task.as_ref(),
                &params,
                seed,
                task.name(),
                &mut NoHooks,
            )
            .expect("run");
            let Some(model) = res.model_candidate() else {
                println!(
                    "| {} | {seed} | {c} | no model | | | | | | | | | {} |",
                    task.name(),
                    res.evaluations
                );
                continue;
            };
            let pts = model
                .family
                .sample(N, None, &mut manifam::rng::from_seed(1_000 + seed))
                .expect("sample");
            let ok = outcomes(task.as_ref(), &pts);
            let rate = ok.iter().filter(|&&b| b).count() as f64 / N as f64;
            let hist = mode_histogram(task.as_ref(), &pts);
            let inside: f64 = hist[..task.n_modes()].iter().sum();
            let found = hist[..task.n_modes()]
                .iter()
                .filter(|&&s| s >= 0.01)
                .count();
            let shares: Vec<String> = hist[..task.n_modes()]
                .iter()
                .zip(task.mode_shares())
                .map(|(s, t)| format!("{:.0} ({:.0})", 100.0 * s, 100.0 * t))
                .collect();
            let cov = coverage(task.as_ref(), &pts, &ok, 2_000 + seed);
            println!(
                "| {} | {seed} | {c} | {rate:.3} | {:.3} | {found} / {} | {} | {cov:.3} | {:.3} | {:.2} | {}, {} | {} | {} |",
                task.name(),
                task.success_ceiling() * inside,
                task.n_modes(),
                shares.join(" / "),
                oracle.coverage,
                cov / oracle.coverage,
                model.m,
                model.k,
                res.best.is_some(),
                res.evaluations
            );
        }
    }
}
