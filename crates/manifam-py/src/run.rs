//! `manifam._native.Run`: a run driven from Python by ask/tell.
//!
//! The pipeline has one entry point that calls an evaluator, so control is inverted: the run
//! executes on its own thread ([`manifam_run::run::execute_with`], the same code path and run
//! directory as `manifam run`) with an evaluator that hands each batch to Python over a channel
//! and blocks until Python tells its outcomes. The pipeline evaluates one batch at a time, in an
//! order fixed by the seed, so the batches asked for and the results are the same as those of a
//! run whose evaluator returned the same outcomes, whatever the thread count.
//!
//! After every `tell` (and on creation) the Python side waits, with the GIL released, until the
//! run either asks for its next batch or ends, so `done` is exact. Ctrl-C while waiting raises
//! `KeyboardInterrupt`; `close` then stops the run: the evaluator answers the pipeline with an
//! error, nothing more is recorded, and the store stays unfinished and resumable.

use crate::space::Space;
use manifam::evaluator::labels;
use manifam::pipeline::StreamKey;
use manifam::{Evaluator, EvaluatorError, Outcome};
use manifam_run::config::{pipeline_params_for, EvaluatorSpec, RunConfig};
use manifam_run::error::BadInput;
use manifam_run::log::Log;
use manifam_run::store::stage_from_number;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::Duration;

/// What the run's thread sends to Python.
enum ToPy {
    /// Evaluate these θ (the ones of batch `key` inside Ω).
    Ask(StreamKey, Vec<Vec<f64>>),
    /// The run ended: outputs written, or the error that stopped it.
    Finished(Result<(), String>),
}

/// What Python sends to the run's thread.
enum FromPy {
    Tell(Vec<Outcome>),
    Stop,
}

/// The message an evaluator returns to the pipeline when Python stops the run.
const STOPPED: &str = "the run was stopped from Python before this batch was evaluated";

/// An evaluator whose outcomes come from Python, one batch at a time.
struct ChannelEvaluator {
    next_key: Mutex<Option<StreamKey>>,
    to_py: Sender<ToPy>,
    from_py: Mutex<Receiver<FromPy>>,
    stopped: AtomicBool,
}

impl Evaluator for ChannelEvaluator {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        // Reached only after a panic inside `evaluate_batch`, which this evaluator never has.
        match self.evaluate_batch(&[theta.to_vec()]) {
            Ok(mut v) => v
                .pop()
                .unwrap_or_else(|| Outcome::failure(labels::EVALUATOR_ERROR)),
            Err(_) => Outcome::failure(labels::EVALUATOR_ERROR),
        }
    }

    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        if self.stopped.load(Ordering::SeqCst) {
            return Err(EvaluatorError(STOPPED.into()));
        }
        let key = self
            .next_key
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
            .expect("the hooks announce every batch before it is evaluated");
        if self.to_py.send(ToPy::Ask(key, thetas.to_vec())).is_err() {
            self.stopped.store(true, Ordering::SeqCst);
            return Err(EvaluatorError(STOPPED.into()));
        }
        let answer = self
            .from_py
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .recv();
        match answer {
            Ok(FromPy::Tell(outcomes)) => Ok(outcomes),
            Ok(FromPy::Stop) | Err(_) => {
                self.stopped.store(true, Ordering::SeqCst);
                Err(EvaluatorError(STOPPED.into()))
            }
        }
    }
}

/// A batch key as Python sees it: `(stage, m, k, iteration, batch)`, the stage by name.
type PyKey = (String, u64, u64, u64, u64);

fn py_key(key: &StreamKey) -> PyKey {
    let stage = stage_from_number(key.stage)
        .map(|s| s.as_str().to_string())
        .unwrap_or_else(|| key.stage.to_string());
    (stage, key.m, key.k, key.iteration, key.batch)
}

fn to_py_err(e: anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    if e.chain().any(|c| c.is::<BadInput>()) {
        PyValueError::new_err(message)
    } else {
        PyRuntimeError::new_err(message)
    }
}

/// What Python knows of the run; locked only briefly, never while waiting, so another thread
/// that holds the GIL and asks `done` cannot deadlock with one that waits.
struct State {
    thread: Option<JoinHandle<()>>,
    /// The batch asked for and not yet told.
    pending: Option<(StreamKey, Vec<Vec<f64>>)>,
    /// Set once the run's thread has ended.
    finished: Option<Result<(), String>>,
}

/// A run of the pipeline whose batches Python evaluates: `ask` for a batch, `tell` its outcomes.
#[pyclass(module = "manifam._native", name = "Run")]
pub struct PyRun {
    to_run: Sender<FromPy>,
    from_run: Mutex<Receiver<ToPy>>,
    state: Mutex<State>,
    dir: PathBuf,
    dim: usize,
    log: Log,
}

impl PyRun {
    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Waits, with the GIL released, until the run asks for a batch or ends; checks for Ctrl-C
    /// every 100 ms.
    fn wait(&self, py: Python<'_>) -> PyResult<()> {
        loop {
            {
                let s = self.state();
                if s.finished.is_some() || s.pending.is_some() {
                    return Ok(());
                }
            }
            let got = py.detach(|| {
                self.from_run
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .recv_timeout(Duration::from_millis(100))
            });
            match got {
                Ok(ToPy::Ask(key, thetas)) => self.state().pending = Some((key, thetas)),
                Ok(ToPy::Finished(r)) => self.finish(r),
                Err(RecvTimeoutError::Timeout) => py.check_signals()?,
                Err(RecvTimeoutError::Disconnected) => {
                    self.finish(Err("the run's thread ended without a result".into()))
                }
            }
        }
    }

    fn finish(&self, r: Result<(), String>) {
        let thread = {
            let mut s = self.state();
            s.finished = Some(r);
            s.thread.take()
        };
        if let Some(t) = thread {
            // It has sent its last message and is returning.
            let _ = t.join();
        }
    }

    /// Stops the run if it is still going and waits for its thread to end.
    fn stop(&self) {
        {
            let mut s = self.state();
            if s.finished.is_some() {
                return;
            }
            s.pending = None;
        }
        let _ = self.to_run.send(FromPy::Stop);
        loop {
            let got = self
                .from_run
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .recv();
            match got {
                Ok(ToPy::Ask(..)) => {
                    let _ = self.to_run.send(FromPy::Stop);
                }
                Ok(ToPy::Finished(r)) => return self.finish(r),
                Err(_) => return self.finish(Err(STOPPED.into())),
            }
        }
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
        let (to_py, from_run) = channel();
        let (to_run, from_py) = channel();
        let thread = std::thread::Builder::new()
            .name("manifam-run".into())
            .spawn(move || {
                let evaluator = ChannelEvaluator {
                    next_key: Mutex::new(None),
                    to_py: to_py.clone(),
                    from_py: Mutex::new(from_py),
                    stopped: AtomicBool::new(false),
                };
                let announce = |key: &StreamKey| {
                    *evaluator.next_key.lock().unwrap_or_else(|p| p.into_inner()) = Some(*key);
                };
                let options = manifam_run::run::ExecuteOptions {
                    threads,
                    quiet,
                    announce: Some(&announce),
                    ..Default::default()
                };
                let result = manifam_run::run::execute_with(open, &evaluator, options);
                let _ = to_py.send(ToPy::Finished(
                    result.map(|_| ()).map_err(|e| format!("{e:#}")),
                ));
            })
            .map_err(|e| PyRuntimeError::new_err(format!("starting the run's thread: {e}")))?;
        let run = PyRun {
            to_run,
            from_run: Mutex::new(from_run),
            state: Mutex::new(State {
                thread: Some(thread),
                pending: None,
                finished: None,
            }),
            dir,
            dim: d,
            log,
        };
        run.wait(py)?;
        Ok(run)
    }

    /// The next batch: `(key, thetas)` with thetas of shape (n, d), or None once the run is done.
    /// Asking again before telling returns the same batch.
    fn ask<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<(PyKey, Bound<'py, numpy::PyArray2<f64>>)>> {
        self.wait(py)?;
        Ok(self
            .state()
            .pending
            .as_ref()
            .map(|(key, thetas)| (py_key(key), crate::arrays::thetas_to(py, thetas, self.dim))))
    }

    /// The outcomes of the batch `key`, one `(success, score, label)` per θ, in order. Returns
    /// once the run has asked for its next batch or ended.
    fn tell(
        &self,
        py: Python<'_>,
        key: PyKey,
        outcomes: Vec<(bool, Option<f64>, Option<String>)>,
    ) -> PyResult<()> {
        {
            let mut state = self.state();
            let Some((pending, thetas)) = state.pending.as_ref() else {
                return Err(PyRuntimeError::new_err(match &state.finished {
                    Some(_) => "the run is done: nothing to tell".to_string(),
                    None => "no batch is waiting for outcomes: call ask() first".to_string(),
                }));
            };
            if py_key(pending) != key {
                return Err(PyValueError::new_err(format!(
                    "tell({key:?}): the batch waiting for outcomes is {:?}",
                    py_key(pending)
                )));
            }
            if outcomes.len() != thetas.len() {
                return Err(PyValueError::new_err(format!(
                    "{} outcomes for a batch of {} θ: give one per row, in order",
                    outcomes.len(),
                    thetas.len()
                )));
            }
            state.pending = None;
        }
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
        if self.to_run.send(FromPy::Tell(outcomes)).is_err() {
            self.finish(Err("the run's thread ended".into()));
            return Ok(());
        }
        self.wait(py)
    }

    /// Whether the run has ended (finished, or stopped by an error or by `close`).
    #[getter]
    fn done(&self) -> bool {
        self.state().finished.is_some()
    }

    /// None while running or when the outputs were written; the error that stopped the run.
    #[getter]
    fn error(&self) -> Option<String> {
        match &self.state().finished {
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
