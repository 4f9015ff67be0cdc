//! The subcommands. Each takes its parsed arguments and returns `anyhow::Result`; bad input is
//! marked with [`manifam_run::error::BadInput`] (exit code 2).

use crate::cli::{
    Cli, Cmd, CompareArgs, EvalArgs, RenderArgs, ReportArgs, ResumeArgs, RunArgs, SalvageArgs,
    SampleArgs, Threads,
};
use anyhow::{Context, Result};
use manifam::evaluator::{evaluate_within, labels};
use manifam_run::config::{self, EvaluatorSpec};
use manifam_run::dir::{check_out_dir, NotStarted};
use manifam_run::error::bad_input;
use manifam_run::evaluator::{build_evaluator, build_pool, run_threads, BuiltEvaluator};
use manifam_run::hooks::abort_after_from_env;
use manifam_run::lock::RunLock;
use manifam_run::log::Log;
use manifam_run::output;
use manifam_run::run::{execute_with, open_run, resume_run, ExecuteOptions, Executed, OpenRun};
use manifam_run::store::Store;
use manifam_run::tasks;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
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
        Cmd::Compare(a) => compare(a),
    }
}

/// `manifam run`.
pub fn run(args: RunArgs) -> Result<()> {
    let resolved = config::resolve(&args.target, args.quick)?;
    let seed = args.seed.or(resolved.seed).unwrap_or(0);
    check_out_dir(&args.out, args.force)?;
    let run = open_run(&args.out, resolved.config, seed, args.force)?;
    execute(run, &args.threads, args.quiet)
}

/// `manifam resume`.
pub fn resume(args: ResumeArgs) -> Result<()> {
    execute(resume_run(&args.dir)?, &args.threads, args.quiet)
}

/// Starts the run's evaluator, executes the run and prints its table and where the model is.
fn execute(run: OpenRun, threads: &Threads, quiet: bool) -> Result<()> {
    let abort_after = abort_after_from_env()?;
    let evaluator = match build_evaluator(&run.config.evaluator, &run.log, !quiet) {
        Ok(e) => e,
        Err(e) => {
            run.abandon()?;
            return Err(e.context(NotStarted));
        }
    };
    if let BuiltEvaluator::External(e) = &evaluator {
        if let Some(theta) = run.last_answered_theta()? {
            e.set_known_good(theta);
        }
    }
    let threads = run_threads(
        threads.threads.map(|n| n as usize),
        &evaluator,
        run.config.pipeline.concurrent_candidates,
    );
    let options = ExecuteOptions {
        threads,
        quiet,
        abort_after,
        faults: Some(&evaluator),
    };
    let Executed {
        result,
        evaluator_errors: errors,
        dir,
        log,
    } = execute_with(run, &evaluator, options)?;
    print!("{}", crate::table::table(&result));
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

/// θ drawn and written per block by `manifam sample`: memory stays bounded whatever `-n`.
pub const SAMPLE_BLOCK: usize = 65_536;

/// `manifam sample`: CSV on stdout, written block by block; θ outside the model's Ω (a Gaussian's
/// tail can reach past the bounds) are written as drawn and counted in a note on stderr.
pub fn sample(args: SampleArgs) -> Result<()> {
    let family = output::load_model(&args.model)?;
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

/// `manifam compare`: the table on stdout, the picture with `--plot`.
pub fn compare(args: CompareArgs) -> Result<()> {
    let rows = crate::compare::load(&args.dirs)?;
    print!("{}", crate::compare::table(&rows));
    if let Some(path) = &args.plot {
        crate::compare::plot(&rows, path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `manifam salvage`: copies the readable batches of a damaged store into a fresh one.
pub fn salvage(args: SalvageArgs) -> Result<()> {
    let dir = args.dir.as_path();
    let _lock = RunLock::acquire(dir)?;
    let report = manifam_run::store::salvage(&Store::path_in(dir))?;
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
    let (name, hand) = if args.task.ends_with(".toml") {
        match config::resolve(&args.task, false)?.config.evaluator {
            EvaluatorSpec::Builtin { name, hand } => (name, hand),
            _ => {
                return Err(bad_input(format!(
                    "{} does not run a built-in task: only the built-in soft-hand tasks (rotate2d-a, -b, -c, rotate3d, rotate3d-wide) can render",
                    args.task
                )))
            }
        }
    } else {
        (args.task.clone(), None)
    };
    let known = tasks::find(&name)?;
    if let Some(task) =
        manifam_sim::tasks3d::Rotate3d::paper_tasks(manifam_sim::tasks3d::default_hand3d())
            .into_iter()
            .find(|t| t.name() == name)
    {
        if hand.is_some() {
            return Err(bad_input(format!(
                "{}: [hand] sets the 2-D hand's parameters and does not apply to {name}",
                args.task
            )));
        }
        check_theta(task.space(), task.name(), &args.theta)?;
        let outcome = task
            .render(&args.theta, &args.out)
            .with_context(|| format!("rendering {}", args.out.display()))?;
        println!("{}", serde_json::to_string(&outcome)?);
        return Ok(());
    }
    let task = manifam_sim::tasks::rotate2d(&name, hand.as_ref())
        .map_err(|e| bad_input(format!("config section [hand]: {e}")))?;
    let Some(task) = task else {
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
    let defaults = crate::report::ReportOptions::default();
    let model_samples = args.model_samples.unwrap_or(defaults.model_samples);
    if model_samples == 0 {
        return Err(bad_input(
            "--model-samples 0 leaves Figure 3's model panels empty: give at least 1",
        ));
    }
    let opts = crate::report::ReportOptions {
        slice,
        model_samples,
        ..defaults
    };
    let page = crate::report::write_report(&args.dir, &opts)?;
    println!("{}", page.display());
    Ok(())
}
