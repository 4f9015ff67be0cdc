//! Per stage and iteration, the θ a default run of a test task evaluated and the successes each
//! true mode received (the last count: outside every mode); then every candidate.
//!
//! ```text
//! cargo run -p manifam --release --example coverage_trace -- TASK SEED [target]
//! ```

use manifam::evaluator::Outcome;
use manifam::pipeline::{run, PipelineParams, RunHooks, Stage, StreamKey};
use manifam::testfns::{builtin_known, KnownAnswer};
use std::collections::BTreeMap;

/// (stage, m, k, iteration).
type Key = (u64, u64, u64, u64);

struct Trace<'a> {
    task: &'a dyn KnownAnswer,
    /// (stage, m, k, iteration) → successes per mode (+ outside).
    counts: BTreeMap<Key, (usize, Vec<usize>)>,
}

impl RunHooks for Trace<'_> {
    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        let n = self.task.n_modes();
        let e = self
            .counts
            .entry((key.stage, key.m, key.k, key.iteration))
            .or_insert((0, vec![0; n + 1]));
        e.0 += thetas.len();
        for (t, o) in thetas.iter().zip(outcomes) {
            if o.success {
                e.1[self.task.true_mode(t).unwrap_or(n)] += 1;
            }
        }
        Ok(())
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let tasks = builtin_known();
    let task = tasks
        .iter()
        .find(|t| t.name() == args[0])
        .expect("a known task");
    let seed: u64 = args[1].parse().unwrap();
    let c = if task.success_ceiling() < 1.0 {
        0.85
    } else {
        0.97
    };
    let params = PipelineParams {
        c_succ_rate: c,
        ..PipelineParams::default()
    };
    let mut trace = Trace {
        task: task.as_ref(),
        counts: BTreeMap::new(),
    };
    let res = run(
        task.space(),
        task.as_ref(),
        &params,
        seed,
        task.name(),
        &mut trace,
    )
    .unwrap();
    for ((s, m, k, it), (n, c)) in &trace.counts {
        let stage = Stage::from_number(*s).unwrap().as_str();
        println!("{stage} m={m} k={k} it={it}: {n} θ, successes per mode {c:?}");
    }
    for c in &res.candidates {
        println!(
            "cand m={} k={} r={:.3} rate={:.3} ll={:?} kept_gaussians={} disc={:?}",
            c.m,
            c.k,
            c.r,
            c.success_rate,
            c.log_likelihood,
            c.family.gmm.k(),
            c.discarded
        );
    }
    println!("best {:?}", res.best);
}
