//! The evaluator a run configuration names, and the thread pool a run uses.

use crate::config::EvaluatorSpec;
use crate::error::bad_input;
use crate::external::{ExternalConfig, ExternalEvaluator};
use crate::log::Log;
use crate::tasks;
use anyhow::{Context, Result};
use manifam::{Evaluator, Outcome};
use std::time::Duration;

/// A rayon pool of `threads` threads (default: rayon's choice, one per core).
pub fn build_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        b = b.num_threads(n);
    }
    b.build().context("starting the thread pool")
}

/// The pool size for a run of `evaluator`: `requested` (`--threads`) if given, else the default
/// (one per core), except that an external command gets at least `concurrent_candidates`
/// threads. A candidate holds its thread while its batch is out at the workers, so that a
/// round's candidates are out at once the pool needs a thread for each; thread counts do not
/// change results.
pub fn run_threads(
    requested: Option<usize>,
    evaluator: &BuiltEvaluator,
    concurrent_candidates: usize,
) -> Option<usize> {
    match (requested, evaluator) {
        (Some(n), _) => Some(n),
        (None, BuiltEvaluator::External(_)) => {
            let cores = std::thread::available_parallelism().map_or(1, usize::from);
            Some(cores.max(concurrent_candidates))
        }
        (None, BuiltEvaluator::Builtin(_)) => None,
    }
}

/// The evaluator of a run: a built-in task or external worker processes.
pub enum BuiltEvaluator {
    /// A built-in task.
    Builtin(Box<dyn Evaluator + Send>),
    /// An external command's workers.
    External(Box<ExternalEvaluator>),
}

impl BuiltEvaluator {
    /// Why θ ended as `evaluator_error` in this process (external evaluators only).
    pub fn fault_reason(&self, theta: &[f64]) -> Option<String> {
        match self {
            BuiltEvaluator::Builtin(_) => None,
            BuiltEvaluator::External(e) => e.fault_reason(theta),
        }
    }
}

impl Evaluator for BuiltEvaluator {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        match self {
            BuiltEvaluator::Builtin(e) => e.evaluate(theta),
            BuiltEvaluator::External(e) => e.evaluate(theta),
        }
    }
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, manifam::EvaluatorError> {
        match self {
            BuiltEvaluator::Builtin(e) => e.evaluate_batch(thetas),
            BuiltEvaluator::External(e) => e.evaluate_batch(thetas),
        }
    }
    fn evaluate_request(
        &self,
        request: &manifam::batch::BatchRequest<'_>,
    ) -> Result<Vec<Outcome>, manifam::EvaluatorError> {
        match self {
            BuiltEvaluator::Builtin(e) => e.evaluate_request(request),
            BuiltEvaluator::External(e) => e.evaluate_request(request),
        }
    }
}

/// The evaluator a configuration names; external commands are started here. `echo_stderr`:
/// whether workers' stderr is shown on the terminal too (it always goes to the log).
pub fn build_evaluator(
    spec: &EvaluatorSpec,
    log: &Log,
    echo_stderr: bool,
) -> Result<BuiltEvaluator> {
    Ok(match spec {
        EvaluatorSpec::Python { function } => {
            let what = match function {
                Some(f) => format!("the Python function {f}"),
                None => "a Python function".to_string(),
            };
            return Err(bad_input(format!(
                "this run's evaluator is {what}, which only Python can call: resume the run from Python, by calling manifam.run(space, evaluate, out=DIR) (or manifam.Run(space, DIR, ...) for ask/tell) again with the same output directory"
            )));
        }
        EvaluatorSpec::Builtin { name, hand } => {
            BuiltEvaluator::Builtin(Box::new(tasks::find_with_hand(name, hand.as_ref())?))
        }
        EvaluatorSpec::Command {
            command,
            workers,
            timeout_s,
            retries,
            dir,
            max_reply_bytes,
            on_error,
            chunk,
        } => {
            let timeout = Duration::try_from_secs_f64(*timeout_s).map_err(|e| {
                bad_input(format!("config key evaluator.timeout_s = {timeout_s}: {e}"))
            })?;
            let cfg = ExternalConfig {
                command: command.clone(),
                dir: dir.clone(),
                workers: *workers,
                chunk: *chunk,
                on_error: *on_error,
                timeout,
                retries: *retries,
                max_reply_bytes: *max_reply_bytes,
                echo_stderr,
            };
            // Starting only fails when the command cannot be run at all: a mistake in the config.
            BuiltEvaluator::External(Box::new(
                ExternalEvaluator::start(cfg, log.clone())
                    .map_err(|e| bad_input(format!("config key evaluator.command: {e}")))?,
            ))
        }
    })
}
