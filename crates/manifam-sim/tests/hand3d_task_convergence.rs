//! Convergence of the `rotate3d` task itself (validation check 7): halving the time step,
//! doubling the joints per finger and doubling the solver's sweeps (with a tenfold tighter
//! stopping tolerance) each flip at most 10 % of the successes, and the successes' final angles
//! move by a median of less than 0.5°. Every rollout runs as production does, ending at rest.
//!
//! The θ set is the successes of a uniform sample of Ω (2000 θ, seed 1, `examples/omega3d.rs`)
//! and two copies of each nudged by ±0.5 mm per tendon, so that it holds successes to flip and
//! θ near the region's edge; a uniform sample succeeds about 0.5 % of the time and would hold
//! almost none.

use manifam_sim::hand3d::scene::{Hand3d, SceneParams};
use manifam_sim::tasks3d::Rotate3d;
use rayon::prelude::*;
use std::sync::Arc;

fn task(p: SceneParams) -> Rotate3d {
    Rotate3d::new("rotate3d", Arc::new(Hand3d::new(p).unwrap()), (18.0, 36.0)).unwrap()
}

/// Successes of uniform θ in Ω (mm), the centres of the set.
const CENTRES: [[f64; 9]; 11] = [
    [15.1, 7.5, 10.2, 5.5, 19.1, 11.2, 20.0, 5.6, 8.3],
    [7.4, 0.1, 3.2, 6.9, 18.0, 17.6, 14.8, 9.8, 1.3],
    [8.6, 0.8, 3.2, 19.9, 9.4, 17.4, 13.0, 8.7, 7.1],
    [16.6, 6.8, 10.1, 2.6, 15.9, 4.1, 18.9, 1.1, 9.3],
    [19.7, 16.3, 8.6, 1.7, 17.9, 5.0, 16.0, 1.5, 1.0],
    [3.6, 2.1, 2.9, 18.4, 12.6, 0.6, 14.4, 6.5, 1.7],
    [13.1, 4.7, 13.2, 0.0, 13.6, 13.1, 16.7, 2.8, 1.4],
    [15.6, 0.4, 12.6, 5.5, 18.0, 13.7, 14.6, 8.2, 0.4],
    [12.7, 3.1, 0.4, 2.6, 4.4, 19.4, 14.7, 0.2, 9.1],
    [16.3, 2.4, 2.3, 9.2, 19.2, 4.1, 14.0, 2.8, 2.6],
    [16.4, 5.8, 6.5, 4.3, 13.3, 1.9, 19.8, 10.4, 6.0],
];

/// Each centre and two nudged copies (±0.5 mm per tendon, signs from a fixed pattern), in m,
/// clamped to Ω.
fn thetas() -> Vec<Vec<f64>> {
    let hi = manifam_sim::tasks3d::MAX_SHORTENING;
    let mut out = Vec::new();
    for (i, c) in CENTRES.iter().enumerate() {
        for copy in 0..3 {
            out.push(
                c.iter()
                    .enumerate()
                    .map(|(j, x)| {
                        let sign = if (i + 2 * j + copy) % 3 == 0 {
                            -1.0
                        } else {
                            1.0
                        };
                        let nudge = if copy == 0 { 0.0 } else { 0.5 * sign };
                        ((x + nudge) * 1e-3).clamp(0.0, hi)
                    })
                    .collect(),
            );
        }
    }
    out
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
    let ts = thetas();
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
            // The sweep count is a cap under a stopping tolerance: doubling the sweeps means
            // doubling the cap and tightening the tolerance tenfold.
            "2 sweeps",
            SceneParams {
                sweeps: 2 * base.sweeps,
                solver_tolerance: base.solver_tolerance / 10.0,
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
