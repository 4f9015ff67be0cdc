//! The run store as the pipeline's [`RunHooks`]: stored batches replayed, new ones recorded.

#[cfg(feature = "test-hooks")]
use crate::error::bad_input;
use crate::evaluator::BuiltEvaluator;
use crate::progress::Progress;
use crate::store::Store;
use crate::timing::{StageTimes, TimedEvaluator};
use anyhow::Result;
use manifam::evaluator::labels;
use manifam::pipeline::{Event, RunHooks, StreamKey};
use manifam::Outcome;
use std::time::Instant;

/// Environment variable, a testing aid compiled in only with the `test-hooks` feature (this
/// crate's own tests): abort the process (as a crash would) right after the N-th batch recorded by
/// this process. An installed binary ignores it.
pub const ABORT_ENV: &str = "MANIFAM_TEST_ABORT_AFTER_BATCHES";

/// Every evaluation must have failed as `evaluator_error` for this many batches before a run
/// with no success stops (fail fast instead of spending the stratified budget).
pub const FAIL_FAST_BATCHES: u64 = 2;

/// [`RunHooks`] over the run store: replays stored batches, records new ones, forwards progress.
pub struct StoreHooks<'a> {
    store: &'a mut Store,
    progress: &'a mut Progress,
    #[cfg_attr(not(feature = "test-hooks"), allow(dead_code))]
    abort_after: Option<u64>,
    recorded_batches: u64,
    timer: Option<&'a TimedEvaluator<'a>>,
    faults: Option<&'a BuiltEvaluator>,
    /// Whether any θ so far (stored or new) got an answer other than `evaluator_error`.
    answered: bool,
    successes: u64,
    /// Evaluator and store time per stage, by this process.
    pub times: StageTimes,
    /// Evaluations served from the store.
    pub replayed: u64,
    /// Evaluations made (and recorded) by this process.
    pub evaluated: u64,
}

impl<'a> StoreHooks<'a> {
    /// Hooks over `store`; aborts the process after `abort_after` recorded batches, if given.
    pub fn new(store: &'a mut Store, progress: &'a mut Progress, abort_after: Option<u64>) -> Self {
        StoreHooks {
            store,
            progress,
            abort_after,
            recorded_batches: 0,
            timer: None,
            faults: None,
            answered: false,
            successes: 0,
            times: StageTimes::default(),
            replayed: 0,
            evaluated: 0,
        }
    }

    /// Stores, with each θ recorded as `evaluator_error`, the reason `evaluator` gives for it.
    pub fn with_fault_reasons(mut self, evaluator: &'a BuiltEvaluator) -> Self {
        self.faults = Some(evaluator);
        self
    }

    /// Attributes the time `timer` measures to the stage of each recorded batch.
    pub fn with_timer(mut self, timer: &'a TimedEvaluator<'a>) -> Self {
        self.timer = Some(timer);
        self
    }
}

impl StoreHooks<'_> {
    fn note_outcomes<'o>(&mut self, outcomes: impl Iterator<Item = &'o Outcome>) {
        for o in outcomes {
            self.successes += o.success as u64;
            let failed = matches!(
                o.label.as_deref(),
                Some(labels::EVALUATOR_ERROR | labels::EVALUATOR_PANIC)
            );
            self.answered |= !failed;
        }
    }
}

fn hook_error(e: anyhow::Error) -> manifam::Error {
    manifam::Error::hook_failed("run store", e)
}

impl RunHooks for StoreHooks<'_> {
    fn replay(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
    ) -> manifam::Result<Option<Vec<Outcome>>> {
        let start = Instant::now();
        let stored = self.store.batch(key).map_err(hook_error)?;
        self.times.add_store(key.stage, start.elapsed());
        let Some(stored) = stored else {
            return Ok(None);
        };
        let same = stored.len() == thetas.len()
            && stored.iter().zip(thetas).all(|((s, _), t)| {
                s.len() == t.len() && s.iter().zip(t).all(|(a, b)| a.to_bits() == b.to_bits())
            });
        if !same {
            return Err(manifam::Error::hook(format!(
                "the run store holds other θ for batch {key:?} than this run draws: the store belongs to another run; start a new run with another --out or --force"
            )));
        }
        self.replayed += stored.len() as u64;
        self.note_outcomes(stored.iter().map(|(_, o)| o));
        Ok(Some(stored.into_iter().map(|(_, o)| o).collect()))
    }

    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        if let Some(timer) = self.timer {
            self.times.add_evaluator(key.stage, timer.take(key));
        }
        let start = Instant::now();
        let reasons: Vec<(usize, String)> = outcomes
            .iter()
            .enumerate()
            .filter(|(_, o)| o.label.as_deref() == Some(labels::EVALUATOR_ERROR))
            .map(|(i, _)| {
                let reason = self.faults.and_then(|e| e.fault_reason(&thetas[i]));
                (i, reason.unwrap_or_else(|| "unknown".to_string()))
            })
            .collect();
        self.store
            .insert_batch_with_reasons(key, thetas, outcomes, &reasons)
            .map_err(hook_error)?;
        self.times.add_store(key.stage, start.elapsed());
        self.evaluated += thetas.len() as u64;
        self.recorded_batches += 1;
        #[cfg(feature = "test-hooks")]
        if self.abort_after == Some(self.recorded_batches) {
            eprintln!(
                "{ABORT_ENV}: aborting after {} recorded batches",
                self.recorded_batches
            );
            std::process::abort();
        }
        self.note_outcomes(outcomes.iter());
        if !self.answered && self.successes == 0 && self.recorded_batches >= FAIL_FAST_BATCHES {
            return Err(manifam::Error::hook(format!(
                "every θ of the first {} batches failed as {}: the evaluator does not work; see the reasons in the log",
                self.recorded_batches,
                labels::EVALUATOR_ERROR
            )));
        }
        Ok(())
    }

    fn event(&mut self, event: &Event) {
        self.progress.event(event);
    }
}

/// The batch count of [`ABORT_ENV`] (never set without the `test-hooks` feature).
#[cfg(not(feature = "test-hooks"))]
pub fn abort_after_from_env() -> Result<Option<u64>> {
    Ok(None)
}

/// The batch count of [`ABORT_ENV`], when set.
#[cfg(feature = "test-hooks")]
pub fn abort_after_from_env() -> Result<Option<u64>> {
    match std::env::var(ABORT_ENV) {
        Err(_) => Ok(None),
        Ok(v) => {
            v.trim().parse::<u64>().map(Some).map_err(|_| {
                bad_input(format!("{ABORT_ENV}={v:?}: give a whole number of batches"))
            })
        }
    }
}
