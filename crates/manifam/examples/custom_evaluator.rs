//! "My robot as an `Evaluator`": the one trait a simulator or a real robot implements, then the
//! whole method run on it and the resulting family saved and sampled.
//!
//! `cargo run -p manifam --release --example custom_evaluator`
//!
//! The robot here is a stand-in, a planar two-link arm whose controller θ = (shoulder, elbow)
//! angles in radians succeeds when the fingertip lands in a target box; elbow-up and elbow-down
//! reach it, so the family found has two strategies far apart in Ω.

use manifam::family::Family;
use manifam::pipeline::{run, Event, PipelineParams, RunHooks};
use manifam::{Evaluator, Outcome, ParamSpace};

/// A planar two-link arm (links 1.0 and 0.8 long) that must put its fingertip in a box.
struct TwoLinkArm {
    target_x: (f64, f64),
    target_y: (f64, f64),
}

impl Evaluator for TwoLinkArm {
    /// One trial of the robot at θ. A real robot or simulator goes here: it must be
    /// deterministic for a given θ (or the run is not reproducible from its seed), and
    /// failures it can tell apart get a label, which colours the report's plots.
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        let (shoulder, elbow) = (theta[0], theta[1]);
        let x = shoulder.cos() + 0.8 * (shoulder + elbow).cos();
        let y = shoulder.sin() + 0.8 * (shoulder + elbow).sin();
        let inside = |v: f64, (lo, hi): (f64, f64)| v >= lo && v <= hi;
        if inside(x, self.target_x) && inside(y, self.target_y) {
            Outcome::success()
        } else if y < 0.0 {
            Outcome::failure("hit_table")
        } else {
            Outcome::failure("missed")
        }
    }
    // `evaluate_batch` has a default that runs `evaluate` in parallel on rayon's pool. A robot
    // that must run trials one at a time, or a cluster that takes whole batches, overrides it.
}

/// Prints the pipeline's messages (a progress bar or a checkpoint store attaches the same way).
struct PrintMessages;
impl RunHooks for PrintMessages {
    fn event(&mut self, event: &Event) {
        if let Event::Message(text) = event {
            println!("  {text}");
        }
    }
}

fn main() -> Result<(), manifam::Error> {
    let arm = TwoLinkArm {
        target_x: (0.9, 1.2),
        target_y: (0.6, 0.9),
    };
    let omega = ParamSpace::new(
        vec![-std::f64::consts::PI, -std::f64::consts::PI],
        vec![std::f64::consts::PI, std::f64::consts::PI],
        Some(vec!["shoulder".into(), "elbow".into()]),
    )?;
    let params = PipelineParams::quick();
    let result = run(&omega, &arm, &params, 0, "two-link-arm", &mut PrintMessages)?;
    println!(
        "{} evaluations, {} successes, {} candidates",
        result.evaluations,
        result.successes,
        result.candidates.len()
    );
    let best = result.require_best(&params)?;
    println!(
        "best model: m = {}, k = {}, r = {:.3}, success rate {:.3}",
        best.m, best.k, best.r, best.success_rate
    );

    // The family file is what a planner loads; it needs nothing of this program.
    let path = std::env::temp_dir().join("two-link-arm.model.json");
    best.family.save(&path)?;
    let family = Family::load(&path)?;
    let actions = family.sample(5, None, &mut manifam::rng::from_seed(1))?;
    for row in actions.row_iter() {
        let theta: Vec<f64> = row.iter().copied().collect();
        println!(
            "θ = ({:+.3}, {:+.3}) strategy {} -> {}",
            theta[0],
            theta[1],
            family.strategy_of(&theta),
            arm.evaluate(&theta).display_label()
        );
    }
    println!("family written to {}", path.display());
    Ok(())
}
