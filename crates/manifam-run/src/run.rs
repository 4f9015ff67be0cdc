//! A run from start to outputs, for the `manifam` command and for programs that embed manifam
//! (the Python package): one way to open a run directory and one way to execute a run in it.
//!
//! [`open_run`] does what every run does before the pipeline starts (the directory's lock, a new
//! store or the continuation of an unfinished one of the same configuration and seed),
//! [`resume_run`] opens an unfinished run from its stored configuration and seed, and
//! [`execute_with`] runs the pipeline over that store with an evaluator and writes `model.json`,
//! `candidates/`, `samples.csv` and `summary.json`. The configuration stored with the run is the
//! caller's, so `manifam resume DIR` continues a run made from Python when its
//! [`EvaluatorSpec`](crate::config::EvaluatorSpec) names an evaluator the command can start.

use crate::config::RunConfig;
use crate::dir::clear_run;
use crate::error::bad_input;
use crate::evaluator::{build_pool, BuiltEvaluator};
use crate::hooks::StoreHooks;
use crate::lock::{RunLock, LOCK_FILE};
use crate::log::Log;
use crate::output::{self, RunInfo};
use crate::progress::Progress;
use crate::store::{EvaluatorErrors, RunMeta, Store};
use crate::timing::TimedEvaluator;
use anyhow::{Context, Result};
use manifam::pipeline::{self, RunResult};
use manifam::Evaluator;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A run directory opened for one process: its lock, its store and its log.
pub struct OpenRun {
    /// The run directory.
    pub dir: PathBuf,
    /// The configuration stored with the run.
    pub config: RunConfig,
    /// The run seed.
    pub seed: u64,
    /// Whether the store already held this run (it is continued, as `manifam resume` does).
    pub continuing: bool,
    /// `run.log`, shared with whoever embeds the run.
    pub log: Log,
    created_dir: bool,
    store: Store,
    lock: RunLock,
}

/// Opens `dir` for a run of `config` with `seed`, as `manifam run --out dir` does: creates the
/// directory and the store, or continues an unfinished run of the same configuration and seed.
/// A directory holding a finished run, or another run, is refused (bad input) unless `force`,
/// which clears it first.
pub fn open_run(dir: &Path, config: RunConfig, seed: u64, force: bool) -> Result<OpenRun> {
    let meta = RunMeta::current(seed, serde_json::to_string(&config)?);
    let created_dir = !dir.exists();
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating output directory {}", dir.display()))?;
    let lock = RunLock::acquire(dir)?;
    let store_path = Store::path_in(dir);
    let mut continuing = false;
    if store_path.exists() {
        if force {
            clear_run(dir)?;
        } else {
            if Store::is_finished_read_only(&store_path)? {
                return Err(bad_input(format!(
                    "{} already holds a finished run: choose another output directory (--out), or replace it (--force; from Python, force=True)",
                    dir.display()
                )));
            }
            Store::open(&store_path)?.check_belongs_to(&meta)?;
            continuing = true;
        }
    }
    let store = if continuing {
        Store::open(&store_path)?
    } else {
        Store::create(&store_path, &meta)?
    };
    OpenRun::new(dir, config, seed, continuing, created_dir, store, lock)
}

/// Opens the unfinished run in `dir` with the configuration and seed stored with it, as
/// `manifam resume dir` does.
pub fn resume_run(dir: &Path) -> Result<OpenRun> {
    let store_path = Store::path_in(dir);
    let lock = if store_path.is_file() {
        Some(RunLock::acquire(dir)?)
    } else {
        None
    };
    let store = Store::open(&store_path)?;
    let lock = lock.expect("Store::open refuses a missing store");
    let stored = store.meta()?;
    store.check_belongs_to(&RunMeta::current(stored.seed, stored.config_json.clone()))?;
    let config: RunConfig = serde_json::from_str(&stored.config_json).map_err(|e| {
        bad_input(format!(
            "run store in {} holds a configuration this manifam cannot read: {e}",
            dir.display()
        ))
    })?;
    OpenRun::new(dir, config, stored.seed, true, false, store, lock)
}

impl OpenRun {
    fn new(
        dir: &Path,
        config: RunConfig,
        seed: u64,
        continuing: bool,
        created_dir: bool,
        store: Store,
        lock: RunLock,
    ) -> Result<OpenRun> {
        let log = Log::open(&dir.join(output::LOG_FILE))
            .with_context(|| format!("opening the log in {}", dir.display()))?;
        let stored = store.evaluation_count()?;
        log.line(&format!(
            "manifam {}: {} task {} with seed {seed} in {} ({stored} evaluations in the store)",
            env!("CARGO_PKG_VERSION"),
            if continuing { "continuing" } else { "starting" },
            config.task,
            dir.display()
        ));
        Ok(OpenRun {
            dir: dir.to_path_buf(),
            config,
            seed,
            continuing,
            log,
            created_dir,
            store,
            lock,
        })
    }

    /// The last θ of the store that the evaluator answered (not `evaluator_error`): what an
    /// external evaluator sends to check that it still works.
    pub fn last_answered_theta(&self) -> Result<Option<Vec<f64>>> {
        self.store.last_answered_theta()
    }

    /// Leaves no trace of a new run whose evaluator could not even start: fixing the
    /// configuration and running again is then a new run, not "another configuration". A
    /// continued run is kept as it is.
    pub fn abandon(self) -> Result<()> {
        if self.continuing {
            return Ok(());
        }
        let OpenRun {
            dir,
            created_dir,
            store,
            lock,
            log,
            ..
        } = self;
        drop((store, log));
        clear_run(&dir)?;
        drop(lock);
        let _ = std::fs::remove_file(dir.join(LOCK_FILE));
        if created_dir {
            let _ = std::fs::remove_dir(&dir);
        }
        Ok(())
    }
}

/// How [`execute_with`] runs: everything besides the run and its evaluator.
#[derive(Default)]
pub struct ExecuteOptions<'a> {
    /// Threads of the pool (default: one per core).
    pub threads: Option<usize>,
    /// Status lines instead of progress bars.
    pub quiet: bool,
    /// Abort the process after this many recorded batches (the crash tests' hook).
    pub abort_after: Option<u64>,
    /// The evaluator the configuration names, asked why a θ ended as `evaluator_error`.
    pub faults: Option<&'a BuiltEvaluator>,
}

/// A run that reached its outputs.
pub struct Executed {
    /// The pipeline's result, also when no candidate reached the target.
    pub result: RunResult,
    /// θ of the run that ended as `evaluator_error`, and why.
    pub evaluator_errors: EvaluatorErrors,
    /// The run directory.
    pub dir: PathBuf,
    /// `run.log`.
    pub log: Log,
}

/// Runs the pipeline of `run` with `evaluator`, then writes the run directory's outputs and marks
/// the store finished. An error leaves the store unfinished: the run can be continued.
pub fn execute_with(
    mut run: OpenRun,
    evaluator: &dyn Evaluator,
    options: ExecuteOptions<'_>,
) -> Result<Executed> {
    let config = &run.config;
    let log = run.log.clone();
    let pool = build_pool(options.threads)?;
    let mut progress = Progress::new(log.clone(), options.quiet);
    let start = Instant::now();
    let timed = TimedEvaluator::new(evaluator);
    let (result, replayed, evaluated, times) = {
        let mut hooks =
            StoreHooks::new(&mut run.store, &mut progress, options.abort_after).with_timer(&timed);
        if let Some(faults) = options.faults {
            hooks = hooks.with_fault_reasons(faults);
        }
        let result = pool.install(|| {
            pipeline::run(
                &config.space,
                &timed,
                &config.pipeline,
                run.seed,
                &config.task,
                &mut hooks,
            )
        });
        (result, hooks.replayed, hooks.evaluated, hooks.times)
    };
    progress.finish();
    let seconds = start.elapsed().as_secs_f64();
    log.line(&format!(
        "{replayed} evaluations served from the store, {evaluated} evaluated, {seconds:.1} s"
    ));
    let (in_evaluator, in_store) = (
        times.evaluator.iter().sum::<f64>(),
        times.store.iter().sum::<f64>(),
    );
    log.line(&format!(
        "time: {in_evaluator:.1} s in the evaluator, {in_store:.1} s in the store, {:.1} s in the rest (fitting, sampling)",
        (seconds - in_evaluator - in_store).max(0.0)
    ));
    let result = result.with_context(|| {
        format!(
            "the run stopped, nothing of the failed batch was recorded (the log: {}); once the cause is fixed, running it again with the same output directory, or `manifam resume {}`, continues it",
            run.dir.join(output::LOG_FILE).display(),
            run.dir.display()
        )
    })?;
    let errors = run.store.evaluator_errors()?;
    let info = RunInfo {
        config,
        seed: run.seed,
        seconds,
        threads: pool.current_num_threads(),
        times: &times,
        evaluator_errors: &errors,
    };
    output::write_outputs(&run.dir, &result, &info, &run.store)?;
    run.store.mark_finished()?;
    let OpenRun { dir, log, .. } = run;
    Ok(Executed {
        result,
        evaluator_errors: errors,
        dir,
        log,
    })
}
