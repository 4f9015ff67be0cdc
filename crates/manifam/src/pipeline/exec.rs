//! Running batches: replay or evaluate, record, count, report.
//!
//! Each batch goes `hooks.replay(key, θ)`; if that has no stored outcomes, θ outside Ω become
//! failures labelled `out_of_bounds` without reaching the evaluator, the rest are evaluated
//! (a panic inside an in-process evaluator becomes a failure labelled `evaluator_panic`), and
//! `hooks.record` sees the outcomes before the pipeline uses them.

use super::{
    CheckedParams, Event, Initial, PipelineParams, RunHooks, RunResult, Selected, Stage,
    StageSummary,
};
use crate::batch::BatchId;
use crate::error::{Error, Result};
use crate::evaluator::{evaluate_batch_within, Evaluator, Outcome};
use crate::rng::{stream, Rng, StreamKey};
use crate::space::ParamSpace;
use std::time::Instant;

/// Makes the θ of one batch: `(rng, index of its first θ in the iteration, size)`.
pub(crate) type BatchGen<'g> = dyn FnMut(&mut Rng, usize, usize) -> Vec<Vec<f64>> + 'g;

/// The batch index reserved for a stage's model-fitting stream (never a batch of θ).
pub(crate) const FIT_STREAM: u64 = u64::MAX;

/// The evaluation context of one run, passed to every step: Ω, the evaluator, the hooks, the
/// checked parameters, the seed, and what the run has counted so far (evaluations, successes,
/// per-stage totals, Θ_all). Every evaluation of a step goes through it, batch by batch, keyed
/// by [`StreamKey`] (see the [module docs](super) for replay and record).
pub struct Executor<'a> {
    pub(crate) space: &'a ParamSpace,
    evaluator: &'a dyn Evaluator,
    pub(crate) params: &'a PipelineParams,
    pub(crate) seed: u64,
    pub(crate) task: &'a str,
    pub(crate) hooks: &'a mut (dyn RunHooks + Send),
    pub(crate) evaluations: u64,
    pub(crate) successes: u64,
    pub(crate) stages: Vec<StageSummary>,
    /// Θ_all: every successful θ seen, in the order seen.
    pub(crate) all_successes: Vec<Vec<f64>>,
}

/// The read-only parts of an executor, from which child executors are made.
#[derive(Clone, Copy)]
pub(crate) struct Shared<'a> {
    space: &'a ParamSpace,
    evaluator: &'a dyn Evaluator,
    params: &'a PipelineParams,
    seed: u64,
    task: &'a str,
}

impl<'a> Shared<'a> {
    /// A child executor on these parts with its own hooks and nothing counted yet.
    pub(crate) fn executor<'c>(self, hooks: &'c mut (dyn RunHooks + Send)) -> Executor<'c>
    where
        'a: 'c,
    {
        Executor::fresh(
            self.space,
            self.evaluator,
            self.params,
            self.seed,
            self.task,
            hooks,
        )
    }
}

/// What an executor counted: evaluations, successes, per-stage totals, successes seen.
pub(crate) struct Counts {
    evaluations: u64,
    successes: u64,
    stages: Vec<StageSummary>,
    all_successes: Vec<Vec<f64>>,
}

/// The name the steps use for their executor.
pub(crate) type Ctx<'a> = Executor<'a>;

pub(crate) use crate::stats::{matrix_of, rows_of};

pub(crate) fn key(stage: Stage, m: usize, k: usize, iteration: usize, batch: u64) -> StreamKey {
    StreamKey {
        stage: stage as u64,
        m: m as u64,
        k: k as u64,
        iteration: iteration as u64,
        batch,
    }
}

impl<'a> Executor<'a> {
    /// A fresh run on `space` from `seed`; `task` names the run in the models it writes.
    ///
    /// Errors: `params` were checked for another dimension than `space`'s.
    pub fn new(
        space: &'a ParamSpace,
        evaluator: &'a dyn Evaluator,
        params: &'a CheckedParams,
        seed: u64,
        task: &'a str,
        hooks: &'a mut (dyn RunHooks + Send),
    ) -> Result<Self> {
        if params.dim() != space.dim() {
            return Err(Error::invalid(
                "pipeline parameters",
                format!(
                    "checked for d = {} but Ω has dimension {}: check them for this space (PipelineParams::check)",
                    params.dim(),
                    space.dim()
                ),
            ));
        }
        Ok(Executor::fresh(space, evaluator, params, seed, task, hooks))
    }

    /// An executor with nothing counted yet.
    fn fresh(
        space: &'a ParamSpace,
        evaluator: &'a dyn Evaluator,
        params: &'a PipelineParams,
        seed: u64,
        task: &'a str,
        hooks: &'a mut (dyn RunHooks + Send),
    ) -> Self {
        let stages = Stage::ALL
            .iter()
            .map(|&stage| StageSummary {
                stage,
                evaluations: 0,
                successes: 0,
                seconds: 0.0,
            })
            .collect();
        Executor {
            space,
            evaluator,
            params,
            seed,
            task,
            hooks,
            evaluations: 0,
            successes: 0,
            stages,
            all_successes: Vec::new(),
        }
    }

    /// What a child executor shares with this one (everything but the hooks and the counters).
    pub(crate) fn shared(&self) -> Shared<'a> {
        Shared {
            space: self.space,
            evaluator: self.evaluator,
            params: self.params,
            seed: self.seed,
            task: self.task,
        }
    }

    /// Adds a child's counters, per-stage totals and successes to this executor's.
    pub(crate) fn merge(&mut self, child: Counts) {
        self.evaluations += child.evaluations;
        self.successes += child.successes;
        for (s, c) in self.stages.iter_mut().zip(&child.stages) {
            s.evaluations += c.evaluations;
            s.successes += c.successes;
            s.seconds += c.seconds;
        }
        self.all_successes.extend(child.all_successes);
    }

    /// This executor's counters, per-stage totals and successes (for [`Executor::merge`]).
    pub(crate) fn into_counts(self) -> Counts {
        Counts {
            evaluations: self.evaluations,
            successes: self.successes,
            stages: self.stages,
            all_successes: self.all_successes,
        }
    }

    /// Ω.
    pub fn space(&self) -> &'a ParamSpace {
        self.space
    }

    /// The checked parameters.
    pub fn params(&self) -> &'a PipelineParams {
        self.params
    }

    /// The run's seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Evaluations so far (replayed ones included).
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Successes so far.
    pub fn successes(&self) -> u64 {
        self.successes
    }

    /// Θ_all: every successful θ seen so far, in the order seen.
    pub fn all_successes(&self) -> &[Vec<f64>] {
        &self.all_successes
    }

    /// Per-stage totals so far, in the order of [`Stage::ALL`].
    pub fn stages(&self) -> &[StageSummary] {
        &self.stages
    }

    pub(crate) fn d(&self) -> usize {
        self.space.dim()
    }

    pub(crate) fn event(&mut self, e: Event) {
        self.hooks.event(&e);
    }

    pub(crate) fn message(&mut self, msg: String) {
        self.hooks.event(&Event::Message(msg));
    }

    /// The stream for model fitting in a stage and iteration.
    pub(crate) fn fit_rng(&self, stage: Stage, m: usize, k: usize, iteration: usize) -> Rng {
        stream(self.seed, key(stage, m, k, iteration, FIT_STREAM))
    }

    /// Wall time counted for a stage so far.
    pub(crate) fn stage_seconds(&self, stage: Stage) -> f64 {
        self.stages[stage as usize].seconds
    }

    /// Adds wall time to a stage's summary.
    pub(crate) fn add_seconds(&mut self, stage: Stage, seconds: f64) {
        self.stages[stage as usize].seconds += seconds;
    }

    /// The run's result from step 1's result and step 3's: the counters end here.
    /// `volume` is set by the caller when it ran the volume step.
    pub fn finish(self, initial: &Initial, selected: Selected) -> RunResult {
        RunResult {
            candidates: selected.candidates,
            best: selected.best,
            evaluations: self.evaluations,
            successes: self.successes,
            test_set_size: selected.test_set.nrows(),
            stages: self.stages,
            initial_successes: initial.len(),
            test_set: selected.test_set,
            volume: None,
        }
    }

    /// Draws and runs `n` θ for (stage, m, k, iteration) in batches of `batch_size`; batch b's θ
    /// come from `gen(rng, first, size)` with `rng = stream(seed, (stage, m, k, iteration, b))`
    /// and `first` the index of its first θ within the iteration. Returns θ and outcomes in order:
    /// with `repeats` R > 1 one outcome per θ, a success when at least half its repeats succeed
    /// ([`Executor::run_repeated`] gives the counts).
    pub(crate) fn run(
        &mut self,
        stage: Stage,
        m: usize,
        k: usize,
        iteration: usize,
        n: usize,
        gen: &mut BatchGen<'_>,
    ) -> Result<(Vec<Vec<f64>>, Vec<Outcome>)> {
        let (thetas, outcomes, _) = self.run_repeated(stage, m, k, iteration, n, gen)?;
        Ok((thetas, outcomes))
    }

    /// [`Executor::run`], with the number of successful repeats of each θ (0 or 1 when
    /// `repeats` = 1). Each batch of `size` θ is evaluated as one batch of `size · R` rows, each θ
    /// R times in a row, each repeat with its own seed, repeat 0 with the seed the θ has
    /// without repeats ([`crate::batch`]).
    pub(crate) fn run_repeated(
        &mut self,
        stage: Stage,
        m: usize,
        k: usize,
        iteration: usize,
        n: usize,
        gen: &mut BatchGen<'_>,
    ) -> Result<Repeated> {
        let bs = self.params.batch_size;
        let repeats = self.params.repeats.max(1);
        let mut thetas = Vec::with_capacity(n);
        let mut outcomes = Vec::with_capacity(n);
        let mut hits = Vec::with_capacity(n);
        let mut first = 0;
        let mut b = 0u64;
        while first < n {
            let size = bs.min(n - first);
            let key = key(stage, m, k, iteration, b);
            let mut rng = stream(self.seed, key);
            let batch = gen(&mut rng, first, size);
            assert_eq!(
                batch.len(),
                size,
                "a batch generator returned the wrong number of θ"
            );
            let (out, h) = if repeats == 1 {
                let out = self.batch(stage, key, &batch, 1)?;
                let h: Vec<usize> = out.iter().map(|o| usize::from(o.success)).collect();
                (out, h)
            } else {
                let rows: Vec<Vec<f64>> = batch
                    .iter()
                    .flat_map(|t| std::iter::repeat_n(t, repeats).cloned())
                    .collect();
                let all = self.batch(stage, key, &rows, repeats)?;
                all.chunks(repeats).map(collapse).unzip()
            };
            thetas.extend(batch);
            outcomes.extend(out);
            hits.extend(h);
            first += size;
            b += 1;
        }
        Ok((thetas, outcomes, hits))
    }

    /// One batch through replay → evaluate → record; `thetas` holds each θ `repeats` times in a
    /// row. Counters count evaluations (rows); Θ_all gets each θ that succeeds in at least half
    /// its repeats, once.
    fn batch(
        &mut self,
        stage: Stage,
        key: StreamKey,
        thetas: &[Vec<f64>],
        repeats: usize,
    ) -> Result<Vec<Outcome>> {
        let start = Instant::now();
        let (outcomes, replayed) = match self.hooks.replay(&key, thetas)? {
            Some(stored) => {
                if stored.len() != thetas.len() {
                    return Err(Error::hook(format!(
                        "replay returned {} outcomes for a batch of {} (stage {}, m {}, k {}, iteration {}, batch {}): the store does not match this run",
                        stored.len(),
                        thetas.len(),
                        stage.as_str(),
                        key.m,
                        key.k,
                        key.iteration,
                        key.batch
                    )));
                }
                (stored, true)
            }
            None => {
                let out = self.evaluate(key, thetas, repeats)?;
                self.hooks.record(&key, thetas, &out)?;
                (out, false)
            }
        };
        let batch_successes = outcomes.iter().filter(|o| o.success).count();
        for (t, o) in thetas.chunks(repeats).zip(outcomes.chunks(repeats)) {
            if collapse(o).0.success {
                self.all_successes.push(t[0].clone());
            }
        }
        self.evaluations += thetas.len() as u64;
        self.successes += batch_successes as u64;
        let s = &mut self.stages[stage as usize];
        s.evaluations += thetas.len() as u64;
        s.successes += batch_successes as u64;
        s.seconds += start.elapsed().as_secs_f64();
        let e = Event::Batch {
            key,
            evaluations: self.evaluations,
            successes: self.successes,
            batch_evaluations: thetas.len(),
            batch_successes,
            replayed,
        };
        self.hooks.event(&e);
        Ok(outcomes)
    }

    /// Evaluates the θ inside Ω as batch `key` of this run, each θ `repeats` times in a row;
    /// the others are `out_of_bounds` failures.
    fn evaluate(
        &self,
        key: StreamKey,
        thetas: &[Vec<f64>],
        repeats: usize,
    ) -> Result<Vec<Outcome>> {
        let id = BatchId {
            run_seed: self.seed,
            key,
            repeats,
        };
        evaluate_batch_within(self.evaluator, self.space, thetas, &id)
    }
}

/// θ, one outcome per θ and the successful repeats of each ([`Executor::run_repeated`]).
pub(crate) type Repeated = (Vec<Vec<f64>>, Vec<Outcome>, Vec<usize>);

/// The repeats of one θ as one outcome and its count of successes: a success when at least half
/// the repeats succeed, the outcome (label, score) of its first repeat that agrees.
fn collapse(repeats: &[Outcome]) -> (Outcome, usize) {
    let hits = repeats.iter().filter(|o| o.success).count();
    let success = 2 * hits >= repeats.len();
    let o = repeats
        .iter()
        .find(|o| o.success == success)
        .expect("a θ has at least one repeat that agrees with the majority")
        .clone();
    (o, hits)
}
