//! Running batches: replay or evaluate, record, count, report.
//!
//! Each batch goes `hooks.replay(key, θ)`; if that has no stored outcomes, θ outside Ω become
//! failures labelled `out_of_bounds` without reaching the evaluator, the rest are evaluated
//! (a panic inside an in-process evaluator becomes a failure labelled `evaluator_panic`), and
//! `hooks.record` sees the outcomes before the pipeline uses them.

use super::{Event, PipelineParams, RunHooks, Stage, StageSummary};
use crate::error::{Error, Result};
use crate::evaluator::{evaluate_within, Evaluator, Outcome};
use crate::rng::{stream, Rng, StreamKey};
use crate::space::ParamSpace;
use std::time::Instant;

/// Makes the θ of one batch: `(rng, index of its first θ in the iteration, size)`.
pub(crate) type BatchGen<'g> = dyn FnMut(&mut Rng, usize, usize) -> Vec<Vec<f64>> + 'g;

/// The batch index reserved for a stage's model-fitting stream (never a batch of θ).
pub(crate) const FIT_STREAM: u64 = u64::MAX;

/// State shared by every step of one run.
pub(crate) struct Ctx<'a> {
    pub space: &'a ParamSpace,
    evaluator: &'a dyn Evaluator,
    pub params: &'a PipelineParams,
    pub seed: u64,
    pub task: &'a str,
    hooks: &'a mut dyn RunHooks,
    pub evaluations: u64,
    pub successes: u64,
    stages: Vec<StageSummary>,
    /// Θ_all: every successful θ seen, in the order seen (rows of d).
    pub all_successes: Vec<Vec<f64>>,
}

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

impl<'a> Ctx<'a> {
    pub fn new(
        space: &'a ParamSpace,
        evaluator: &'a dyn Evaluator,
        params: &'a PipelineParams,
        seed: u64,
        task: &'a str,
        hooks: &'a mut dyn RunHooks,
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
        Ctx {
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

    pub fn d(&self) -> usize {
        self.space.dim()
    }

    pub fn event(&mut self, e: Event) {
        self.hooks.event(&e);
    }

    pub fn message(&mut self, msg: String) {
        self.hooks.event(&Event::Message(msg));
    }

    /// The stream for model fitting in a stage and iteration.
    pub fn fit_rng(&self, stage: Stage, m: usize, k: usize, iteration: usize) -> Rng {
        stream(self.seed, key(stage, m, k, iteration, FIT_STREAM))
    }

    /// Wall time counted for a stage so far.
    pub fn stage_seconds(&self, stage: Stage) -> f64 {
        self.stages[stage as usize].seconds
    }

    /// Adds wall time to a stage's summary.
    pub fn add_seconds(&mut self, stage: Stage, seconds: f64) {
        self.stages[stage as usize].seconds += seconds;
    }

    pub fn into_stages(self) -> Vec<StageSummary> {
        self.stages
    }

    /// Draws and runs `n` θ for (stage, m, k, iteration) in batches of `batch_size`; batch b's θ
    /// come from `gen(rng, first, size)` with `rng = stream(seed, (stage, m, k, iteration, b))`
    /// and `first` the index of its first θ within the iteration. Returns θ and outcomes in order.
    pub fn run(
        &mut self,
        stage: Stage,
        m: usize,
        k: usize,
        iteration: usize,
        n: usize,
        gen: &mut BatchGen<'_>,
    ) -> Result<(Vec<Vec<f64>>, Vec<Outcome>)> {
        let bs = self.params.batch_size;
        let mut thetas = Vec::with_capacity(n);
        let mut outcomes = Vec::with_capacity(n);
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
            let out = self.batch(stage, key, &batch)?;
            thetas.extend(batch);
            outcomes.extend(out);
            first += size;
            b += 1;
        }
        Ok((thetas, outcomes))
    }

    /// One batch through replay → evaluate → record.
    fn batch(&mut self, stage: Stage, key: StreamKey, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>> {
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
                let out = self.evaluate(thetas)?;
                self.hooks.record(&key, thetas, &out)?;
                (out, false)
            }
        };
        let batch_successes = outcomes.iter().filter(|o| o.success).count();
        for (t, o) in thetas.iter().zip(&outcomes) {
            if o.success {
                self.all_successes.push(t.clone());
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

    /// Evaluates the θ inside Ω; the others are `out_of_bounds` failures.
    fn evaluate(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>> {
        evaluate_within(self.evaluator, self.space, thetas)
    }
}
