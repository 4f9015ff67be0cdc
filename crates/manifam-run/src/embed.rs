//! Runs for programs that embed manifam (the Python package): the run directory of `manifam run`,
//! with an evaluator the caller supplies instead of one the configuration names.
//!
//! [`open_run`] does what `manifam run` does before the pipeline starts (the directory's lock, a
//! new store or the continuation of an unfinished one of the same configuration and seed);
//! [`execute_with`] runs the pipeline over that store and writes `model.json`, `candidates/`,
//! `samples.csv` and `summary.json` exactly as the command does. The configuration stored with the
//! run is the caller's, so `manifam resume DIR` continues such a run when its
//! [`EvaluatorSpec`](crate::config::EvaluatorSpec) names an evaluator the command can start.

use crate::config::RunConfig;
use crate::error::bad_input;
use crate::evaluator::build_pool;
use crate::hooks::StoreHooks;
use crate::lock::RunLock;
use crate::log::Log;
use crate::output::{self, RunInfo};
use crate::progress::Progress;
use crate::store::{RunMeta, Store};
use crate::timing::TimedEvaluator;
use anyhow::{Context, Result};
use manifam::pipeline::{self, Event, RunHooks, RunResult, StreamKey};
use manifam::{Evaluator, Outcome};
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
    store: Store,
    _lock: RunLock,
}

/// Opens `dir` for a run of `config` with `seed`, as `manifam run --out dir` does: creates the
/// directory and the store, or continues an unfinished run of the same configuration and seed.
/// A directory holding a finished run, or another run, is refused (bad input) unless `force`,
/// which clears it first.
pub fn open_run(dir: &Path, config: RunConfig, seed: u64, force: bool) -> Result<OpenRun> {
    let meta = RunMeta::current(seed, serde_json::to_string(&config)?);
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating output directory {}", dir.display()))?;
    let lock = RunLock::acquire(dir)?;
    let store_path = Store::path_in(dir);
    let mut continuing = false;
    if store_path.exists() {
        if force {
            crate::dir::clear_run(dir)?;
        } else {
            if Store::is_finished_read_only(&store_path)? {
                return Err(bad_input(format!(
                    "{} already holds a finished run: choose another output directory, or force to replace it",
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
    let log = Log::open(&dir.join(output::LOG_FILE))
        .with_context(|| format!("opening the log in {}", dir.display()))?;
    Ok(OpenRun {
        dir: dir.to_path_buf(),
        config,
        seed,
        continuing,
        log,
        store,
        _lock: lock,
    })
}

/// [`StoreHooks`] that also tell the embedding program which batch is evaluated next.
struct AnnouncingHooks<'a> {
    inner: StoreHooks<'a>,
    announce: &'a (dyn Fn(&StreamKey) + Sync),
}

impl RunHooks for AnnouncingHooks<'_> {
    fn replay(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
    ) -> manifam::Result<Option<Vec<Outcome>>> {
        let stored = self.inner.replay(key, thetas)?;
        if stored.is_none() {
            (self.announce)(key);
        }
        Ok(stored)
    }

    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        self.inner.record(key, thetas, outcomes)
    }

    fn event(&mut self, event: &Event) {
        self.inner.event(event);
    }
}

/// Runs the pipeline of `run` with `evaluator`, then writes the run directory's outputs and marks
/// the store finished, as `manifam run` does. Before each batch that the store does not hold,
/// `announce` receives its key (the pipeline then calls `evaluator.evaluate_batch` with the θ of
/// that batch that lie inside Ω, on the same thread). `quiet` prints status lines instead of
/// progress bars. Returns the pipeline's result, also when no candidate reached the target.
/// An error leaves the store unfinished: the run can be continued.
pub fn execute_with(
    mut run: OpenRun,
    evaluator: &dyn Evaluator,
    threads: Option<usize>,
    quiet: bool,
    announce: &(dyn Fn(&StreamKey) + Sync),
) -> Result<RunResult> {
    let config = &run.config;
    let log = run.log.clone();
    let stored = run.store.evaluation_count()?;
    log.line(&format!(
        "manifam {}: {} task {} with seed {} in {} ({stored} evaluations in the store)",
        env!("CARGO_PKG_VERSION"),
        if run.continuing {
            "continuing"
        } else {
            "starting"
        },
        config.task,
        run.seed,
        run.dir.display()
    ));
    let pool = build_pool(threads)?;
    let mut progress = Progress::new(log.clone(), quiet);
    let start = Instant::now();
    let timed = TimedEvaluator::new(evaluator);
    let (result, replayed, evaluated, times) = {
        let mut hooks = AnnouncingHooks {
            inner: StoreHooks::new(&mut run.store, &mut progress, None).with_timer(&timed),
            announce,
        };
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
        let h = hooks.inner;
        (result, h.replayed, h.evaluated, h.times)
    };
    progress.finish();
    let seconds = start.elapsed().as_secs_f64();
    log.line(&format!(
        "{replayed} evaluations served from the store, {evaluated} evaluated, {seconds:.1} s"
    ));
    let result = result.with_context(|| {
        format!(
            "the run stopped; running it again with the same output directory, or `manifam resume {}`, continues it",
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
    Ok(result)
}
