//! Coverage of the success-volume interval on the test tasks with a known volume, printed for
//! docs/method.md:
//! `cargo run -p manifam --release --example volume_coverage -- [SEEDS] [EVALUATIONS] [quick]`
//! (default 20 seeds, 20 000 extra evaluations, the default pipeline; `quick` builds each model
//! with `PipelineParams::quick()`). `VOLUME_SCALES=2,4,8`, `VOLUME_UNIFORM=0.1` and
//! `VOLUME_FITTED=0` and `VOLUME_COVERING=0.5` (`covering_share`) set the other volume
//! parameters (defaults: `VolumeParams::default()`); `TASKS=ring6,balls8` picks tasks and
//! `METHODS=mixture,covering` the estimators (default both, side by side on the same runs).
//!
//! For each task and seed the pipeline runs once, then each method estimates the success volume
//! around the model handed out and step 1's successes, with the streams the run's own volume
//! stage would use (`estimate_volume`); the table counts the seeds whose 95 % interval holds the true
//! fraction and gives the half-width relative to the truth, the relative variance per draw
//! n·SE²/V̂² the interval implies and the effective sample size n / (1 + n·SE²/V̂²) (Kish's
//! (Σw)²/Σw² over all n draws, up to the stratification). A half-width of 3 % at 95 % needs
//! n·SE²/V̂² ≤ n·(0.03/1.96)², 4.7 at n = 20 000, i.e. an effective sample size of at least 3 500.
//! For the covering method the last columns give, medians over the seeds, the true success share
//! p = |S ∩ B| / |B| of the covering B and the share of S outside B, measured with 5 000 exact
//! samples of the region (no evaluations counted).

use manifam::pipeline::volume::{covering_of, estimate_volume, HULL_MARGIN};
use manifam::pipeline::{
    run, PipelineParams, RunHooks, Stage, StreamKey, VolumeMethod, VolumeParams,
};
use manifam::rng::from_seed;
use manifam::testfns::{annulus10, balls8, basins8, regions12, ring6, KnownAnswer};
use manifam::{Outcome, Result};
use std::time::Instant;

/// Collects step 1's successes (stages `stratified` and `relaxed`) as the run records them.
struct StepOne(Vec<Vec<f64>>);

impl RunHooks for StepOne {
    fn record(&mut self, key: &StreamKey, thetas: &[Vec<f64>], outcomes: &[Outcome]) -> Result<()> {
        if key.stage == Stage::Stratified as u64 || key.stage == Stage::Relaxed as u64 {
            let hits = thetas.iter().zip(outcomes).filter(|(_, o)| o.success);
            self.0.extend(hits.map(|(t, _)| t.clone()));
        }
        Ok(())
    }
}

/// The rows of the table for one estimator.
#[derive(Default)]
struct Tally {
    covered: usize,
    widths: Vec<f64>,
    errors: Vec<f64>,
    per_draw: Vec<f64>,
    ess: Vec<f64>,
    spent: u64,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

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
    if let Ok(s) = std::env::var("VOLUME_COVERING") {
        volume.covering_share = s.parse().expect("VOLUME_COVERING");
    }
    let methods: Vec<VolumeMethod> = std::env::var("METHODS")
        .unwrap_or_else(|_| "mixture,covering".into())
        .split(',')
        .map(|m| serde_json::from_value(serde_json::Value::String(m.into())).expect("METHODS"))
        .collect();
    // The runs build the model only; each method then spends `volume` itself.
    let params = PipelineParams {
        volume: VolumeParams {
            evaluations: 0,
            ..volume.clone()
        },
        ..base
    };
    let only = std::env::var("TASKS").ok();
    let tasks: Vec<Box<dyn KnownAnswer>> = tasks
        .into_iter()
        .filter(|t| {
            only.as_ref()
                .is_none_or(|o| o.split(',').any(|n| n == t.name()))
        })
        .collect();
    println!(
        "| task | d | true fraction | method | covered | median half-width | largest half-width | median |error| | median variance per draw / V² | median ESS | p = |S ∩ B| / |B| | S outside B | extra evaluations |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for task in &tasks {
        let truth = task.success_volume_fraction();
        let t = Instant::now();
        let mut tallies: Vec<Tally> = methods.iter().map(|_| Tally::default()).collect();
        let (mut shares, mut outside) = (Vec::new(), Vec::new());
        for seed in 1..=seeds {
            let mut step_one = StepOne(Vec::new());
            let res = run(
                task.space(),
                task.as_ref(),
                &params,
                seed,
                task.name(),
                &mut step_one,
            )
            .expect("run");
            let family = &res.model_candidate().expect("a model").family;
            for (method, tally) in methods.iter().zip(&mut tallies) {
                let p = VolumeParams {
                    method: *method,
                    ..volume.clone()
                };
                let v = estimate_volume(task.space(), task.as_ref(), family, &step_one.0, &p, seed)
                    .expect("estimate");
                if v.low <= truth && truth <= v.high {
                    tally.covered += 1;
                } else {
                    eprintln!(
                        "{} seed {seed} {method:?}: truth {truth:.4e} outside [{:.4e}, {:.4e}] (estimate {:.4e})",
                        task.name(),
                        v.low,
                        v.high,
                        v.fraction
                    );
                }
                tally.widths.push(0.5 * (v.high - v.low) / truth);
                tally.errors.push((v.fraction - truth).abs() / truth);
                // The interval is V̂ ± 1.96·SE (upper end unclipped).
                let se = (v.high - v.fraction) / 1.959_963_984_540_054;
                let relative = v.evaluations as f64 * (se / v.fraction).powi(2);
                tally.per_draw.push(relative);
                tally.ess.push(v.evaluations as f64 / (1.0 + relative));
                tally.spent = v.evaluations;
            }
            if methods.contains(&VolumeMethod::Covering) {
                let covering = covering_of(task.space(), family, &step_one.0, Some(HULL_MARGIN))
                    .expect("covering")
                    .expect("enough successes");
                let b = covering.measure(50_000, &mut from_seed(seed));
                let region = task.sample_region(5_000, &mut from_seed(seed + 1_000));
                let missed = (0..region.nrows())
                    .filter(|&i| {
                        !covering.contains(&region.row(i).iter().copied().collect::<Vec<_>>())
                    })
                    .count() as f64
                    / region.nrows() as f64;
                outside.push(missed);
                shares.push(truth * (1.0 - missed) / b.fraction);
            }
        }
        for (method, tally) in methods.iter().zip(&mut tallies) {
            let largest = tally.widths.iter().copied().fold(0.0, f64::max);
            let (p, out) = if *method == VolumeMethod::Covering {
                (
                    format!("{:.2}", median(&mut shares)),
                    format!("{:.1} %", 100.0 * median(&mut outside)),
                )
            } else {
                ("".into(), "".into())
            };
            println!(
                "| `{}` | {} | {:.3} % | {} | {} / {seeds} | {:.1} % | {:.1} % | {:.1} % | {:.1} | {:.0} | {p} | {out} | {} |",
                task.name(),
                task.space().dim(),
                truth * 100.0,
                serde_json::to_value(method).unwrap().as_str().unwrap(),
                tally.covered,
                median(&mut tally.widths) * 100.0,
                largest * 100.0,
                median(&mut tally.errors) * 100.0,
                median(&mut tally.per_draw),
                median(&mut tally.ess),
                tally.spent,
            );
        }
        eprintln!("{}: {:.0} s", task.name(), t.elapsed().as_secs_f64());
    }
}
