//! Bitwise determinism of the `rotate3d` task: the same θ gives the same outcome and the same
//! bits of the cuboid's final state across reruns and across thread counts.

use manifam::{Evaluator, Task};
use manifam_sim::tasks3d::{default_hand3d, Rotate3d};
use rayon::prelude::*;

/// θ spread over Ω: a deterministic low-discrepancy walk (no RNG needed for fixed inputs).
fn thetas(task: &dyn Task, n: usize) -> Vec<Vec<f64>> {
    let s = task.space();
    (0..n)
        .map(|i| {
            (0..s.dim())
                .map(|j| {
                    let u = ((i * 7 + j * 3) as f64 * 0.618_033_988_75).fract();
                    s.lower()[j] + u * (s.upper()[j] - s.lower()[j])
                })
                .collect()
        })
        .collect()
}

fn bits(task: &Rotate3d, theta: &[f64]) -> (String, Vec<u64>) {
    let (o, r) = task.record(theta, None);
    let c = r.cuboid;
    let q = c.rot.into_inner().coords;
    let v = [
        r.angle_deg,
        c.pos.x,
        c.pos.y,
        c.pos.z,
        q.x,
        q.y,
        q.z,
        q.w,
        c.vel.x,
        c.omega.z,
    ];
    (
        o.display_label().to_string(),
        v.iter().map(|x| x.to_bits()).collect(),
    )
}

#[test]
fn rotate3d_rollouts_are_bitwise_identical_across_runs_and_thread_counts() {
    let task = Rotate3d::paper_tasks(default_hand3d()).remove(0);
    let ts = thetas(&task, 6);
    let pool = |k| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .unwrap()
    };
    let one: Vec<_> = pool(1).install(|| ts.par_iter().map(|t| bits(&task, t)).collect());
    let two: Vec<_> = pool(2).install(|| ts.par_iter().map(|t| bits(&task, t)).collect());
    let again: Vec<_> = ts.iter().map(|t| bits(&task, t)).collect();
    assert_eq!(one, two);
    assert_eq!(one, again);
    // The evaluator agrees with the recorded rollout.
    for (t, (label, _)) in ts.iter().zip(&one) {
        assert_eq!(task.evaluate(t).display_label(), label);
    }
    // Not vacuous: the rollouts differ and at least one turned the cuboid by a degree.
    assert_ne!(one[0].1, one[1].1);
    assert!(
        one.iter().any(|(_, b)| f64::from_bits(b[0]) > 1.0),
        "no θ moved the cuboid"
    );
}
