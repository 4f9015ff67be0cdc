//! Candidates of a round built at the same time (`concurrent_candidates`): the same result,
//! counters, events and records, in the same order, for every concurrency and thread count,
//! with an evaluator whose batches finish in a scrambled order; the budget cuts the round where
//! it would sequentially; and batches of different candidates are in flight together.

use manifam::pipeline::{self, Event, PipelineParams, RunHooks, RunResult, SearchPlan, StreamKey};
use manifam::testfns::ring6;
use manifam::{Evaluator, EvaluatorError, Outcome, Task};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

/// ring6, sleeping a θ-dependent 0–3 ms per batch (so that batches finish in a scrambled order)
/// and counting the batches being evaluated at once.
struct Scrambled {
    active: AtomicUsize,
    most_active: AtomicUsize,
}

impl Scrambled {
    fn new() -> Self {
        Scrambled {
            active: AtomicUsize::new(0),
            most_active: AtomicUsize::new(0),
        }
    }
}

impl Evaluator for Scrambled {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        ring6().evaluate(theta)
    }

    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        let now = self.active.fetch_add(1, Ordering::SeqCst) + 1;
        self.most_active.fetch_max(now, Ordering::SeqCst);
        let ms = thetas[0][0].to_bits().wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 62;
        std::thread::sleep(Duration::from_millis(ms));
        let task = ring6();
        let out = thetas.iter().map(|t| task.evaluate(t)).collect();
        self.active.fetch_sub(1, Ordering::SeqCst);
        Ok(out)
    }
}

/// Every record's key and every event, in the order the hooks saw them.
#[derive(Default)]
struct Seen {
    records: Vec<StreamKey>,
    events: Vec<String>,
}

impl RunHooks for Seen {
    fn record(&mut self, key: &StreamKey, _: &[Vec<f64>], _: &[Outcome]) -> manifam::Result<()> {
        self.records.push(*key);
        Ok(())
    }
    fn event(&mut self, event: &Event) {
        self.events.push(format!("{event:?}"));
    }
}

/// A grid of four k at the one m of the default variant: a round of four candidates.
fn grid() -> PipelineParams {
    PipelineParams {
        search: SearchPlan::Grid,
        k_set: vec![2, 3, 4, 5],
        ..PipelineParams::quick()
    }
}

/// Everything of a run but wall time, as text that prints every float bit for bit.
fn outcome(r: &RunResult) -> String {
    let stages: Vec<(u64, u64)> = r
        .stages
        .iter()
        .map(|s| (s.evaluations, s.successes))
        .collect();
    format!(
        "{:?} {:?} {} {} {} {:?} {:?} {}",
        r.candidates,
        r.best,
        r.evaluations,
        r.successes,
        r.initial_successes,
        r.test_set,
        stages,
        r.test_set_size
    )
}

fn run_with(
    params: &PipelineParams,
    concurrency: usize,
    threads: usize,
) -> (RunResult, Seen, usize) {
    let task = ring6();
    let params = PipelineParams {
        concurrent_candidates: concurrency,
        ..params.clone()
    };
    let eval = Scrambled::new();
    let mut seen = Seen::default();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let result = pool
        .install(|| pipeline::run(task.space(), &eval, &params, 3, task.name(), &mut seen))
        .unwrap();
    (result, seen, eval.most_active.load(Ordering::SeqCst))
}

fn assert_same_for_every_setting(params: &PipelineParams) -> RunResult {
    let (base, base_seen, _) = run_with(params, 1, 1);
    for (concurrency, threads) in [(1, 4), (2, 1), (2, 4), (8, 1), (8, 4)] {
        let (r, seen, _) = run_with(params, concurrency, threads);
        let at = format!("concurrency {concurrency}, {threads} threads");
        assert!(outcome(&r) == outcome(&base), "result differs at {at}");
        assert_eq!(seen.records, base_seen.records, "records differ at {at}");
        assert!(seen.events == base_seen.events, "events differ at {at}");
    }
    base
}

#[test]
fn every_concurrency_and_thread_count_gives_the_same_run() {
    let base = assert_same_for_every_setting(&grid());
    assert!(
        base.candidates.len() >= 3,
        "the round has several candidates"
    );
}

#[test]
fn the_budget_cuts_the_round_where_it_would_one_by_one() {
    // Unlimited: how many evaluations step 1 and the first two candidates take (the showcase
    // and the volume estimate come after the round).
    let (full, _, _) = run_with(&grid(), 1, 1);
    assert!(full.candidates.len() >= 3);
    let before_round = full.evaluations
        - full.candidates.iter().map(|c| c.evaluations).sum::<u64>()
        - full.stages[pipeline::Stage::Showcase as usize].evaluations
        - full.stages[pipeline::Stage::Volume as usize].evaluations;
    let cap = before_round + full.candidates[0].evaluations + full.candidates[1].evaluations;
    let capped = PipelineParams {
        max_evaluations: cap,
        ..grid()
    };
    let base = assert_same_for_every_setting(&capped);
    assert_eq!(
        base.candidates.len(),
        2,
        "the budget stops the round after two candidates"
    );
}

#[test]
fn batches_of_different_candidates_are_in_flight_together() {
    let (_, _, one) = run_with(&grid(), 1, 4);
    assert_eq!(one, 1, "one candidate at a time: one batch at a time");
    let (_, _, four) = run_with(&grid(), 4, 4);
    assert!(
        four >= 2,
        "{four} batch(es) at most in flight with four candidates at once"
    );
}
