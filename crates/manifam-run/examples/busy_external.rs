//! How busy a pool of slow external worker processes stays over a whole run, one candidate at a
//! time against several (`concurrent_candidates`): the external-process version of the core's
//! `busy_workers` example, through the same run code as `manifam run`.
//!
//! The evaluator is WORKERS processes (default 32) of this example started as workers, each
//! speaking the JSON Lines protocol and taking 50 ms per θ (a sleep, then ring6's outcome).
//! Each worker measures the time it spends on requests and writes it to a file when its stdin
//! closes. Busy fraction = worker-time spent on requests / (WORKERS × wall time of the run).
//! The task is ring6 with the quick parameters and a grid of four k, so that its one round has
//! four candidates. All runs must give the same model.
//!
//! ```text
//! cargo run --release -p manifam-run --example busy_external [-- WORKERS [CONCURRENCY…]]
//! ```

use manifam::pipeline::{PipelineParams, SearchPlan};
use manifam::testfns::ring6;
use manifam::{Evaluator, Task};
use manifam_run::config::{EvaluatorSpec, RunConfig};
use manifam_run::evaluator::{build_evaluator, run_threads};
use manifam_run::external::{OnError, DEFAULT_MAX_REPLY_BYTES};
use manifam_run::run::{execute_with, open_run, ExecuteOptions};
use std::io::{BufRead, Write};
use std::path::Path;
use std::time::{Duration, Instant};

const PER_THETA: Duration = Duration::from_millis(50);

/// Worker mode: answers requests on stdin until it closes, then writes the nanoseconds spent on
/// requests to a file of its own in `busy_dir`.
fn worker(busy_dir: &Path) {
    let task = ring6();
    let mut busy = Duration::ZERO;
    let stdout = std::io::stdout();
    for line in std::io::stdin().lock().lines() {
        let line = line.expect("reading a request");
        let start = Instant::now();
        let request: serde_json::Value = serde_json::from_str(&line).expect("a JSON request");
        let thetas: Vec<Vec<f64>> =
            serde_json::from_value(request["thetas"].clone()).expect("thetas");
        let outcomes: Vec<_> = thetas
            .iter()
            .map(|t| {
                std::thread::sleep(PER_THETA);
                task.evaluate(t)
            })
            .collect();
        let reply = serde_json::json!({"batch": request["batch"], "outcomes": outcomes});
        let mut out = stdout.lock();
        writeln!(out, "{reply}")
            .and_then(|_| out.flush())
            .expect("answering");
        busy += start.elapsed();
    }
    let file = busy_dir.join(format!("worker-{}", std::process::id()));
    std::fs::write(file, busy.as_nanos().to_string()).expect("writing the busy time");
}

/// Seconds all workers in `busy_dir` spent on requests.
fn busy_seconds(busy_dir: &Path) -> f64 {
    std::fs::read_dir(busy_dir)
        .expect("the busy directory")
        .map(|e| {
            let text = std::fs::read_to_string(e.expect("an entry").path()).expect("a busy file");
            text.trim().parse::<f64>().expect("nanoseconds") * 1e-9
        })
        .sum()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("worker") {
        worker(Path::new(&args[1]));
        return;
    }
    let numbers: Vec<usize> = args
        .iter()
        .map(|a| {
            a.parse()
                .expect("give WORKERS and concurrency values as whole numbers")
        })
        .collect();
    let workers = numbers.first().copied().unwrap_or(32);
    let settings = if numbers.len() > 1 {
        numbers[1..].to_vec()
    } else {
        vec![1, PipelineParams::default().concurrent_candidates]
    };
    let exe = std::env::current_exe().expect("this example's path");
    let task = ring6();
    let mut models = Vec::new();
    println!("{workers} worker processes, 50 ms per θ");
    println!("concurrency  threads  evaluations  wall_s  busy_fraction");
    for c in settings {
        let tmp = tempfile::tempdir().expect("a temporary directory");
        let busy_dir = tmp.path().join("busy");
        std::fs::create_dir(&busy_dir).expect("the busy directory");
        let config = RunConfig {
            task: task.name().to_string(),
            space: task.space().clone(),
            evaluator: EvaluatorSpec::Command {
                command: vec![
                    exe.to_string_lossy().into_owned(),
                    "worker".into(),
                    busy_dir.to_string_lossy().into_owned(),
                ],
                workers,
                timeout_s: 600.0,
                retries: 0,
                dir: None,
                max_reply_bytes: DEFAULT_MAX_REPLY_BYTES,
                on_error: OnError::Abort,
                chunk: None,
            },
            pipeline: PipelineParams {
                search: SearchPlan::Grid,
                k_set: vec![3, 5, 7, 9],
                concurrent_candidates: c,
                ..PipelineParams::quick()
            },
            slice_dims: (0, 1),
        };
        let run = open_run(&tmp.path().join("run"), config, 7, false).expect("opening the run");
        let evaluator =
            build_evaluator(&run.config.evaluator, &run.log, false).expect("starting the workers");
        let threads = run_threads(None, &evaluator, c);
        let options = ExecuteOptions {
            threads,
            quiet: true,
            ..Default::default()
        };
        let start = Instant::now();
        let executed = execute_with(run, &evaluator, options).expect("the run");
        let wall = start.elapsed().as_secs_f64();
        // Closing the workers' stdin makes each write its busy time.
        drop(evaluator);
        let busy = busy_seconds(&busy_dir);
        println!(
            "{c:>11}  {:>7}  {:>11}  {wall:>6.1}  {:>13.3}",
            threads.map_or("cores".to_string(), |t| t.to_string()),
            executed.result.evaluations,
            busy / (workers as f64 * wall)
        );
        models.push(format!(
            "{:?}",
            executed.result.model_candidate().map(|m| &m.family)
        ));
    }
    assert!(
        models.windows(2).all(|w| w[0] == w[1]),
        "the runs gave different models"
    );
    println!("same model for every concurrency");
}
