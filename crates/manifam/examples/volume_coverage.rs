//! Coverage of the success-volume interval on the test tasks with a known volume, printed for
//! docs/method.md:
//! `cargo run -p manifam --release --example volume_coverage -- [SEEDS] [EVALUATIONS] [quick]`
//! (default 20 seeds, 20 000 extra evaluations, the default pipeline; `quick` builds each model
//! with `PipelineParams::quick()`). `VOLUME_SCALES=2,4,8`, `VOLUME_UNIFORM=0.1` and
//! `VOLUME_FITTED=0` set the other
//! volume parameters (defaults: `VolumeParams::default()`); `TASKS=ring6,balls8` picks tasks.
//!
//! For each task and seed the pipeline runs, then the volume step estimates the success volume
//! around the model handed out; the table counts the seeds whose 95 % interval holds the true
//! fraction and gives the half-width relative to the truth, the relative variance per draw
//! n·SE²/V̂² the interval implies and the effective sample size n / (1 + n·SE²/V̂²) (Kish's
//! (Σw)²/Σw² over all n draws, up to the stratification). A half-width of 3 % at 95 % needs
//! n·SE²/V̂² ≤ n·(0.03/1.96)², 4.7 at n = 20 000, i.e. an effective sample size of at least 3 500.

use manifam::pipeline::{run, NoHooks, PipelineParams, VolumeParams};
use manifam::testfns::{annulus10, balls8, basins8, regions12, ring6, KnownAnswer};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: u64 = args.first().map_or(20, |s| s.parse().expect("SEEDS"));
    let evaluations: usize = args
        .get(1)
        .map_or(20_000, |s| s.parse().expect("EVALUATIONS"));
    let quick = args.iter().any(|a| a == "quick");
    let tasks: Vec<Box<dyn KnownAnswer>> = vec![
        Box::new(ring6()),
        Box::new(balls8()),
        Box::new(basins8()),
        Box::new(annulus10()),
        Box::new(regions12()),
    ];
    let base = if quick {
        PipelineParams::quick()
    } else {
        PipelineParams::default()
    };
    let mut volume = VolumeParams {
        evaluations,
        ..VolumeParams::default()
    };
    if let Ok(s) = std::env::var("VOLUME_SCALES") {
        volume.scales = s
            .split(',')
            .map(|v| v.parse().expect("VOLUME_SCALES"))
            .collect();
    }
    if let Ok(s) = std::env::var("VOLUME_UNIFORM") {
        volume.uniform_share = s.parse().expect("VOLUME_UNIFORM");
    }
    if let Ok(s) = std::env::var("VOLUME_FITTED") {
        volume.fitted_share = s.parse().expect("VOLUME_FITTED");
    }
    let params = PipelineParams { volume, ..base };
    let only = std::env::var("TASKS").ok();
    let tasks: Vec<Box<dyn KnownAnswer>> = tasks
        .into_iter()
        .filter(|t| {
            only.as_ref()
                .is_none_or(|o| o.split(',').any(|n| n == t.name()))
        })
        .collect();
    println!(
        "| task | d | true fraction | covered | median half-width | largest half-width | median |error| | median variance per draw / V² | median ESS | extra evaluations |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for task in &tasks {
        let truth = task.success_volume_fraction();
        let t = Instant::now();
        let mut covered = 0;
        let mut widths = Vec::new();
        let mut errors = Vec::new();
        let mut per_draw = Vec::new();
        let mut ess = Vec::new();
        let mut spent = 0;
        for seed in 1..=seeds {
            let res = run(
                task.space(),
                task.as_ref(),
                &params,
                seed,
                task.name(),
                &mut NoHooks,
            )
            .expect("run");
            let v = res.volume.expect("a model and a volume budget");
            if v.low <= truth && truth <= v.high {
                covered += 1;
            } else {
                eprintln!(
                    "{} seed {seed}: truth {truth:.4e} outside [{:.4e}, {:.4e}] (estimate {:.4e})",
                    task.name(),
                    v.low,
                    v.high,
                    v.fraction
                );
            }
            widths.push(0.5 * (v.high - v.low) / truth);
            errors.push((v.fraction - truth).abs() / truth);
            // The interval is V̂ ± 1.96·SE (upper end unclipped).
            let se = (v.high - v.fraction) / 1.959_963_984_540_054;
            let relative = v.evaluations as f64 * (se / v.fraction).powi(2);
            per_draw.push(relative);
            ess.push(v.evaluations as f64 / (1.0 + relative));
            spent = v.evaluations;
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let largest = widths.iter().copied().fold(0.0, f64::max);
        println!(
            "| `{}` | {} | {:.3} % | {covered} / {seeds} | {:.1} % | {:.1} % | {:.1} % | {:.1} | {:.0} | {spent} |",
            task.name(),
            task.space().dim(),
            truth * 100.0,
            median(&mut widths) * 100.0,
            largest * 100.0,
            median(&mut errors) * 100.0,
            median(&mut per_draw),
            median(&mut ess),
        );
        eprintln!("{}: {:.0} s", task.name(), t.elapsed().as_secs_f64());
    }
}
