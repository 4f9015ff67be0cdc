//! Runs one θ (16 numbers on the command line, metres) and prints the outcome per task.
//!
//! `cargo run --release -p manifam-sim --example one_rollout -- x1 y1 … x16 y16`
use manifam_sim::tasks::{default_hand, Rotate2d};

fn main() {
    let theta: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("a number"))
        .collect();
    let hand = default_hand();
    let r = hand.rollout(&theta, true);
    println!(
        "label {} angle {:?} steps {} final {:?}",
        r.label, r.final_angle_deg, r.steps, r.final_state
    );
    for t in Rotate2d::paper_tasks(hand.clone()) {
        println!("{:?}: {:?}", t.range_deg(), r.outcome(t.range_deg()));
    }
}
