//! Convergence of the `rotate3d` task itself (validation check 7): halving the time step,
//! doubling the joints per finger and doubling the solver's sweeps each flip at most 10 % of
//! the successes, and the successes' final angles move by a median of less than 0.5°.
//!
//! The θ set is a family around the twist the task rewards (finger 0's inward tendon pulled
//! far more than finger 1's, the others spread over Ω), so that it holds successes to flip; a
//! uniform sample of Ω succeeds about 1 % of the time and would hold almost none.

use manifam_sim::hand3d::scene::{Hand3d, SceneParams};
use manifam_sim::tasks3d::Rotate3d;
use rayon::prelude::*;
use std::sync::Arc;

fn task(p: SceneParams) -> Rotate3d {
    Rotate3d::new("rotate3d", Arc::new(Hand3d::new(p).unwrap()), (18.0, 36.0)).unwrap()
}

/// θ of the twisting family: a deterministic low-discrepancy walk over its box.
fn thetas(n: usize) -> Vec<Vec<f64>> {
    // [lo, hi] per tendon (m).
    let bounds = FAMILY;
    (0..n)
        .map(|i| {
            (0..9)
                .map(|j| {
                    let u = ((i * 9 + j * 5 + 1) as f64 * 0.618_033_988_75).fract();
                    bounds[j].0 + u * (bounds[j].1 - bounds[j].0)
                })
                .collect()
        })
        .collect()
}

const FAMILY: [(f64, f64); 9] = [
    (0.008, 0.013),
    (0.0, 0.006),
    (0.0, 0.006),
    (0.0, 0.004),
    (0.0, 0.012),
    (0.0, 0.012),
    (0.0, 0.012),
    (0.0, 0.012),
    (0.0, 0.012),
];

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
    let ts = thetas(N_THETA);
    let base = SceneParams::default();
    let prod = run(&task(base.clone()), &ts);
    let succ: Vec<usize> = (0..ts.len()).filter(|&i| prod[i].0).collect();
    println!("production: {} successes of {}", succ.len(), ts.len());
    assert!(
        succ.len() >= 8,
        "the θ set must hold successes to flip, found {}",
        succ.len()
    );
    let variants = [
        (
            "h/2",
            SceneParams {
                dt: base.dt / 2.0,
                ..base.clone()
            },
        ),
        (
            "2N",
            SceneParams {
                segments: 2 * base.segments,
                ..base.clone()
            },
        ),
        (
            "2 sweeps",
            SceneParams {
                sweeps: 2 * base.sweeps,
                ..base.clone()
            },
        ),
    ];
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

const N_THETA: usize = 40;
