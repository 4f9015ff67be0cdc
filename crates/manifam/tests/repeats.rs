//! Noisy evaluators and `repeats`: on a task whose every evaluation inside the region succeeds
//! with a known probability drawn from the evaluation's seed, the chosen model's true success
//! rate (from the known region and the known noise) meets the target within ε_succ and lies in
//! the reported interval, and its r is not needlessly small; each θ reaches the evaluator R
//! times with distinct seeds, the store sees every evaluation, and replay and thread count
//! change nothing.

use manifam::batch::BatchRequest;
use manifam::pipeline::{self, NoHooks, PipelineParams, RunHooks, RunResult, StreamKey};
use manifam::testfns::{flaky_ring6, KnownAnswer};
use manifam::{Evaluator, EvaluatorError, Outcome, Task};
use std::collections::HashMap;
use std::sync::Mutex;

/// Quick settings at a target the noisy task can reach (its ceiling is 0.95), without the
/// volume estimate.
fn params(repeats: usize) -> PipelineParams {
    let mut p = PipelineParams {
        repeats,
        c_succ_rate: 0.85,
        eps_succ: 0.03,
        ..PipelineParams::quick()
    };
    p.volume.evaluations = 0;
    p
}

/// The true success rate of the model handed out with its variance scale times `factor`:
/// p_in times the share of 200 000 of its samples inside the region.
fn true_rate(result: &RunResult, seed: u64, factor: f64) -> f64 {
    let task = flaky_ring6();
    let mut family = result.model_candidate().expect("a model").family.clone();
    family.variance_scale *= factor;
    let n = 200_000;
    let x = family
        .sample(n, None, &mut manifam::rng::from_seed(seed ^ 0xfeed))
        .unwrap();
    let mut row = vec![0.0; x.ncols()];
    let mut inside = 0usize;
    for i in 0..n {
        for (j, v) in row.iter_mut().enumerate() {
            *v = x[(i, j)];
        }
        if task.space().contains(&row) && task.true_mode(&row).is_some() {
            inside += 1;
        }
    }
    task.p_in() * inside as f64 / n as f64
}

#[test]
fn the_chosen_model_meets_the_target_and_its_interval_holds_the_true_rate() {
    let task = flaky_ring6();
    let p = params(3);
    for seed in [1, 2, 3] {
        let result =
            pipeline::run(task.space(), &task, &p, seed, task.name(), &mut NoHooks).unwrap();
        assert!(result.target_met(), "seed {seed}: no model accepted");
        let best = result.model_candidate().unwrap();
        let iv = best.success_interval;
        let truth = true_rate(&result, seed, 1.0);
        assert!(
            truth >= p.c_succ_rate - p.eps_succ,
            "seed {seed}: the chosen model's true rate {truth:.4} misses c − ε (r = {:.4}, reported {:.4})",
            best.r,
            best.success_rate
        );
        // r is the largest scale that reaches the target, up to the bisection's resolution: at
        // twice r (when r may grow) the true rate misses c − ε.
        if best.r < p.r_max {
            let doubled = true_rate(&result, seed, 2.0);
            assert!(
                doubled < p.c_succ_rate - p.eps_succ,
                "seed {seed}: r = {:.4} is needlessly small: at 2r the true rate is still {doubled:.4}",
                best.r
            );
        }
        assert!(
            iv.low <= truth && truth <= iv.high,
            "seed {seed}: true rate {truth:.4} outside the reported interval {:.4}–{:.4}",
            iv.low,
            iv.high
        );
        assert!(
            iv.low >= p.c_succ_rate - p.eps_succ,
            "seed {seed}: accepted below the bound"
        );
        assert!(iv.low <= best.success_rate && best.success_rate <= iv.high);
        // The interval counts at least one trial per θ and at most one per evaluation.
        let n = p.n_validate as f64;
        assert!(iv.trials >= n && iv.trials <= 3.0 * n, "{}", iv.trials);
    }
}

/// One request as the evaluator got it: key, θ and seeds.
type Request = (String, Vec<Vec<f64>>, Vec<u64>);

/// Every request the evaluator gets.
struct Spy<'a> {
    inner: &'a (dyn Evaluator + Sync),
    seen: Mutex<Vec<Request>>,
}

impl Evaluator for Spy<'_> {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        self.inner.evaluate(theta)
    }
    fn evaluate_request(&self, request: &BatchRequest<'_>) -> Result<Vec<Outcome>, EvaluatorError> {
        self.seen.lock().unwrap().push((
            request.key.to_string(),
            request.thetas.to_vec(),
            request.seeds.to_vec(),
        ));
        self.inner.evaluate_request(request)
    }
}

/// A store in memory: records every batch, replays what it has.
#[derive(Default)]
struct Store {
    rows: HashMap<StreamKey, (Vec<Vec<f64>>, Vec<Outcome>)>,
    replayed: usize,
}

impl RunHooks for Store {
    fn replay(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
    ) -> manifam::Result<Option<Vec<Outcome>>> {
        Ok(self.rows.get(key).map(|(t, o)| {
            assert_eq!(t.as_slice(), thetas, "replayed θ differ");
            self.replayed += 1;
            o.clone()
        }))
    }
    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        self.rows.insert(*key, (thetas.to_vec(), outcomes.to_vec()));
        Ok(())
    }
}

fn text(v: &impl std::fmt::Debug) -> String {
    format!("{v:?}")
}

#[test]
fn repeats_reach_the_evaluator_with_distinct_seeds_and_replay_exactly() {
    let task = flaky_ring6();
    let r = 3;
    let p = params(r);
    let spy = Spy {
        inner: &task,
        seen: Mutex::new(Vec::new()),
    };
    let mut store = Store::default();
    let first = pipeline::run(task.space(), &spy, &p, 5, task.name(), &mut store).unwrap();
    let seen = spy.seen.into_inner().unwrap();
    assert!(!seen.is_empty());
    let mut disagree = 0usize;
    for (key, thetas, seeds) in &seen {
        assert_eq!(thetas.len() % r, 0, "{key}: not whole groups of repeats");
        let mut distinct = seeds.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), seeds.len(), "{key}: repeats share a seed");
        for group in thetas.chunks(r) {
            assert!(
                group.iter().all(|t| t == &group[0]),
                "{key}: a group holds several θ"
            );
        }
    }
    // The store holds every evaluation, each θ R times in a row; some θ's repeats disagree.
    let rows: usize = store.rows.values().map(|(t, _)| t.len()).sum();
    assert_eq!(rows as u64, first.evaluations);
    for (thetas, outcomes) in store.rows.values() {
        for (t, o) in thetas.chunks(r).zip(outcomes.chunks(r)) {
            assert!(t.iter().all(|x| x == &t[0]));
            disagree += usize::from(o.iter().any(|x| x.success != o[0].success));
        }
    }
    assert!(
        disagree > 0,
        "no θ's repeats disagree: the noise does not follow the seeds"
    );

    // Resume from the store: every batch replayed, nothing evaluated, the same result.
    let spy = Spy {
        inner: &task,
        seen: Mutex::new(Vec::new()),
    };
    let again = pipeline::run(task.space(), &spy, &p, 5, task.name(), &mut store).unwrap();
    assert!(
        spy.seen.into_inner().unwrap().is_empty(),
        "replay evaluated again"
    );
    assert_eq!(store.replayed, store.rows.len());
    assert_eq!(text(&first.candidates), text(&again.candidates));

    // Four threads: the same result.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap();
    let four = pool
        .install(|| pipeline::run(task.space(), &task, &p, 5, task.name(), &mut NoHooks).unwrap());
    assert_eq!(text(&first.candidates), text(&four.candidates));
    assert_eq!(first.evaluations, four.evaluations);
}

#[test]
fn repeats_of_zero_are_refused() {
    let task = flaky_ring6();
    let e = pipeline::run(
        task.space(),
        &task,
        &params(0),
        1,
        task.name(),
        &mut NoHooks,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("repeats"), "{e}");
}
