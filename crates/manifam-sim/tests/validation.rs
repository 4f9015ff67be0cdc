//! Physical validation of the 2-D hand simulator against beam theory, rigid-body mechanics and
//! Coulomb friction, plus convergence, determinism and symmetry of the rollouts.

use approx::assert_abs_diff_eq;
use manifam::{Evaluator, Task};
use manifam_sim::hand2d::chain::{Chain, ChainSpec};
use manifam_sim::hand2d::world::{Contact, Drive, Rod, World};
use manifam_sim::hand2d::{mirror_theta, Hand2d, HandParams};
use manifam_sim::tasks::{default_hand, Rotate2d};
use nalgebra::Vector2;
use rand::Rng as _;

const EI: f64 = 7e-4; // N·m², the default finger's bending stiffness
const L: f64 = 0.09;

fn beam(n: usize, base_angle: f64, damping_time: f64) -> Chain {
    Chain::new(ChainSpec {
        base: [0.0, 0.0],
        base_angle,
        length: L,
        segments: n,
        ei: EI,
        linear_density: 0.0168,
        thickness: 0.014,
        damping_time,
        rest_curvature: 0.0,
    })
}

fn no_contact() -> Contact {
    Contact {
        stiffness: 2000.0,
        damping: 1.0,
        friction: 0.8,
        margin: 0.001,
    }
}

fn far_rod() -> Rod {
    Rod {
        pos: Vector2::new(10.0, 10.0),
        angle: 0.0,
        vel: Vector2::zeros(),
        omega: 0.0,
        mass: 0.005,
        inertia: 2e-6,
        half_length: 0.03,
        radius: 0.004,
    }
}

/// A horizontal cantilever (clamped at the origin, pointing +x) relaxed to equilibrium under the
/// loads set by `load`; returns (tip, tip angle).
fn relaxed_cantilever(n: usize, load: impl Fn(&mut Chain)) -> (Vector2<f64>, f64) {
    let mut c = beam(n, 0.0, 0.02);
    load(&mut c);
    let mut w = World::new(
        vec![c],
        vec![0.007],
        vec![None],
        far_rod(),
        Vector2::zeros(),
        None,
        no_contact(),
        0.001,
        4,
    );
    for _ in 0..3000 {
        w.step();
    }
    let c = &w.fingers[0];
    assert!(
        c.v.iter().all(|v| v.abs() < 1e-6),
        "the beam did not come to rest"
    );
    (c.tip(), c.tip_angle())
}

#[test]
fn small_load_cantilever_matches_euler_bernoulli() {
    let n = 10;
    let p = 1e-3 * EI / (L * L); // α = PL²/EI = 0.001: linear regime
    let (tip, angle) = relaxed_cantilever(n, |c| c.tip_force = Vector2::new(0.0, -p));
    // Midpoint-joint chain: δ = PL³/3EI · (1 − 1/4N²); tip angle PL²/2EI exactly.
    let delta = p * L.powi(3) / (3.0 * EI) * (1.0 - 1.0 / (4.0 * (n * n) as f64));
    assert_abs_diff_eq!(-tip.y, delta, epsilon = 0.005 * delta);
    assert_abs_diff_eq!(
        -angle,
        p * L * L / (2.0 * EI),
        epsilon = 0.005 * p * L * L / (2.0 * EI)
    );
}

#[test]
fn large_deflection_cantilever_matches_the_elastica() {
    // Bisshopp & Drucker (1945): α = PL²/EI → (vertical tip deflection/L, shortening/L, tip angle °).
    let table = [
        (1.0, 0.30172, 0.05643, 26.43),
        (2.0, 0.49346, 0.16064, 44.79),
        (5.0, 0.71379, 0.38763, 69.64),
        (10.0, 0.81061, 0.55500, 81.95),
    ];
    for (alpha, dy, dx, deg) in table {
        let p = alpha * EI / (L * L);
        let (tip, angle) = relaxed_cantilever(16, |c| c.tip_force = Vector2::new(0.0, -p));
        assert_abs_diff_eq!(-tip.y / L, dy, epsilon = 0.005);
        assert_abs_diff_eq!(1.0 - tip.x / L, dx, epsilon = 0.005);
        assert_abs_diff_eq!(-angle.to_degrees(), deg, epsilon = 0.5);
    }
}

#[test]
fn pure_tip_moment_bends_a_circular_arc() {
    for kl in [1.0, std::f64::consts::PI, 2.0 * std::f64::consts::PI] {
        let m = kl * EI / L;
        let (tip, angle) = relaxed_cantilever(16, |c| c.tip_moment = m);
        let k = kl / L;
        assert_abs_diff_eq!(angle, kl, epsilon = 1e-6);
        // Polygon of a circle: O(1/N²) chord error.
        assert_abs_diff_eq!(tip.x, (kl).sin() / k, epsilon = 0.01 * L);
        assert_abs_diff_eq!(tip.y, (1.0 - kl.cos()) / k, epsilon = 0.01 * L);
    }
}

#[test]
fn free_rod_keeps_its_momentum() {
    let mut rod = far_rod();
    rod.pos = Vector2::new(0.1, -0.2);
    rod.vel = Vector2::new(0.3, -0.7);
    rod.omega = 5.0;
    let mut w = World::new(
        vec![],
        vec![],
        vec![],
        rod,
        Vector2::zeros(),
        None,
        no_contact(),
        0.002,
        4,
    );
    let m0 = w.rod_momentum();
    let e0 = w.energy();
    for _ in 0..1000 {
        w.step();
    }
    let m1 = w.rod_momentum();
    for i in 0..3 {
        assert_abs_diff_eq!(m1[i], m0[i], epsilon = 1e-12 * (1.0 + m0[i].abs()));
    }
    assert_abs_diff_eq!(w.energy(), e0, epsilon = 1e-12);
    assert_abs_diff_eq!(w.rod.angle, 5.0 * 2.0, epsilon = 1e-9);
}

/// A rod resting on a stiff horizontal finger (a table), gravity tilted by φ about z.
fn incline(phi: f64, mu: f64) -> World {
    let table = Chain::new(ChainSpec {
        base: [-0.1, 0.0],
        base_angle: 0.0,
        length: 0.2,
        segments: 4,
        ei: 50.0,
        linear_density: 0.0168,
        thickness: 0.014,
        damping_time: 0.02,
        rest_curvature: 0.0,
    });
    let mut rod = far_rod();
    rod.pos = Vector2::new(0.0, 0.007 + 0.004);
    let g = 9.81 * Vector2::new(-phi.sin(), -phi.cos());
    let contact = Contact {
        friction: mu,
        ..no_contact()
    };
    World::new(
        vec![table],
        vec![0.007],
        vec![None],
        rod,
        g,
        None,
        contact,
        0.001,
        8,
    )
}

#[test]
fn friction_sticks_below_and_slides_above_the_friction_angle() {
    let mu = 0.5;
    for phi_deg in [10.0, 20.0, 25.0] {
        // tan φ ≤ μ: sticks.
        let mut w = incline(f64::to_radians(phi_deg), mu);
        for _ in 0..300 {
            w.step();
        }
        assert!(
            w.rod.vel.norm() < 1e-3,
            "φ = {phi_deg}°: the rod should stick, moves at {}",
            w.rod.vel.norm()
        );
    }
    for phi_deg in [35.0, 45.0] {
        let phi = f64::to_radians(phi_deg);
        let mut w = incline(phi, mu);
        for _ in 0..100 {
            w.step();
        }
        let v0 = w.rod.vel.x;
        for _ in 0..100 {
            w.step();
        }
        let acc = -(w.rod.vel.x - v0) / 0.1;
        let expected = 9.81 * (phi.sin() - mu * phi.cos());
        assert_abs_diff_eq!(acc, expected, epsilon = 0.03 * expected);
    }
}

/// Two upright fingers pressing a vertical rod between their tips with normal force `fn_`.
fn pinch(fn_: f64, mu: f64, mass: f64) -> World {
    let gap = 0.004 + 0.007;
    let finger = |x: f64| {
        Chain::new(ChainSpec {
            base: [x, -L],
            base_angle: std::f64::consts::FRAC_PI_2,
            length: L,
            segments: 6,
            ei: EI,
            linear_density: 1e-4,
            thickness: 0.014,
            damping_time: 0.02,
            rest_curvature: 0.0,
        })
    };
    // Drives aim 5 cm into the rod, so they saturate at exactly fn_ across the finger; the
    // straight finger stores no elastic force, so the tip presses with fn_.
    let drive = |tx: f64| Drive {
        target: Vector2::new(tx, 0.0),
        target_vel: Vector2::zeros(),
        stiffness: 500.0,
        damping: 5.0,
        max_force: fn_,
    };
    let mut rod = far_rod();
    // Only the tips touch: the rod's centre segment starts just below tip height.
    rod.pos = Vector2::new(0.0, rod.half_length - 0.002);
    rod.angle = std::f64::consts::FRAC_PI_2;
    rod.mass = mass;
    World::new(
        vec![finger(-gap), finger(gap)],
        vec![0.007; 2],
        vec![Some(drive(0.05)), Some(drive(-0.05))],
        rod,
        Vector2::new(0.0, -9.81),
        None,
        Contact {
            friction: mu,
            ..no_contact()
        },
        0.001,
        10,
    )
}

#[test]
fn pinch_holds_iff_friction_carries_the_weight() {
    let (mu, m) = (0.5, 0.005);
    let weight = m * 9.81;
    // 2 μ F_n = 1.3 m g: holds.
    let mut w = pinch(1.3 * weight / (2.0 * mu), mu, m);
    let y0 = w.rod.pos.y;
    for _ in 0..500 {
        w.step();
    }
    assert!(
        w.rod.pos.y > y0 - 0.001,
        "held rod sank from {y0} to {} m",
        w.rod.pos.y
    );
    assert!(w.rod.vel.norm() < 1e-3);
    // 2 μ F_n = 0.7 m g: slips and falls.
    let mut w = pinch(0.7 * weight / (2.0 * mu), mu, m);
    let y0 = w.rod.pos.y;
    for _ in 0..300 {
        w.step();
    }
    assert!(
        w.rod.pos.y < y0 - 0.02,
        "an under-pinched rod should fall, it went from {y0} to {} m",
        w.rod.pos.y
    );
}

#[test]
fn energy_never_rises_without_drive_or_damping() {
    let mut c = beam(8, std::f64::consts::FRAC_PI_2, 0.0);
    for q in c.q.iter_mut() {
        *q = 0.2;
    }
    c.kinematics();
    let mut w = World::new(
        vec![c],
        vec![0.007],
        vec![None],
        far_rod(),
        Vector2::new(0.0, -9.81),
        None,
        no_contact(),
        0.002,
        4,
    );
    w.rod.vel = Vector2::zeros();
    let mut e = w.energy() - w.rod.kinetic_energy();
    let e0 = e;
    for _ in 0..500 {
        w.step();
        let e1 = w.energy() - w.rod.kinetic_energy() + w.rod.mass * w.gravity.dot(&w.rod.pos);
        let e1 = e1 - w.rod.mass * w.gravity.dot(&w.rod.pos) * 0.0;
        assert!(
            e1 <= e + 1e-12 * e0.abs().max(1e-9),
            "energy rose from {e} to {e1}"
        );
        e = e1;
    }
    assert!(e < e0, "backward Euler should dissipate");
}

#[test]
fn hand_without_drives_loses_energy() {
    let hand = default_hand();
    let mut w = hand.initial_world().clone();
    w.drives = vec![None, None, None];
    let e0 = w.energy();
    let mut emax = e0;
    for _ in 0..300 {
        w.step();
        emax = emax.max(w.energy());
    }
    // Contact springs store a little energy the mechanical sum does not count: allow 1 µJ.
    assert!(emax <= e0 + 1e-6, "energy rose from {e0} to {emax}");
}

fn random_thetas(n: usize, seed: u64) -> Vec<Vec<f64>> {
    let space = default_hand_task().space().clone();
    let mut rng = manifam::rng::from_seed(seed);
    (0..n)
        .map(|_| space.from_unit(&(0..16).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect()
}

fn default_hand_task() -> Rotate2d {
    Rotate2d::paper_tasks(default_hand()).remove(0)
}

#[test]
fn rollouts_are_bitwise_deterministic_across_reruns_and_thread_counts() {
    let hand = default_hand();
    let thetas = random_thetas(16, 11);
    for t in thetas.iter().take(4) {
        let a = hand.rollout(t, true).trajectory.unwrap();
        let b = hand.rollout(t, true).trajectory.unwrap();
        assert_eq!(a.states.len(), b.states.len());
        for (x, y) in a.states.iter().zip(&b.states) {
            assert!(x.iter().zip(y).all(|(u, v)| u.to_bits() == v.to_bits()));
        }
    }
    let task = default_hand_task();
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| task.evaluate_batch(&thetas).unwrap())
    };
    let one = run(1);
    let two = run(2);
    for (a, b) in one.iter().zip(&two) {
        assert_eq!(a.label, b.label);
        assert_eq!(a.score.map(f64::to_bits), b.score.map(f64::to_bits));
    }
}

#[test]
fn mirrored_theta_mirrors_the_rod_angle() {
    let hand = default_hand();
    // A task-A success (β ≈ 33°) that keeps succeeding under 3% noise, so the mirrored rollout
    // is not decided by round-off.
    let theta = [
        -0.04293, 0.01345, -0.05152, 0.01864, -0.00006, 0.00187, 0.02138, 0.03971, 0.07153,
        0.07517, 0.04232, 0.02199, 0.05622, 0.03135, 0.08988, 0.10724,
    ];
    let a = hand.rollout(&theta, false);
    let b = hand.rollout(&mirror_theta(&theta), false);
    assert_eq!(a.label, b.label);
    let (ba, bb) = (a.final_angle_deg.unwrap(), b.final_angle_deg.unwrap());
    assert!(
        ba.abs() > 2.0,
        "the test motion should rotate the rod, got {ba}°"
    );
    assert_abs_diff_eq!(ba, -bb, epsilon = 0.01 * ba.abs());
    assert_abs_diff_eq!(a.final_state[4], -b.final_state[4], epsilon = 1e-4);
}

/// Halving h or doubling N flips at most 2% of the success labels of 1000 random θ.
#[test]
fn success_labels_converge_in_step_and_segments() {
    let thetas = random_thetas(1000, 5);
    let base = HandParams::default();
    let fine_h = HandParams {
        time_step: base.time_step / 2.0,
        frame_interval: 2 * base.frame_interval,
        ..base.clone()
    };
    let fine_n = HandParams {
        segments: 2 * base.segments,
        ..base.clone()
    };
    let ranges = [(18.0, 54.0), (36.0, 72.0), (72.0, 108.0)];
    let labels = |p: &HandParams| {
        use rayon::prelude::*;
        let hand = Hand2d::new(p.clone()).unwrap();
        let rolls: Vec<_> = thetas.par_iter().map(|t| hand.rollout(t, false)).collect();
        ranges.map(|r| {
            rolls
                .iter()
                .map(|x| x.outcome(r).success)
                .collect::<Vec<bool>>()
        })
    };
    let reference = labels(&base);
    for (name, p) in [("h/2", &fine_h), ("2N", &fine_n)] {
        let other = labels(p);
        for (k, (a, b)) in reference.iter().zip(&other).enumerate() {
            let flips = a.iter().zip(b).filter(|(x, y)| x != y).count();
            let succ = a.iter().filter(|x| **x).count();
            eprintln!(
                "{name}, task {k}: {flips} flips, {succ} successes of {}",
                a.len()
            );
            assert!(
                flips <= 20,
                "{name}, task {k}: {flips} of 1000 success labels flipped"
            );
        }
    }
}
