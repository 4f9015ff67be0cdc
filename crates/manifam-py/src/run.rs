//! `manifam._native.Run`: a run driven from Python by ask/tell.
//!
//! The pipeline has one entry point that calls an evaluator, so control is inverted: the run
//! executes on its own thread ([`manifam_run::run::execute_with`], the same code path and run
//! directory as `manifam run`) with an evaluator that hands each batch, with its key and seeds
//! ([`manifam::batch`]), to Python and blocks until Python tells its outcomes. The pipeline builds
//! the candidates of a round concurrently (`concurrent_candidates`), so several batches can wait
//! for outcomes at once, each on its own pool thread; they are told in any order, and the results
//! are the same as those of a run whose evaluator returned the same outcomes, whatever the order,
//! the concurrency or the thread count.
//!
//! Python waits (for a batch to ask, or after a `tell`) with the GIL released, on a condition
//! variable the run's threads signal, and checks for Ctrl-C every 100 ms, raising
//! `KeyboardInterrupt`; `close` then stops the run: every batch waiting and every later one is
//! answered with an error, nothing more is recorded, and the store stays unfinished and
//! resumable.

use crate::space::Space;
use manifam::batch::BatchRequest;
use manifam::evaluator::labels;
use manifam::{Evaluator, EvaluatorError, Outcome};
use manifam_run::config::{pipeline_params_for, EvaluatorSpec, RunConfig};
use manifam_run::error::BadInput;
use manifam_run::log::Log;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::mpsc::{channel, Sender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The message an evaluator returns to the pipeline when Python stops the run.
const STOPPED: &str = "the run was stopped from Python before this batch was evaluated";

/// A batch the run asked for and Python has not told yet.
struct Waiting {
    key: String,
    thetas: Vec<Vec<f64>>,
    seeds: Vec<u64>,
    /// Whether `ask` or `pending` has returned it.
    handed: bool,
    /// Where its outcomes go; `None` stops the batch.
    reply: Sender<Option<Vec<Outcome>>>,
}

/// What Python and the run's threads share; locked only briefly, never while waiting.
struct State {
    thread: Option<JoinHandle<()>>,
    /// The batches waiting for outcomes, in the order the run asked for them.
    waiting: Vec<Waiting>,
    /// Set by `close`: every batch from then on is answered with an error.
    stopped: bool,
    /// Set once the run's thread has ended.
    finished: Option<Result<(), String>>,
}

struct Shared {
    state: Mutex<State>,
    /// Signalled when a batch is asked for and when the run ends.
    changed: Condvar,
}

impl Shared {
    fn state(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// An evaluator whose outcomes come from Python; it may be called from several threads at once.
struct ChannelEvaluator {
    shared: Arc<Shared>,
}

impl Evaluator for ChannelEvaluator {
    fn evaluate(&self, _: &[f64]) -> Outcome {
        // Reached only after a panic inside `evaluate_request`, which this evaluator never has.
        Outcome::failure(labels::EVALUATOR_ERROR)
    }

    fn evaluate_batch(&self, _: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        Err(EvaluatorError(
            "a batch without its key reached the Python evaluator; runs hand every batch with its key".into(),
        ))
    }

    fn evaluate_request(&self, request: &BatchRequest<'_>) -> Result<Vec<Outcome>, EvaluatorError> {
        let (reply, answer) = channel();
        {
            let mut s = self.shared.state();
            if s.stopped {
                return Err(EvaluatorError(STOPPED.into()));
            }
            s.waiting.push(Waiting {
                key: request.key.to_string(),
                thetas: request.thetas.to_vec(),
                seeds: request.seeds.to_vec(),
                handed: false,
                reply,
            });
        }
        self.shared.changed.notify_all();
        match answer.recv() {
            Ok(Some(outcomes)) => Ok(outcomes),
            Ok(None) | Err(_) => Err(EvaluatorError(STOPPED.into())),
        }
    }
}

fn to_py_err(e: anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    if e.chain().any(|c| c.is::<BadInput>()) {
        PyValueError::new_err(message)
    } else {
        PyRuntimeError::new_err(message)
    }
}

/// A batch as Python gets it: key, θ of shape (n, d), seeds of shape (n,).
type PyBatch<'py> = (
    String,
    Bound<'py, numpy::PyArray2<f64>>,
    Bound<'py, numpy::PyArray1<u64>>,
);

/// A run of the pipeline whose batches Python evaluates: `ask` for batches, `tell` their outcomes.
#[pyclass(module = "manifam._native", name = "Run")]
pub struct PyRun {
    shared: Arc<Shared>,
    dir: PathBuf,
    dim: usize,
    log: Log,
}

impl PyRun {
    /// Waits, with the GIL released, until `ready` holds of the state or the run ends (or
    /// `timeout` passes); checks for Ctrl-C every 100 ms.
    fn wait_for(
        &self,
        py: Python<'_>,
        timeout: Option<Duration>,
        ready: impl Fn(&State) -> bool + Send + Sync,
    ) -> PyResult<()> {
        let start = Instant::now();
        loop {
            let slice = match timeout {
                None => Duration::from_millis(100),
                Some(t) => match t.checked_sub(start.elapsed()) {
                    Some(left) if !left.is_zero() => left.min(Duration::from_millis(100)),
                    _ => return Ok(()),
                },
            };
            let done = py.detach(|| {
                let s = self.shared.state();
                if s.finished.is_some() || ready(&s) {
                    return true;
                }
                let (s, _) = self
                    .shared
                    .changed
                    .wait_timeout(s, slice)
                    .unwrap_or_else(|p| p.into_inner());
                s.finished.is_some() || ready(&s)
            });
            if done {
                self.reap();
                return Ok(());
            }
            py.check_signals()?;
        }
    }

    /// Joins the run's thread once it has ended.
    fn reap(&self) {
        let thread = {
            let mut s = self.shared.state();
            if s.finished.is_none() {
                return;
            }
            s.thread.take()
        };
        if let Some(t) = thread {
            // It has set `finished` and is returning.
            let _ = t.join();
        }
    }

    /// Stops the run if it is still going and waits for its thread to end.
    fn stop(&self) {
        {
            let mut s = self.shared.state();
            s.stopped = true;
            for w in s.waiting.drain(..) {
                let _ = w.reply.send(None);
            }
        }
        let mut s = self.shared.state();
        while s.finished.is_none() {
            s = self
                .shared
                .changed
                .wait(s)
                .unwrap_or_else(|p| p.into_inner());
        }
        drop(s);
        self.reap();
    }

    fn batch<'py>(&self, py: Python<'py>, w: &Waiting) -> PyBatch<'py> {
        (
            w.key.clone(),
            crate::arrays::thetas_to(py, &w.thetas, self.dim),
            numpy::PyArray1::from_slice(py, &w.seeds),
        )
    }
}

#[pymethods]
impl PyRun {
    /// Opens (or continues) the run in `out` and starts it. `params` is the JSON text of the
    /// `[pipeline]` overrides, `evaluator` the JSON of the evaluator stored with the run (what
    /// `manifam resume` starts).
    #[new]
    #[pyo3(signature = (space, out, seed, params, task, evaluator, quick=false, threads=None, force=false, quiet=false, slice_dims=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        space: PyRef<'_, Space>,
        out: PathBuf,
        seed: u64,
        params: Option<&str>,
        task: String,
        evaluator: &str,
        quick: bool,
        threads: Option<usize>,
        force: bool,
        quiet: bool,
        slice_dims: Option<(usize, usize)>,
    ) -> PyResult<PyRun> {
        let space = space.inner.clone();
        let d = space.dim();
        let overrides: Option<toml::Table> = match params {
            None => None,
            Some(text) => Some(serde_json::from_str(text).map_err(|e| {
                PyValueError::new_err(format!(
                    "params: give a dict of pipeline hyper-parameters with numbers, strings, booleans and lists ({e})"
                ))
            })?),
        };
        let evaluator: EvaluatorSpec = serde_json::from_str(evaluator)
            .map_err(|e| PyValueError::new_err(format!("evaluator: {e}")))?;
        // A built-in task starts from its own defaults, as on the command line.
        let builtin = match &evaluator {
            EvaluatorSpec::Builtin { name, .. } => Some(name.as_str()),
            _ => None,
        };
        let pipeline =
            pipeline_params_for(builtin, overrides.as_ref(), quick, d).map_err(to_py_err)?;
        let concurrent = pipeline.concurrent_candidates;
        if task.trim().is_empty() {
            return Err(PyValueError::new_err("task: give a non-empty name"));
        }
        let slice_dims = slice_dims.unwrap_or((0, 1.min(d - 1)));
        if slice_dims.0 >= d || slice_dims.1 >= d {
            return Err(PyValueError::new_err(format!(
                "slice_dims {slice_dims:?}: give two dimensions below {d}"
            )));
        }
        let config = RunConfig {
            task,
            space,
            evaluator,
            pipeline,
            slice_dims,
        };
        let dir = out.clone();
        let open = py
            .detach(|| manifam_run::run::open_run(&out, config, seed, force))
            .map_err(to_py_err)?;
        let log = open.log.clone();
        // A candidate holds a pool thread while its batch is out: enough threads for every
        // candidate of a round to have its batch out at once.
        let threads = Some(threads.unwrap_or_else(|| {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            cores.max(concurrent)
        }));
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                thread: None,
                waiting: Vec::new(),
                stopped: false,
                finished: None,
            }),
            changed: Condvar::new(),
        });
        let for_run = shared.clone();
        let thread = std::thread::Builder::new()
            .name("manifam-run".into())
            .spawn(move || {
                let evaluator = ChannelEvaluator {
                    shared: for_run.clone(),
                };
                let options = manifam_run::run::ExecuteOptions {
                    threads,
                    quiet,
                    ..Default::default()
                };
                let result = manifam_run::run::execute_with(open, &evaluator, options);
                for_run.state().finished = Some(result.map(|_| ()).map_err(|e| format!("{e:#}")));
                for_run.changed.notify_all();
            })
            .map_err(|e| PyRuntimeError::new_err(format!("starting the run's thread: {e}")))?;
        shared.state().thread = Some(thread);
        let run = PyRun {
            shared,
            dir,
            dim: d,
            log,
        };
        run.wait_for(py, None, |s| !s.waiting.is_empty())?;
        Ok(run)
    }

    /// The oldest batch waiting for outcomes that neither `ask` nor `pending` has returned:
    /// `(key, thetas, seeds)`. Waits (up to `timeout` seconds; None: without limit) for the run
    /// to ask for one; None once the run is done or when the time is up.
    #[pyo3(signature = (timeout=None))]
    fn ask<'py>(&self, py: Python<'py>, timeout: Option<f64>) -> PyResult<Option<PyBatch<'py>>> {
        let timeout = match timeout {
            Some(t) if !(t >= 0.0 && t.is_finite()) => {
                return Err(PyValueError::new_err(format!(
                    "timeout={t}: give a number of seconds ≥ 0, or None to wait without limit"
                )))
            }
            t => t.map(Duration::from_secs_f64),
        };
        self.wait_for(py, timeout, |s| s.waiting.iter().any(|w| !w.handed))?;
        let mut s = self.shared.state();
        Ok(s.waiting.iter_mut().find(|w| !w.handed).map(|w| {
            w.handed = true;
            self.batch(py, w)
        }))
    }

    /// Every batch waiting for outcomes, in the order the run asked for them, once at least one
    /// is waiting (an empty list once the run is done).
    fn pending<'py>(&self, py: Python<'py>) -> PyResult<Vec<PyBatch<'py>>> {
        self.wait_for(py, None, |s| !s.waiting.is_empty())?;
        let mut s = self.shared.state();
        Ok(s.waiting
            .iter_mut()
            .map(|w| {
                w.handed = true;
                self.batch(py, w)
            })
            .collect())
    }

    /// The number of θ of batch `key` if it waits for outcomes.
    fn size(&self, key: &str) -> Option<usize> {
        let s = self.shared.state();
        s.waiting
            .iter()
            .find(|w| w.key == key)
            .map(|w| w.thetas.len())
    }

    /// The outcomes of the batch `key`, one `(success, score, label)` per θ, in order. With
    /// `wait`, returns once the run has asked for a batch not yet returned, or ended, or while
    /// other batches wait for outcomes (the run may need them first), so that `done` is exact
    /// in a loop that tells each batch before asking the next.
    #[pyo3(signature = (key, outcomes, wait=true))]
    fn tell(
        &self,
        py: Python<'_>,
        key: &str,
        outcomes: Vec<(bool, Option<f64>, Option<String>)>,
        wait: bool,
    ) -> PyResult<()> {
        let waiting = {
            let mut s = self.shared.state();
            let Some(at) = s.waiting.iter().position(|w| w.key == key) else {
                return Err(PyRuntimeError::new_err(match &s.finished {
                    Some(_) => "the run is done: nothing to tell".to_string(),
                    None if s.waiting.is_empty() => {
                        format!("tell({key:?}): no batch is waiting for outcomes: call ask() first")
                    }
                    None => format!(
                        "tell({key:?}): no such batch is waiting for outcomes; waiting: {}",
                        s.waiting
                            .iter()
                            .map(|w| format!("{:?}", w.key))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                }));
            };
            if outcomes.len() != s.waiting[at].thetas.len() {
                return Err(PyValueError::new_err(format!(
                    "tell({key:?}): {} outcomes for a batch of {} θ: give one per row, in order",
                    outcomes.len(),
                    s.waiting[at].thetas.len()
                )));
            }
            s.waiting.remove(at)
        };
        let outcomes = outcomes
            .into_iter()
            .map(|(success, score, label)| {
                Outcome {
                    success,
                    score,
                    label,
                }
                .sanitized()
            })
            .collect();
        // The run's thread may have stopped meanwhile; then there is nothing to wait for.
        let _ = waiting.reply.send(Some(outcomes));
        if wait {
            self.wait_for(py, None, |s| !s.waiting.is_empty())?;
        }
        Ok(())
    }

    /// Whether the run has ended (finished, or stopped by an error or by `close`).
    #[getter]
    fn done(&self) -> bool {
        self.shared.state().finished.is_some()
    }

    /// None while running or when the outputs were written; the error that stopped the run.
    #[getter]
    fn error(&self) -> Option<String> {
        match &self.shared.state().finished {
            Some(Err(e)) => Some(e.clone()),
            _ => None,
        }
    }

    /// The run directory.
    #[getter]
    fn out(&self) -> PathBuf {
        self.dir.clone()
    }

    /// Appends a line to the run's log (`run.log`, echoed to stderr).
    fn log(&self, message: &str) {
        self.log.line(message);
    }

    /// Stops the run if it is still going (it stays resumable) and waits for it to end.
    fn close(&self, py: Python<'_>) {
        py.detach(|| self.stop());
    }
}

impl Drop for PyRun {
    fn drop(&mut self) {
        self.stop();
    }
}
