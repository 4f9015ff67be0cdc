//! Rollouts per second of the 2-D hand and of the 3-D task on one thread, and the 3-D finger's
//! step cost.
//!
//! `cargo bench -p manifam-sim --bench rollout`
//!
//! θ are drawn uniformly from task A's Ω with a fixed seed outside the timed closure; each
//! iteration runs one rollout (1.5 s of simulated time unless ended early, as in a real run).
//! `settled_grasp` runs a rollout that never ends early, for the per-step cost.
use manifam_sim::tasks::{builtin_tasks, default_hand};
use rand::Rng as _;

fn main() {
    divan::main();
}

fn thetas(n: usize) -> Vec<Vec<f64>> {
    let tasks = builtin_tasks();
    let space = tasks[0].space().clone();
    let mut rng = manifam::rng::from_seed(2021);
    (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect()
}

#[divan::bench(sample_count = 20, sample_size = 20)]
fn uniform_theta_task_a(bencher: divan::Bencher) {
    let hand = default_hand();
    let ts = thetas(400);
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % ts.len();
        hand.rollout(divan::black_box(&ts[i]), false).steps
    });
}

#[divan::bench(sample_count = 10, sample_size = 10)]
fn settled_grasp_full_length(bencher: divan::Bencher) {
    let hand = default_hand();
    let [l, r] = hand.rest_tips();
    let theta: Vec<f64> = [l, l, l, l, r, r, r, r].iter().flatten().copied().collect();
    bencher.bench_local(|| hand.rollout(divan::black_box(&theta), false).steps);
}

#[divan::bench(sample_count = 10, sample_size = 5)]
fn recorded_rollout(bencher: divan::Bencher) {
    let hand = default_hand();
    let ts = thetas(8);
    bencher.bench_local(|| hand.rollout(divan::black_box(&ts[0]), true).steps);
}

/// One `rotate3d` task rollout (0.9 s of simulated time, the whole 3-D scene with contacts)
/// for θ drawn uniformly from its Ω, as `manifam eval --random` runs them.
#[divan::bench(sample_count = 10, sample_size = 4)]
fn uniform_theta_rotate3d(bencher: divan::Bencher) {
    use manifam::Evaluator as _;
    let task = manifam_sim::tasks3d::Rotate3d::paper_tasks(manifam_sim::tasks3d::default_hand3d())
        .remove(0);
    let space = manifam::Task::space(&task).clone();
    let mut rng = manifam::rng::from_seed(2021);
    let ts: Vec<Vec<f64>> = (0..40)
        .map(|_| space.from_unit(&(0..9).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % ts.len();
        task.evaluate(divan::black_box(&ts[i])).success
    });
}

/// One step of one 3-D finger with its three tendons taut (the 3-D hand's per-finger cost), at
/// the production joint count and at half and twice it.
#[divan::bench(args = [8, 16, 32], sample_count = 20, sample_size = 200)]
fn hand3d_finger_step(bencher: divan::Bencher, segments: usize) {
    use manifam_sim::hand3d::{finger::Finger, reference, rig::Rig, tendon::Tendon};
    use nalgebra::{UnitQuaternion, Vector3};
    let f = Finger::new(reference::finger(
        segments,
        Vector3::zeros(),
        UnitQuaternion::identity(),
    ));
    let tendons = (0..3)
        .map(|k| {
            let mut t = Tendon::new(
                reference::tendon(2.0 * std::f64::consts::PI * k as f64 / 3.0),
                &f,
            );
            t.shortening = 0.002 + 0.001 * k as f64;
            t
        })
        .collect();
    let mut rig = Rig::new(f, tendons, Vector3::new(0.0, 0.0, -9.81), 1e-3, 8);
    for _ in 0..300 {
        rig.step();
    }
    bencher.bench_local(|| {
        rig.step();
        divan::black_box(rig.finger.tip())
    });
}
