//! The subcommands. Each takes its parsed arguments and returns `anyhow::Result`; bad input is
//! marked with [`crate::error::BadInput`] (exit code 2).

use crate::cli::{
    Cli, Cmd, EvalArgs, RenderArgs, ReportArgs, ResumeArgs, RunArgs, SalvageArgs, SampleArgs,
    Threads,
};
use crate::config::{self, EvaluatorSpec, RunConfig};
use crate::error::bad_input;
use crate::external::{ExternalConfig, ExternalEvaluator};
use crate::lock::RunLock;
use crate::log::Log;
use crate::output::{self, RunInfo};
use crate::progress::Progress;
use crate::store::{RunMeta, Store};
use crate::tasks;
use crate::timing::{StageTimes, TimedEvaluator};
use anyhow::{Context, Result};
use manifam::evaluator::{evaluate_within, labels};
use manifam::family::Family;
use manifam::pipeline::{self, Event, RunHooks, StreamKey};
use manifam::{Evaluator, Outcome};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// Environment variable, a testing aid compiled in only with the `test-hooks` feature (this
/// crate's own tests): abort the process (as a crash would) right after the N-th batch recorded by
/// this process. An installed binary ignores it.
pub const ABORT_ENV: &str = "MANIFAM_TEST_ABORT_AFTER_BATCHES";

/// Every evaluation must have failed as `evaluator_error` for this many batches before a run
/// with no success stops (fail fast instead of spending the stratified budget).
pub const FAIL_FAST_BATCHES: u64 = 2;

/// Runs the parsed command line.
pub fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Tasks => {
            print!("{}", tasks::listing());
            Ok(())
        }
        Cmd::Run(a) => run(a),
        Cmd::Resume(a) => resume(a),
        Cmd::Sample(a) => sample(a),
        Cmd::Eval(a) => eval(a),
        Cmd::Render(a) => render(a),
        Cmd::Report(a) => report(a),
        Cmd::Salvage(a) => salvage(a),
    }
}

/// A rayon pool of `threads` threads (default: rayon's choice, one per core).
pub fn build_pool(threads: &Threads) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads.threads {
        b = b.num_threads(n as usize);
    }
    b.build().context("starting the thread pool")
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
}

/// The evaluator a configuration names; external commands are started here. `echo_stderr`:
/// whether workers' stderr is shown on the terminal too (it always goes to the log).
pub fn build_evaluator(
    spec: &EvaluatorSpec,
    log: &Log,
    echo_stderr: bool,
) -> Result<BuiltEvaluator> {
    Ok(match spec {
        EvaluatorSpec::Builtin { name } => BuiltEvaluator::Builtin(Box::new(tasks::find(name)?)),
        EvaluatorSpec::Command {
            command,
            workers,
            timeout_s,
            retries,
            dir,
            max_reply_bytes,
        } => {
            let timeout = Duration::try_from_secs_f64(*timeout_s).map_err(|e| {
                bad_input(format!("config key evaluator.timeout_s = {timeout_s}: {e}"))
            })?;
            let cfg = ExternalConfig {
                command: command.clone(),
                dir: dir.clone(),
                workers: *workers,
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
            self.times.add_evaluator(key.stage, timer.take());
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

#[cfg(not(feature = "test-hooks"))]
fn abort_after_from_env() -> Result<Option<u64>> {
    Ok(None)
}

#[cfg(feature = "test-hooks")]
fn abort_after_from_env() -> Result<Option<u64>> {
    match std::env::var(ABORT_ENV) {
        Err(_) => Ok(None),
        Ok(v) => {
            v.trim().parse::<u64>().map(Some).map_err(|_| {
                bad_input(format!("{ABORT_ENV}={v:?}: give a whole number of batches"))
            })
        }
    }
}

/// Removes a previous run's store and outputs from `dir` (for `--force`, and for the embedding
/// programs of [`crate::embed`]).
pub fn clear_run(dir: &Path) -> Result<()> {
    for name in [
        crate::store::STORE_FILE,
        "run.sqlite-wal",
        "run.sqlite-shm",
        output::MODEL_FILE,
        output::SUMMARY_FILE,
        output::SAMPLES_FILE,
        output::LOG_FILE,
    ] {
        let p = dir.join(name);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
    }
    let c = dir.join(output::CANDIDATES_DIR);
    if c.exists() {
        std::fs::remove_dir_all(&c).with_context(|| format!("removing {}", c.display()))?;
    }
    Ok(())
}

/// The files a run directory may hold before its store exists (a run that stopped before it
/// started); any other entry means the directory is not a run's.
const PRE_STORE_FILES: [&str; 2] = [crate::lock::LOCK_FILE, output::LOG_FILE];

/// Refuses, before anything is written, an `--out` that is a file or a non-empty directory that
/// holds no run (unless `force`): a run would overwrite files that are not its own.
fn check_out_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(bad_input(format!(
            "--out {} is a file, not a directory: choose a directory (it is created if missing)",
            dir.display()
        )));
    }
    if !dir.is_dir() || Store::path_in(dir).exists() || force {
        return Ok(());
    }
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("reading output directory {}", dir.display()))?;
    for entry in entries {
        let name = entry?.file_name();
        if !PRE_STORE_FILES.iter().any(|f| name == *f) {
            return Err(bad_input(format!(
                "--out {} holds files but no run ({} among them): choose an empty or new directory, or pass --force to write the run's files ({}, {}, ...) beside them",
                dir.display(),
                name.to_string_lossy(),
                output::SAMPLES_FILE,
                output::SUMMARY_FILE
            )));
        }
    }
    Ok(())
}

/// `manifam run`.
pub fn run(args: RunArgs) -> Result<()> {
    let resolved = config::resolve(&args.target, args.quick)?;
    let seed = args.seed.or(resolved.seed).unwrap_or(0);
    let config = resolved.config;
    let meta = RunMeta::current(seed, serde_json::to_string(&config)?);
    let dir = args.out.as_path();
    check_out_dir(dir, args.force)?;
    let created_dir = !dir.exists();
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating output directory {}", dir.display()))?;
    let lock = RunLock::acquire(dir)?;
    let store_path = Store::path_in(dir);
    let mut continuing = false;
    if store_path.exists() {
        if args.force {
            clear_run(dir)?;
        } else {
            if Store::is_finished_read_only(&store_path)? {
                return Err(bad_input(format!(
                    "{} already holds a finished run: choose another --out, or pass --force to replace it",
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
    let result = execute(
        dir,
        store,
        &config,
        seed,
        &args.threads,
        args.quiet,
        continuing,
    );
    // A new run whose evaluator could not even start leaves nothing behind: fixing the config
    // and running again is then a new run, not "another configuration".
    if let Err(e) = &result {
        if !continuing && e.downcast_ref::<NotStarted>().is_some() {
            clear_run(dir)?;
            drop(lock);
            let _ = std::fs::remove_file(dir.join(crate::lock::LOCK_FILE));
            if created_dir {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
    result
}

/// Marks an error raised before the pipeline evaluated anything (the evaluator did not start).
#[derive(Debug)]
struct NotStarted;

impl std::fmt::Display for NotStarted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the evaluator did not start")
    }
}

impl std::error::Error for NotStarted {}

/// `manifam resume`.
pub fn resume(args: ResumeArgs) -> Result<()> {
    let dir = args.dir.as_path();
    let store_path = Store::path_in(dir);
    let _lock = if store_path.is_file() {
        Some(RunLock::acquire(dir)?)
    } else {
        None
    };
    let store = Store::open(&store_path)?;
    let stored = store.meta()?;
    store.check_belongs_to(&RunMeta::current(stored.seed, stored.config_json.clone()))?;
    let config: RunConfig = serde_json::from_str(&stored.config_json).map_err(|e| {
        bad_input(format!(
            "run store in {} holds a configuration this manifam cannot read: {e}",
            dir.display()
        ))
    })?;
    execute(
        dir,
        store,
        &config,
        stored.seed,
        &args.threads,
        args.quiet,
        true,
    )
}

fn execute(
    dir: &Path,
    mut store: Store,
    config: &RunConfig,
    seed: u64,
    threads: &Threads,
    quiet: bool,
    continuing: bool,
) -> Result<()> {
    let abort_after = abort_after_from_env()?;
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
    let evaluator =
        build_evaluator(&config.evaluator, &log, !quiet).map_err(|e| e.context(NotStarted))?;
    if let BuiltEvaluator::External(e) = &evaluator {
        if let Some(theta) = store.last_answered_theta()? {
            e.set_known_good(theta);
        }
    }
    let pool = build_pool(threads)?;
    let mut progress = Progress::new(log.clone(), quiet);
    let start = Instant::now();
    let timed = TimedEvaluator::new(&evaluator);
    let (result, replayed, evaluated, times) = {
        let mut hooks = StoreHooks::new(&mut store, &mut progress, abort_after)
            .with_timer(&timed)
            .with_fault_reasons(&evaluator);
        let result = pool.install(|| {
            pipeline::run(
                &config.space,
                &timed,
                &config.pipeline,
                seed,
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
            "the run stopped, nothing of the failed batch was recorded (the log: {}); once the cause is fixed, `manifam resume {}` continues it",
            dir.join(output::LOG_FILE).display(),
            dir.display()
        )
    })?;
    let errors = store.evaluator_errors()?;
    let info = RunInfo {
        config,
        seed,
        seconds,
        threads: pool.current_num_threads(),
        times: &times,
        evaluator_errors: &errors,
    };
    output::write_outputs(dir, &result, &info, &store)?;
    store.mark_finished()?;
    drop(store);
    print!("{}", output::table(&result));
    if errors.count > 0 {
        let line = format!(
            "{} θ ended as {} ({}): see {}",
            errors.count,
            labels::EVALUATOR_ERROR,
            errors.describe(),
            dir.join(output::LOG_FILE).display()
        );
        println!("{line}");
        log.file_line(&line);
    }
    if result.best.is_none() {
        if result.model_candidate().is_none() {
            anyhow::bail!(
                "no candidate reached the target success rate: see {}",
                dir.join(output::SUMMARY_FILE).display()
            );
        }
        // A near miss is still a model: a planner can decide whether its rate is enough.
        eprintln!(
            "warning: no candidate reached the target success rate; {} holds the closest one with \"target_met\": false (see {})",
            dir.join(output::MODEL_FILE).display(),
            dir.join(output::SUMMARY_FILE).display()
        );
    }
    println!("model: {}", dir.join(output::MODEL_FILE).display());
    Ok(())
}

/// Reads a model file: `model.json` or a candidate, whose `"discarded"` marker (added by
/// [`output::candidate_json`]) is set aside with a note on stderr. Every failure is bad input.
pub fn load_model(path: &Path) -> Result<Family> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad_input(format!("model file {}: {e}", path.display())))?;
    let mut value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| bad_input(format!("model file {}: not JSON: {e}", path.display())))?;
    let discarded = value.as_object_mut().and_then(|o| o.remove("discarded"));
    let family = match discarded {
        None => Family::from_json(&text),
        Some(reason) => {
            eprintln!(
                "note: {} is a discarded candidate ({reason})",
                path.display()
            );
            Family::from_json(&value.to_string())
        }
    };
    family.map_err(|e| bad_input(format!("{}: {e}", path.display())))
}

/// θ drawn and written per block by `manifam sample`: memory stays bounded whatever `-n`.
pub const SAMPLE_BLOCK: usize = 65_536;

/// `manifam sample`: CSV on stdout, written block by block; θ outside the model's Ω (a Gaussian's
/// tail can reach past the bounds) are written as drawn and counted in a note on stderr.
pub fn sample(args: SampleArgs) -> Result<()> {
    let family = load_model(&args.model)?;
    let mut rng = manifam::rng::from_seed(args.seed);
    let stdout = std::io::stdout();
    let mut w = csv::Writer::from_writer(std::io::BufWriter::new(stdout.lock()));
    w.write_record(&family.names)?;
    let (mut left, mut outside) = (args.n, 0usize);
    while left > 0 {
        let n = left.min(SAMPLE_BLOCK);
        let x = family
            .sample(n, args.strategy, &mut rng)
            .map_err(|e| bad_input(e.to_string()))?;
        for row in x.row_iter() {
            let inside = row
                .iter()
                .zip(family.lower.iter().zip(&family.upper))
                .all(|(v, (lo, hi))| (lo..=hi).contains(&v));
            outside += !inside as usize;
            w.write_record(row.iter().map(|v| format!("{v:?}")))?;
        }
        left -= n;
    }
    w.flush()?;
    if outside > 0 {
        eprintln!(
            "note: {outside} of {} θ lie outside the model's parameter space Ω (the task's bounds): clip them to the bounds or draw again before using them",
            args.n
        );
    }
    Ok(())
}

/// `manifam salvage`: copies the readable batches of a damaged store into a fresh one.
pub fn salvage(args: SalvageArgs) -> Result<()> {
    let dir = args.dir.as_path();
    let _lock = RunLock::acquire(dir)?;
    let report = crate::store::salvage(&Store::path_in(dir))?;
    println!(
        "salvaged {} evaluations in {} batches ({} unreadable rows dropped, {} batches incomplete); the damaged file is {}; `manifam resume {}` continues the run",
        report.evaluations,
        report.batches,
        report.unreadable_rows,
        report.incomplete_batches,
        report.damaged.display(),
        dir.display()
    );
    Ok(())
}

#[derive(Serialize)]
struct RandomEval {
    task: String,
    evaluations: usize,
    successes: usize,
    success_fraction: f64,
    labels: BTreeMap<String, usize>,
    seconds: f64,
    rollouts_per_second: f64,
}

/// `manifam eval`.
pub fn eval(args: EvalArgs) -> Result<()> {
    let config = config::resolve(&args.target, true)?.config;
    let log = Log::stderr();
    let evaluator = build_evaluator(&config.evaluator, &log, true)?;
    let pool = build_pool(&args.threads)?;
    let mut out = std::io::stdout().lock();
    if let Some(theta) = args.theta {
        let d = config.space.dim();
        if theta.len() != d {
            return Err(bad_input(format!(
                "--theta has {} values, task {} has {d} dimensions ({})",
                theta.len(),
                config.task,
                config.space.names().join(", ")
            )));
        }
        let outcome = pool
            .install(|| evaluate_within(&evaluator, &config.space, std::slice::from_ref(&theta)))?
            .remove(0);
        writeln!(out, "{}", serde_json::to_string(&outcome)?)?;
        return Ok(());
    }
    let n = args.random.expect("clap requires --theta or --random");
    let thetas = config
        .space
        .latin_hypercube(n, &mut manifam::rng::from_seed(args.seed));
    let start = Instant::now();
    let outcomes = pool.install(|| evaluate_within(&evaluator, &config.space, &thetas))?;
    let seconds = start.elapsed().as_secs_f64();
    let mut label_counts = BTreeMap::new();
    let mut successes = 0;
    for o in outcomes {
        successes += o.success as usize;
        *label_counts
            .entry(o.display_label().to_string())
            .or_insert(0) += 1;
    }
    let summary = RandomEval {
        task: config.task,
        evaluations: n,
        successes,
        success_fraction: if n == 0 {
            0.0
        } else {
            successes as f64 / n as f64
        },
        labels: label_counts,
        seconds,
        rollouts_per_second: if seconds > 0.0 {
            n as f64 / seconds
        } else {
            0.0
        },
    };
    writeln!(out, "{}", serde_json::to_string(&summary)?)?;
    Ok(())
}

/// `manifam render`.
pub fn render(args: RenderArgs) -> Result<()> {
    use manifam::Task as _;
    let ext = args
        .out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("png" | "gif")) {
        return Err(bad_input(format!(
            "--out {}: give a .png (filmstrip) or .gif (animation) file",
            args.out.display()
        )));
    }
    let known = tasks::find(&args.task)?;
    if let Some(task) =
        manifam_sim::tasks3d::Rotate3d::paper_tasks(manifam_sim::tasks3d::default_hand3d())
            .into_iter()
            .find(|t| t.name() == args.task)
    {
        check_theta(task.space(), task.name(), &args.theta)?;
        let outcome = task
            .render(&args.theta, &args.out)
            .with_context(|| format!("rendering {}", args.out.display()))?;
        println!("{}", serde_json::to_string(&outcome)?);
        return Ok(());
    }
    let Some(task) = manifam_sim::tasks::Rotate2d::paper_tasks(manifam_sim::tasks::default_hand())
        .into_iter()
        .find(|t| t.name() == args.task)
    else {
        return Err(bad_input(format!(
            "task {} cannot render: only the soft-hand tasks (rotate2d-a, -b, -c, rotate3d, rotate3d-wide) have pictures",
            known.name()
        )));
    };
    check_theta(task.space(), task.name(), &args.theta)?;
    let (outcome, rollout) = task.record(&args.theta);
    let traj = rollout
        .trajectory
        .context("the simulator recorded no trajectory")?;
    manifam_sim::render::render(&traj, &args.out)
        .with_context(|| format!("rendering {}", args.out.display()))?;
    println!("{}", serde_json::to_string(&outcome)?);
    Ok(())
}

/// θ for `manifam render`: one value per dimension, inside Ω.
fn check_theta(space: &manifam::ParamSpace, task: &str, theta: &[f64]) -> Result<()> {
    let d = space.dim();
    if theta.len() != d {
        return Err(bad_input(format!(
            "--theta has {} values, task {task} has {d} dimensions",
            theta.len()
        )));
    }
    if !space.contains(theta) {
        return Err(bad_input(format!("--theta lies outside Ω of task {task}")));
    }
    Ok(())
}

/// `manifam report`.
pub fn report(args: ReportArgs) -> Result<()> {
    let slice = match args.slice.as_deref() {
        None => None,
        Some(&[i, j]) => Some((i, j)),
        Some(other) => {
            return Err(bad_input(format!(
                "--slice takes two dimensions I,J, not {} values",
                other.len()
            )))
        }
    };
    let summary_path = args.dir.join(output::SUMMARY_FILE);
    if !summary_path.is_file() {
        return Err(bad_input(format!(
            "{} holds no finished run (no {})",
            args.dir.display(),
            output::SUMMARY_FILE
        )));
    }
    if let Some((i, j)) = slice {
        let d = std::fs::read_to_string(&summary_path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["config"]["space"]["lower"].as_array().map(Vec::len));
        if i == j {
            return Err(bad_input(format!(
                "--slice {i},{j}: give two different dimensions"
            )));
        }
        if let Some(d) = d {
            if i >= d || j >= d {
                return Err(bad_input(format!(
                    "--slice {i},{j}: the run has {d} parameters, numbered 0 to {} (0-based)",
                    d - 1
                )));
            }
        }
    }
    let opts = crate::report::ReportOptions {
        slice,
        ..Default::default()
    };
    let page = crate::report::write_report(&args.dir, &opts)?;
    println!("{}", page.display());
    Ok(())
}
