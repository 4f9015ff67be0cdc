//! Fingers of the 3-D world collide with each other and with the palm: two fingers bent towards
//! each other by their tendons stop at contact, and a finger curled towards the palm stops on
//! it, where without the contact rows (the same fingers on their own) they would pass through.

use manifam_sim::hand3d::finger::Finger;
use manifam_sim::hand3d::reference;
use manifam_sim::hand3d::rig::Rig;
use manifam_sim::hand3d::tendon::Tendon;
use manifam_sim::hand3d::world::{
    closest_segment_segment, ContactParams, Cuboid, FingerUnit, Plane, World,
};
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;

const N: usize = manifam_sim::hand3d::PRODUCTION_SEGMENTS;
const R: f64 = reference::RADIUS;

fn contact() -> ContactParams {
    ContactParams {
        finger_stiffness: 2000.0,
        finger_damping: 2.0,
        finger_friction: 0.8,
        platform_stiffness: 2.0e4,
        platform_damping: 5.0,
        platform_friction: 0.4,
        self_friction: 1.0,
        margin: 0.001,
    }
}

fn far_cuboid() -> Cuboid {
    Cuboid {
        pos: Vector3::new(10.0, 10.0, 10.0),
        rot: UnitQuaternion::identity(),
        vel: Vector3::zeros(),
        omega: Vector3::zeros(),
        mass: 0.03,
        half: Vector3::new(0.06, 0.01, 0.01),
    }
}

/// A reference finger at `base` along `rot`'s z with its tendon at section angle `beta`
/// shortened by `delta` (the other two paid out, so they stay slack).
fn unit(base: Vector3<f64>, rot: UnitQuaternion<f64>, beta: f64, delta: f64) -> FingerUnit {
    let f = Finger::new(reference::finger(N, base, rot));
    let tendons = (0..3)
        .map(|k| {
            let mut t = Tendon::new(reference::tendon(beta + 2.0 * PI * k as f64 / 3.0), &f);
            t.shortening = if k == 0 { delta } else { -0.01 };
            t
        })
        .collect();
    FingerUnit {
        finger: f,
        tendons,
        radius: R,
    }
}

/// Tendon commands at `step` of a linear ramp over 0.3 s from zero to `targets`, then held (the
/// task's controller); a step change would snap the light finger into its neighbour.
fn ramp(targets: &[f64], step: usize, out: &mut [Tendon]) {
    let s = (step as f64 / 300.0).min(1.0);
    for (t, a) in out.iter_mut().zip(targets) {
        t.shortening = s * a;
    }
}

fn targets(u: &FingerUnit) -> Vec<f64> {
    u.tendons.iter().map(|t| t.shortening).collect()
}

/// The same finger relaxed on its own (no contacts): where it would go.
fn alone(u: &FingerUnit, steps: usize) -> Finger {
    let goal = targets(u);
    let mut rig = Rig::new(
        u.finger.clone(),
        u.tendons.clone(),
        Vector3::zeros(),
        1e-3,
        12,
    );
    for k in 0..steps {
        ramp(&goal, k, &mut rig.tendons);
        rig.step();
    }
    rig.finger
}

fn min_capsule_distance(a: &Finger, b: &Finger) -> f64 {
    let mut m = f64::INFINITY;
    for i in 0..=a.segments() {
        let (a0, a1) = a.capsule(i);
        for j in 0..=b.segments() {
            let (b0, b1) = b.capsule(j);
            let (s, t) = closest_segment_segment(a0, a1, b0, b1);
            m = m.min(((a0 + (a1 - a0) * s) - (b0 + (b1 - b0) * t)).norm());
        }
    }
    m
}

#[test]
fn fingers_bent_towards_each_other_stop_at_contact() {
    // Bases 25 mm apart (5 mm between surfaces), each pulled 12 mm towards the other.
    let up = UnitQuaternion::identity();
    let a = unit(Vector3::new(-0.0125, 0.0, 0.0), up, 0.0, 0.012);
    let b = unit(Vector3::new(0.0125, 0.0, 0.0), up, PI, 0.012);
    let free = min_capsule_distance(&alone(&a, 1500), &alone(&b, 1500));
    let goals = [targets(&a), targets(&b)];
    assert!(
        free < 2.0 * R - 0.01,
        "without contact they would overlap: {free}"
    );
    let mut w = World::new(
        vec![a, b],
        far_cuboid(),
        None,
        Vector3::zeros(),
        contact(),
        1e-3,
        12,
    );
    let mut worst = f64::INFINITY;
    for k in 0..1500 {
        for (u, g) in w.fingers.iter_mut().zip(&goals) {
            ramp(g, k, &mut u.tendons);
        }
        w.step();
        worst = worst.min(min_capsule_distance(
            &w.fingers[0].finger,
            &w.fingers[1].finger,
        ));
    }
    let end = min_capsule_distance(&w.fingers[0].finger, &w.fingers[1].finger);
    println!(
        "free: {:.2} mm between axes; with contact: {:.2} mm at the end, {:.2} mm at worst (2R = {:.0} mm)",
        free * 1e3,
        end * 1e3,
        worst * 1e3,
        2e3 * R
    );
    // Soft foam contact: the overlap is the contact force over its stiffness (≈ 1 N / 2000 N/m).
    assert!(
        worst > 2.0 * R - 0.001,
        "fingers interpenetrate by {} m",
        2.0 * R - worst
    );
    // And the two fingers touch: the pull is not lost.
    assert!(end < 2.0 * R + 0.0005);
    // Symmetric scene, symmetric result: the tips are mirror images about x = 0.
    let (ta, tb) = (w.fingers[0].finger.tip(), w.fingers[1].finger.tip());
    assert!((ta.x + tb.x).abs() < 1e-6 && (ta.z - tb.z).abs() < 1e-6);
}

#[test]
fn a_finger_curled_towards_the_palm_stops_on_it() {
    // The palm plane z = 0; the finger leaves it tilted 60° towards −x and is pulled further
    // that way by 25 mm of tendon, which alone would curl it through the plane.
    let rot = UnitQuaternion::from_scaled_axis(Vector3::y() * (-PI / 3.0));
    let u = unit(Vector3::zeros(), rot, PI, 0.025);
    let goal = targets(&u);
    let free = alone(&u, 1500);
    let lowest = |f: &Finger| {
        (1..=f.segments())
            .map(|i| {
                let (a, b) = f.capsule(i);
                a.z.min(b.z)
            })
            .fold(f64::INFINITY, f64::min)
    };
    assert!(
        lowest(&free) < -0.01,
        "alone it would pass through the palm: {}",
        lowest(&free)
    );
    let mut w = World::new(
        vec![u],
        far_cuboid(),
        None,
        Vector3::zeros(),
        contact(),
        1e-3,
        12,
    );
    w.set_palm(vec![Plane {
        point: Vector3::zeros(),
        normal: Vector3::z(),
    }]);
    // Links clear of the palm at rest; the ones nearer the root are glued into it.
    let clear: Vec<usize> = (1..=N)
        .filter(|&i| {
            let (a, b) = w.fingers[0].finger.capsule(i);
            a.z.min(b.z) - R > 0.001
        })
        .collect();
    assert!(clear.len() > N / 2);
    let mut worst = f64::INFINITY;
    for k in 0..1500 {
        ramp(&goal, k, &mut w.fingers[0].tendons);
        w.step();
        let f = &w.fingers[0].finger;
        for &i in &clear {
            let (a, b) = f.capsule(i);
            worst = worst.min(a.z.min(b.z) - R);
        }
    }
    println!(
        "alone: lowest axis point {:.1} mm; on the palm: worst surface gap {:.2} mm",
        lowest(&free) * 1e3,
        worst * 1e3
    );
    assert!(
        worst > -0.001,
        "the finger sinks {} m into the palm",
        -worst
    );
}
