//! How busy a pool of slow workers stays over a whole run, one candidate at a time against
//! several (`concurrent_candidates`).
//!
//! The evaluator stands for a cluster: a pool of WORKERS worker threads (default 32), each θ
//! taking 50 ms (a sleep, then ring6's outcome). Busy fraction = worker-time spent on θ /
//! (WORKERS × wall time of the run). The task is ring6 with the quick parameters and a grid of four k, so that its one round
//! has four candidates. Both runs must give the same model.
//!
//! ```text
//! cargo run --release -p manifam --example busy_workers [-- WORKERS [CONCURRENCY…]]
//! ```

use manifam::pipeline::{self, NoHooks, PipelineParams, SearchPlan};
use manifam::testfns::ring6;
use manifam::{Evaluator, EvaluatorError, Outcome, Task};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

const PER_THETA: Duration = Duration::from_millis(50);

struct SlowPool {
    pool: rayon::ThreadPool,
    busy_nanos: AtomicU64,
}

impl Evaluator for SlowPool {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        let start = Instant::now();
        std::thread::sleep(PER_THETA);
        let out = ring6().evaluate(theta);
        self.busy_nanos
            .fetch_add(start.elapsed().as_nanos() as u64, Ordering::Relaxed);
        out
    }

    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        Ok(self
            .pool
            .install(|| thetas.par_iter().map(|t| self.evaluate(t)).collect()))
    }
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("give concurrency values as whole numbers"))
        .collect();
    let workers = args.first().copied().unwrap_or(32);
    let settings = if args.len() > 1 {
        args[1..].to_vec()
    } else {
        vec![1, PipelineParams::default().concurrent_candidates]
    };
    let task = ring6();
    let mut models = Vec::new();
    println!("{workers} workers, 50 ms per θ");
    println!("concurrency  evaluations  wall_s  busy_fraction");
    for c in settings {
        let params = PipelineParams {
            search: SearchPlan::Grid,
            k_set: vec![3, 5, 7, 9],
            concurrent_candidates: c,
            ..PipelineParams::quick()
        };
        let eval = SlowPool {
            pool: rayon::ThreadPoolBuilder::new()
                .num_threads(workers)
                .build()
                .expect("starting the worker pool"),
            busy_nanos: AtomicU64::new(0),
        };
        let start = Instant::now();
        let result = pipeline::run(task.space(), &eval, &params, 7, task.name(), &mut NoHooks)
            .expect("the run");
        let wall = start.elapsed().as_secs_f64();
        let busy = eval.busy_nanos.load(Ordering::Relaxed) as f64 * 1e-9;
        println!(
            "{c:>11}  {:>11}  {wall:>6.1}  {:>13.3}",
            result.evaluations,
            busy / (workers as f64 * wall)
        );
        models.push(format!("{:?}", result.model_candidate().map(|m| &m.family)));
    }
    assert!(
        models.windows(2).all(|w| w[0] == w[1]),
        "the runs gave different models"
    );
    println!("same model for every concurrency");
}
