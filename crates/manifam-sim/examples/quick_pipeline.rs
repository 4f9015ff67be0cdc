//! The quick pipeline (`PipelineParams::quick()`, as `manifam run --quick`) on a rotation task of
//! a scene variant, printing each candidate's success rate at its final variance scale r: how
//! well a changed hand's success set can be modelled, before committing to a full run.
//!
//! `cargo run --release -p manifam-sim --example quick_pipeline -- [TASKS] [SEED]`
//!
//! TASKS is any of `a`, `b`, `c` (default `abc`). Environment: `HAND` and `ROD=fit` as in
//! `sample_tasks`.
use manifam::pipeline::{run, NoHooks, PipelineParams};
use manifam::Task;
use manifam_sim::hand2d::Hand2d;
use std::sync::Arc;

mod common;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("abc");
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let params = common::hand_params_from_env();
    println!("rod {:.4} m", params.rod_length);
    let hand = Arc::new(Hand2d::new(params).expect("hand settles"));
    let plan = PipelineParams::quick();
    for letter in which.chars() {
        let task = common::paper_task(hand.clone(), &letter.to_string());
        let result = run(task.space(), &task, &plan, seed, task.name(), &mut NoHooks)
            .expect("the pipeline runs");
        let rates: Vec<String> = result
            .candidates
            .iter()
            .map(|c| {
                format!(
                    "m = {}, k = {}: {:.2} at r = {:.2}",
                    c.m, c.k, c.success_rate, c.r
                )
            })
            .collect();
        println!(
            "{} (seed {seed}, {} initial successes): {}",
            task.name(),
            result.initial_successes,
            rates.join("; ")
        );
    }
}
