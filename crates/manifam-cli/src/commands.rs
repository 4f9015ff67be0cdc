//! The subcommands. Each takes its parsed arguments and returns `anyhow::Result`; bad input is
//! marked with [`crate::error::BadInput`] (exit code 2).

use crate::cli::{
    Cli, Cmd, EvalArgs, RenderArgs, ReportArgs, ResumeArgs, RunArgs, SalvageArgs, SampleArgs,
    Threads,
};
use crate::config::{self, RunConfig};
use crate::error::bad_input;
use crate::lock::RunLock;
use crate::log::Log;
use crate::output::{self, RunInfo};
use crate::progress::Progress;
use crate::store::{RunMeta, Store};
use crate::tasks;
use crate::timing::TimedEvaluator;
use anyhow::{Context, Result};
use manifam::evaluator::{evaluate_within, labels};
use manifam::family::Family;
use manifam::pipeline;
use manifam_run::dir::{check_out_dir, clear_run, NotStarted};
use manifam_run::evaluator::{build_evaluator, build_pool, BuiltEvaluator};
use manifam_run::hooks::{abort_after_from_env, StoreHooks};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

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
    let pool = build_pool(threads.threads.map(|n| n as usize))?;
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
    let pool = build_pool(args.threads.threads.map(|n| n as usize))?;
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
