//! Bitwise determinism of the 3-D contact world: a tendon-driven finger sweeping a cuboid on its
//! platform gives identical bits across reruns and across thread counts when rollouts run in
//! parallel.

use manifam_sim::hand3d::finger::Finger;
use manifam_sim::hand3d::reference;
use manifam_sim::hand3d::tendon::Tendon;
use manifam_sim::hand3d::world::{ContactParams, Cuboid, FingerUnit, World};
use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::f64::consts::PI;

/// One rollout: a finger planted beside a 120 × 20 × 20 mm, 30 g cuboid, its three tendons
/// shortened linearly to `theta` (m) over 0.3 s, then held for 0.1 s. Returns the bits of the
/// cuboid's final position, orientation and velocities and of the finger's tip.
fn rollout(theta: [f64; 3]) -> Vec<u64> {
    let n = manifam_sim::hand3d::PRODUCTION_SEGMENTS;
    let f = Finger::new(reference::finger(
        n,
        Vector3::new(0.02, -0.0215, 0.0),
        UnitQuaternion::identity(),
    ));
    // Tendon 0 faces the cuboid (+y), the others at ±120°.
    let tendons = (0..3)
        .map(|k| Tendon::new(reference::tendon(PI / 2.0 + 2.0 * PI * k as f64 / 3.0), &f))
        .collect();
    let half = Vector3::new(0.06, 0.01, 0.01);
    let cuboid = Cuboid {
        pos: Vector3::new(0.0, 0.0, half.z),
        rot: UnitQuaternion::identity(),
        vel: Vector3::zeros(),
        omega: Vector3::zeros(),
        mass: 0.03,
        half,
    };
    let contact = ContactParams {
        finger_stiffness: 2000.0,
        finger_damping: 2.0,
        finger_friction: 0.8,
        platform_stiffness: 2.0e4,
        platform_damping: 5.0,
        platform_friction: 0.4,
        self_friction: 1.0,
        margin: 0.001,
    };
    let unit = FingerUnit {
        finger: f,
        tendons,
        radius: reference::RADIUS,
    };
    let mut w = World::new(
        vec![unit],
        cuboid,
        Some(0.0),
        Vector3::new(0.0, 0.0, -9.81),
        contact,
        1e-3,
        12,
    );
    let mut touched = false;
    for step in 0..400 {
        let s = (step as f64 / 300.0).min(1.0);
        for (t, a) in w.fingers[0].tendons.iter_mut().zip(theta) {
            t.shortening = s * a;
        }
        w.step();
        touched |= w.finger_contacts() > 0;
    }
    assert!(
        touched,
        "the finger never reached the cuboid for θ = {theta:?}"
    );
    let c = w.cuboid;
    let q = c.rot.into_inner().coords;
    let tip = w.fingers[0].finger.tip();
    [
        c.pos.x, c.pos.y, c.pos.z, q.x, q.y, q.z, q.w, c.vel.x, c.vel.y, c.vel.z, c.omega.x,
        c.omega.y, c.omega.z, tip.x, tip.y, tip.z,
    ]
    .iter()
    .map(|v| v.to_bits())
    .collect()
}

fn thetas() -> Vec<[f64; 3]> {
    (0..6)
        .map(|i| {
            let x = i as f64;
            [0.012 + 0.0015 * x, 0.0005 * (x % 3.0), 0.001 * (x % 2.0)]
        })
        .collect()
}

#[test]
fn rollouts_are_bitwise_identical_across_runs_and_thread_counts() {
    let ts = thetas();
    let pool = |k| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .unwrap()
    };
    let one: Vec<Vec<u64>> = pool(1).install(|| ts.par_iter().map(|t| rollout(*t)).collect());
    let two: Vec<Vec<u64>> = pool(2).install(|| ts.par_iter().map(|t| rollout(*t)).collect());
    let again: Vec<Vec<u64>> = ts.iter().map(|t| rollout(*t)).collect();
    assert_eq!(one, two);
    assert_eq!(one, again);
    // The rollouts differ from each other and the cuboid moved: the comparison is not vacuous.
    assert_ne!(one[0], one[5]);
    let moved = one
        .iter()
        .filter(|b| {
            let x = f64::from_bits(b[0]);
            let y = f64::from_bits(b[1]);
            x.hypot(y) > 1e-4
        })
        .count();
    assert!(moved > 0, "no rollout moved the cuboid");
}
