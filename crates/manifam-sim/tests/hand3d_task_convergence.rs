//! Convergence of the `rotate3d` task itself (validation check 7): halving the time step,
//! doubling the joints per finger and doubling the solver's sweeps (with a tenfold tighter
//! stopping tolerance) each flip at most 10 % of the successes, and the successes' final angles
//! move by a median of less than 0.5°. Every rollout runs as production does, ending at rest.
//!
//! The θ set is 300 θ (`tasks3d::convergence_thetas(300, 1)`, as the check asks): the
//! successes of a uniform sample of Ω (2000 θ, seed 1, `examples/omega3d.rs`) and copies of
//! them nudged by up to ±1 mm per tendon, so that it holds successes to flip and θ near the
//! region's edge; a uniform sample succeeds about 0.5 % of the time and would hold almost none.

use manifam_sim::hand3d::scene::{Hand3d, SceneParams};
use manifam_sim::tasks3d::{convergence_thetas, Rotate3d};
use rayon::prelude::*;
use std::sync::Arc;

fn task(p: SceneParams) -> Rotate3d {
    Rotate3d::new("rotate3d", Arc::new(Hand3d::new(p).unwrap()), (18.0, 36.0)).unwrap()
}

fn run(t: &Rotate3d, ts: &[Vec<f64>]) -> Vec<(bool, f64)> {
    ts.par_iter()
        .map(|th| {
            let (o, r) = t.record(th, None);
            (o.success, r.angle_deg)
        })
        .collect()
}

#[test]
fn halving_h_doubling_n_and_doubling_sweeps_keep_the_successes() {
    let ts = convergence_thetas(300, 1);
    let base = SceneParams::default();
    let prod = run(&task(base.clone()), &ts);
    let succ: Vec<usize> = (0..ts.len()).filter(|&i| prod[i].0).collect();
    println!("production: {} successes of {}", succ.len(), ts.len());
    assert!(
        succ.len() >= 30,
        "the θ set must hold successes to flip, found {}",
        succ.len()
    );
    let variants = base.refinements();
    for (name, p) in variants {
        let other = run(&task(p), &ts);
        let flips = succ.iter().filter(|&&i| !other[i].0).count()
            + (0..ts.len()).filter(|&i| !prod[i].0 && other[i].0).count();
        let mut d: Vec<f64> = succ
            .iter()
            .map(|&i| (other[i].1 - prod[i].1).abs())
            .collect();
        d.sort_by(f64::total_cmp);
        let median = d[d.len() / 2];
        println!(
            "{name}: {flips} flips of {} successes, median |Δangle| {median:.3}°, max {:.3}°",
            succ.len(),
            d[d.len() - 1]
        );
        assert!(
            flips as f64 <= 0.1 * succ.len() as f64,
            "{name}: {flips} flips of {} successes",
            succ.len()
        );
        assert!(median < 0.5, "{name}: median |Δangle| {median}°");
    }
}
