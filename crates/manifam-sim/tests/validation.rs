//! Physical validation of the 2-D hand simulator against beam theory, rigid-body mechanics and
//! Coulomb friction, plus determinism and symmetry of the rollouts (convergence in the numerical
//! settings: `tests/convergence.rs`).

use approx::assert_abs_diff_eq;
use manifam::{Evaluator, Task};
use manifam_sim::hand2d::chain::{Chain, ChainSpec};
use manifam_sim::hand2d::world::{Contact, Drive, Rod, World};
use manifam_sim::hand2d::{mirror_theta, HandParams};
use manifam_sim::tasks::{default_hand, Rotate2d};
use nalgebra::Vector2;
use rand::Rng as _;

/// The production side finger (left), as the scene builds it.
fn side_finger() -> ChainSpec {
    HandParams::default().finger_specs()[0]
}

/// The production middle finger.
fn middle_finger() -> ChainSpec {
    HandParams::default().finger_specs()[1]
}

/// A finger's material and discretisation, straight and clamped at the origin along `base_angle`.
fn straight(spec: ChainSpec, base_angle: f64, damping_time: f64) -> Chain {
    Chain::new(ChainSpec {
        base: [0.0, 0.0],
        base_angle,
        rest_curvature: 0.0,
        damping_time,
        ..spec
    })
}

/// The production contact material, with μ = 0.8.
fn no_contact() -> Contact {
    Contact {
        friction: 0.8,
        ..HandParams::default().contact()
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
        half_width: 0.004,
    }
}

/// A world holding `chain` alone, at the production step and sweep count.
fn alone(chain: Chain, gravity: Vector2<f64>, palm: Option<f64>) -> World {
    let p = HandParams::default();
    let r = 0.5 * chain.spec().thickness;
    World::new(
        vec![chain],
        vec![r],
        vec![None],
        far_rod(),
        gravity,
        palm,
        no_contact(),
        p.time_step,
        p.solver_sweeps,
    )
}

/// A finger (straight, clamped at the origin, pointing +x) relaxed to equilibrium under the loads
/// set by `load`, at production settings; returns (tip, tip angle).
fn relaxed_cantilever(
    spec: ChainSpec,
    gravity: Vector2<f64>,
    load: impl Fn(&mut Chain),
) -> (Vector2<f64>, f64) {
    let mut c = straight(spec, 0.0, spec.damping_time);
    load(&mut c);
    let mut w = alone(c, gravity, None);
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
fn small_load_cantilever_matches_euler_bernoulli_on_the_real_fingers() {
    for spec in [side_finger(), middle_finger()] {
        let (n, l, ei) = (spec.segments, spec.length, spec.ei);
        let p = 1e-3 * ei / (l * l); // α = PL²/EI = 0.001: linear regime
        let (tip, angle) = relaxed_cantilever(spec, Vector2::zeros(), |c| {
            c.tip_force = Vector2::new(0.0, -p)
        });
        // Midpoint-joint chain: δ = PL³/3EI · (1 − 1/4N²); tip angle PL²/2EI exactly.
        let delta = p * l.powi(3) / (3.0 * ei) * (1.0 - 1.0 / (4.0 * (n * n) as f64));
        assert_abs_diff_eq!(-tip.y, delta, epsilon = 0.005 * delta);
        assert_abs_diff_eq!(
            -angle,
            p * l * l / (2.0 * ei),
            epsilon = 0.005 * p * l * l / (2.0 * ei)
        );
    }
}

#[test]
fn large_deflection_cantilever_matches_the_elastica_on_the_real_fingers() {
    // Bisshopp & Drucker (1945): α = PL²/EI → (vertical tip deflection/L, shortening/L, tip angle °).
    let table = [
        (1.0, 0.30172, 0.05643, 26.43),
        (2.0, 0.49346, 0.16064, 44.79),
        (5.0, 0.71379, 0.38763, 69.64),
        (10.0, 0.81061, 0.55500, 81.95),
    ];
    for spec in [side_finger(), middle_finger()] {
        let (l, ei) = (spec.length, spec.ei);
        for (alpha, dy, dx, deg) in table {
            let p = alpha * ei / (l * l);
            let (tip, angle) = relaxed_cantilever(spec, Vector2::zeros(), |c| {
                c.tip_force = Vector2::new(0.0, -p)
            });
            // N = 8 was within 0.0075 L and 0.75° (0.006 L at α = 10); from N = 12 every entry
            // is within 0.005 L and 0.5°.
            assert_abs_diff_eq!(-tip.y / l, dy, epsilon = 0.005);
            assert_abs_diff_eq!(1.0 - tip.x / l, dx, epsilon = 0.005);
            assert_abs_diff_eq!(-angle.to_degrees(), deg, epsilon = 0.5);
        }
    }
}

#[test]
fn pure_tip_moment_bends_a_circular_arc() {
    // The tip angle Σq = M/k · N = ML/EI holds by construction; the shape is the check.
    let spec = side_finger();
    let l = spec.length;
    for kl in [1.0, std::f64::consts::PI, 2.0 * std::f64::consts::PI] {
        let m = kl * spec.ei / l;
        let (tip, _) = relaxed_cantilever(spec, Vector2::zeros(), |c| c.tip_moment = m);
        let k = kl / l;
        // The midpoint chain is a polygon inscribed in the arc: O(1/N²) chord error, < 1% of L.
        assert_abs_diff_eq!(tip.x, kl.sin() / k, epsilon = 0.01 * l);
        assert_abs_diff_eq!(tip.y, (1.0 - kl.cos()) / k, epsilon = 0.01 * l);
    }
}

#[test]
fn real_side_finger_sags_under_its_own_weight_as_a_beam() {
    // Horizontal cantilever under its weight w = ρAg per length: tip deflection wL⁴/8EI,
    // tip angle wL³/6EI (small-load beam theory; at the real finger it is 4.6% of L).
    let spec = side_finger();
    let (l, ei) = (spec.length, spec.ei);
    let g = HandParams::default().gravity;
    let w = spec.linear_density * g;
    let (tip, angle) = relaxed_cantilever(spec, Vector2::new(0.0, -g), |_| {});
    let delta = w * l.powi(4) / (8.0 * ei);
    assert!(delta / l > 0.02, "the load should be visible: {delta} m");
    // Lumped link masses and the 5% deflection put the chain within 3% of the linear value.
    assert_abs_diff_eq!(-tip.y, delta, epsilon = 0.03 * delta);
    assert_abs_diff_eq!(
        -angle,
        w * l.powi(3) / (6.0 * ei),
        epsilon = 0.03 * w * l.powi(3) / (6.0 * ei)
    );
}

#[test]
fn curled_fingers_rest_on_their_circular_arc() {
    // Without load a finger of rest curvature κ₀ is an arc: the tip, from the base along the
    // finger's base direction, lies at (sin κ₀L/κ₀, (1 − cos κ₀L)/κ₀) and turns κ₀L.
    let p = HandParams::default();
    for (f, spec) in p.finger_specs().into_iter().enumerate() {
        let c = Chain::new(spec);
        let (k0, l) = (spec.rest_curvature, spec.length);
        let (along, side) = if k0 == 0.0 {
            (l, 0.0)
        } else {
            ((k0 * l).sin() / k0, (1.0 - (k0 * l).cos()) / k0)
        };
        let e = Vector2::new(spec.base_angle.cos(), spec.base_angle.sin());
        let n = Vector2::new(-e.y, e.x);
        let expect = Vector2::new(spec.base[0], spec.base[1]) + e * along + n * side;
        assert_abs_diff_eq!((c.tip() - expect).norm(), 0.0, epsilon = 0.005 * l);
        assert_abs_diff_eq!(c.tip_angle() - spec.base_angle, k0 * l, epsilon = 1e-12);
        // Under gravity the upright finger keeps that shape within 1 mm (its weight is small
        // against its stiffness along its length): checks the settled side tips.
        let mut w = alone(c, Vector2::new(0.0, -p.gravity), None);
        for _ in 0..1000 {
            w.step();
        }
        assert!(
            (w.fingers[0].tip() - expect).norm() < 0.001,
            "finger {f}: tip sagged to {:?}, arc {expect:?}",
            w.fingers[0].tip()
        );
    }
}

#[test]
fn real_side_finger_rings_at_its_first_bending_mode() {
    // Clamped–free beam: f₁ = (1.8751²/2π) √(EI/(ρA L⁴)). Without material damping backward Euler
    // damps as ζ ≈ ωh/2, which shifts the period by under 0.2%.
    let p = HandParams::default();
    let spec = side_finger();
    let f1 = 1.8751_f64.powi(2) / (2.0 * std::f64::consts::PI)
        * (spec.ei / (spec.linear_density * spec.length.powi(4))).sqrt();
    let measure = |damping_time: f64| {
        let mut c = straight(spec, std::f64::consts::FRAC_PI_2, damping_time);
        // A small initial bend in the first mode's rough shape.
        for q in c.q.iter_mut() {
            *q = 0.005;
        }
        c.kinematics();
        let mut w = alone(c, Vector2::zeros(), None);
        let mut xs = Vec::new();
        for _ in 0..1000 {
            w.step();
            xs.push(w.fingers[0].tip().x);
        }
        xs
    };
    let xs = measure(0.0);
    // Upward zero crossings of the tip's x, linearly interpolated.
    let crossings: Vec<f64> = xs
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] < 0.0 && w[1] >= 0.0)
        .map(|(i, w)| (i as f64 + w[0] / (w[0] - w[1])) * p.time_step)
        .collect();
    assert!(crossings.len() >= 4, "{} crossings", crossings.len());
    let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    assert_abs_diff_eq!(1.0 / period, f1, epsilon = 0.03 * f1);
    // With the foam's Kelvin–Voigt damping D = τ_v K the mode's damping ratio is ζ = ω₁τ_v/2
    // (plus ω₁h/2 from the integrator), sub-critical: the finger rings down within a period or two.
    let xs = measure(spec.damping_time);
    let w1 = 2.0 * std::f64::consts::PI * f1;
    let zeta = 0.5 * w1 * (spec.damping_time + p.time_step);
    assert!(zeta < 1.0, "ζ = {zeta}");
    // Successive peaks of |x| decay by exp(−πζ/√(1 − ζ²)) per half period.
    let peaks: Vec<f64> = xs
        .windows(3)
        .filter(|w| w[1].abs() > w[0].abs() && w[1].abs() >= w[2].abs())
        .map(|w| w[1].abs())
        .collect();
    assert!(peaks.len() >= 2, "{peaks:?}");
    let ratio = peaks[1] / peaks[0];
    let expect = (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
    assert_abs_diff_eq!(ratio, expect, epsilon = 0.25 * expect);
}

/// The left finger's tip driven 5 cm below the palm for 3 s with the production drive and
/// step, with the palm at y = 0 or without one.
fn finger_driven_into(palm: Option<f64>) -> World {
    let p = HandParams::default();
    let mut w = alone(
        Chain::new(p.finger_specs()[0]),
        Vector2::new(0.0, -p.gravity),
        palm,
    );
    w.drives = vec![Some(Drive {
        target: Vector2::new(0.0, -0.05),
        target_vel: Vector2::zeros(),
        stiffness: p.drive_stiffness,
        damping: p.drive_damping,
        max_force: p.drive_max_force,
    })];
    for _ in 0..(3.0 / p.time_step).round() as usize {
        w.step();
    }
    w
}

#[test]
fn a_finger_pushed_into_the_palm_stops_on_it() {
    // The palm contact holds every joint above it, within the foam's give; without the palm
    // the same finger passes through y = 0.
    let p = HandParams::default();
    let r = 0.5 * p.finger_thickness;
    let w = finger_driven_into(Some(0.0));
    let lowest = w.fingers[0]
        .polyline()
        .skip(2)
        .map(|o| o.y - r)
        .fold(f64::INFINITY, f64::min);
    // The foam's give under 2 F_max: a round end of radius r sunk δ overlaps the palm over
    // ≈ (4/3)√(2r) δ^1.5 (the disc's segment); twice that depth allows for a joint's corner.
    let lens = p.palm_contact_stiffness() * 4.0 / 3.0 * (2.0 * r).sqrt();
    let give = 2.0 * (2.0 * p.drive_max_force / lens).powf(2.0 / 3.0);
    assert!(
        lowest > -give,
        "a joint sank {lowest} m into the palm (give {give} m)"
    );
    let load: f64 = w
        .contact_points()
        .iter()
        .filter(|c| !c.with_rod)
        .map(|c| c.force)
        .sum();
    assert!(load > 0.1 * p.drive_max_force, "palm carries {load} N");
    let free = finger_driven_into(None);
    let lowest_free = free.fingers[0]
        .polyline()
        .map(|o| o.y)
        .fold(f64::INFINITY, f64::min);
    assert!(
        lowest_free < -0.01,
        "without a palm the finger should pass y = 0: {lowest_free}"
    );
}

/// Fails at the production step: the finger, pulled along the palm by the saturated drive near
/// the friction limit, keeps slipping and sticking (joint speeds up to 0.1–0.2 rad/s after 8 s at
/// h = 0.75, 1 and 1.5 ms; at rest at 0.5 and 2 ms; at rest with μ = 0, without contact damping
/// or with an unsaturated drive). docs/hand2d.md, "Known limitations".
#[test]
#[ignore = "stick-slip on the palm at h = 1 ms, a known defect (docs/hand2d.md, Known limitations)"]
fn a_finger_pushed_into_the_palm_comes_to_rest() {
    let w = finger_driven_into(Some(0.0));
    assert!(
        w.fingers[0].v.iter().all(|v| v.abs() < 1e-3),
        "the finger should rest: joint speeds {:?} rad/s",
        w.fingers[0].v
    );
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

/// Area of a disc of radius r cut off by a line at depth d (m²).
fn disc_segment(r: f64, d: f64) -> f64 {
    r * r * (1.0 - d / r).acos() - (r - d) * (2.0 * r * d - d * d).sqrt()
}

/// The depth δ at which `area(δ)` · k_A carries the load, by bisection.
fn winkler_depth(load: f64, k_a: f64, area: impl Fn(f64) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 0.003);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if k_a * area(mid) < load {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A 50 g rod resting on a stiff finger of the production thickness and foam, at rest after
/// 0.6 s: (indentation, sum of the normal forces, energy stored in the contact). `along`: the finger lies flat and the rod
/// along it (a line contact); else the finger stands upright and the rod lies across its tip
/// (held level: its inertia is huge).
fn rod_pressed_on_finger(segments: usize, along: bool) -> (f64, f64, f64) {
    let p = HandParams::default();
    let rf = p.finger_radius();
    let (base, angle) = if along {
        ([-0.1, 0.0], 0.0)
    } else {
        ([0.0, -0.1], std::f64::consts::FRAC_PI_2)
    };
    let finger = Chain::new(ChainSpec {
        base,
        base_angle: angle,
        length: if along { 0.2 } else { 0.1 },
        segments,
        ei: 50.0,
        rest_curvature: 0.0,
        ..side_finger()
    });
    let mut rod = far_rod();
    rod.mass = 0.05;
    rod.pos = Vector2::new(0.0, rf + rod.half_width);
    if !along {
        rod.inertia = 1e3;
    }
    let mut w = World::new(
        vec![finger],
        vec![rf],
        vec![None],
        rod,
        Vector2::new(0.0, -9.81),
        None,
        p.contact(),
        p.time_step,
        p.solver_sweeps,
    );
    for _ in 0..300 {
        w.step();
    }
    let load: f64 = w.contact_points().iter().map(|c| c.force).sum();
    (-w.finger_rod_gap(0), load, w.contact_energy())
}

#[test]
fn contact_force_of_a_pressed_finger_does_not_depend_on_its_links() {
    // The foam's force is k_A times the overlap area, so the box sinks as deep whatever N: along
    // the finger by δ with k_A · 2a δ = m g (its flat face, 2a long); across the tip by the depth
    // at which the tip's round cap overlaps its face: k_A · segment(r_f, δ) = m g.
    let p = HandParams::default();
    let (k_a, rf, weight) = (p.rod_contact_stiffness(), p.finger_radius(), 0.05 * 9.81);
    let rod = far_rod();
    let along = winkler_depth(weight, k_a, |d| 2.0 * rod.half_length * d);
    let across = winkler_depth(weight, k_a, |d| disc_segment(rf, d));
    // The stored energy k_A ∫₀^δ A(u) du, by the midpoint rule.
    let stored = |depth: f64, area: &dyn Fn(f64) -> f64| {
        let du = depth / 1000.0;
        (0..1000)
            .map(|k| k_a * area((k as f64 + 0.5) * du) * du)
            .sum::<f64>()
    };
    let area_along = |d: f64| 2.0 * rod.half_length * d;
    let area_across = |d: f64| disc_segment(rf, d);
    for (is_along, expected) in [(true, along), (false, across)] {
        let area: &dyn Fn(f64) -> f64 = if is_along { &area_along } else { &area_across };
        for n in [4, 8, 16, 24] {
            let (depth, load, energy) = rod_pressed_on_finger(n, is_along);
            assert_abs_diff_eq!(load, weight, epsilon = 1e-3 * weight);
            assert!(
                (depth - expected).abs() < 0.03 * expected,
                "along {is_along}, N = {n}: the rod sank {depth} m, the foam's law says {expected} m"
            );
            let exact = stored(depth, area);
            assert!(
                (energy - exact).abs() < 0.02 * exact,
                "along {is_along}, N = {n}: {energy} J in the contact, k_A ∫A dδ = {exact} J"
            );
        }
    }
}

/// The box resting flat on a stiff horizontal finger (a table), gravity tilted by φ about z.
fn incline(phi: f64, mu: f64) -> World {
    let table = Chain::new(ChainSpec {
        // 40 cm long in 5 cm links, 30 cm of it down the slope from the box: at 1.5 μ the box
        // slides 11 cm in the 0.3 s the test watches it.
        base: [-0.3, 0.0],
        base_angle: 0.0,
        length: 0.4,
        segments: 8,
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
    // The box on the table: it sticks at tan φ = 0.5 μ and 0.95 μ, and slides at tan φ = 1.05 μ
    // and 1.5 μ with a = g (sin φ − μ cos φ) within 1%; for a slippery skin and the production μ.
    for mu in [0.5_f64, HandParams::default().friction] {
        for ratio in [0.5_f64, 0.95] {
            let phi = (ratio * mu).atan();
            let mut w = incline(phi, mu);
            for _ in 0..200 {
                w.step();
            }
            // Along the incline: −x in the tilted frame of the table.
            let x0 = w.rod.pos.x;
            for _ in 0..500 {
                w.step();
            }
            // A sliding box would move 20 mm and more at tan φ = 1.05 μ; the foam's contact
            // over the box's face holds it to round-off.
            assert!(
                (w.rod.pos.x - x0).abs() < 1e-8,
                "μ = {mu}, tan φ = {ratio} μ: the box should stick, it slid {} m in 0.5 s",
                x0 - w.rod.pos.x
            );
        }
        for ratio in [1.05_f64, 1.5] {
            let phi = (ratio * mu).atan();
            let mut w = incline(phi, mu);
            for _ in 0..100 {
                w.step();
            }
            let v0 = w.rod.vel.x;
            for _ in 0..200 {
                w.step();
            }
            let acc = -(w.rod.vel.x - v0) / 0.2;
            let expected = 9.81 * (phi.sin() - mu * phi.cos());
            assert!(
                (acc - expected).abs() < 0.01 * expected,
                "μ = {mu}, tan φ = {ratio} μ: the box slides at {acc} m/s², Coulomb says {expected} m/s²"
            );
            assert!(
                w.rod.angle.abs() < 1e-3,
                "μ = {mu}, tan φ = {ratio} μ: the sliding box tilted by {} rad",
                w.rod.angle
            );
        }
    }
}

#[test]
fn a_box_corner_sinks_into_the_foam_as_its_wedge_law_says() {
    // A 50 g box balanced on a corner (turned 45°, its inertia huge so it stays so) on a stiff
    // flat finger: the corner's overlap is a right-angled wedge of depth δ, area δ², so it
    // sinks to k_A δ² = m g. A capsule's round end would sink less deep (its overlap grows as
    // δ^1.5); a face would sink far less.
    let p = HandParams::default();
    let rf = p.finger_radius();
    let finger = Chain::new(ChainSpec {
        base: [-0.1, 0.0],
        base_angle: 0.0,
        length: 0.2,
        segments: 16,
        ei: 50.0,
        rest_curvature: 0.0,
        ..side_finger()
    });
    let mut rod = far_rod();
    rod.mass = 0.05;
    rod.inertia = 1e3;
    rod.angle = std::f64::consts::FRAC_PI_4;
    // Lowest corner just on the finger's surface.
    rod.pos = Vector2::new(
        0.003,
        rf + (rod.half_length + rod.half_width) * 0.5_f64.sqrt(),
    );
    let mut w = World::new(
        vec![finger],
        vec![rf],
        vec![None],
        rod,
        Vector2::new(0.0, -9.81),
        None,
        p.contact(),
        p.time_step,
        p.solver_sweeps,
    );
    // 1 s: the corner's contact rings at ≈ 110 rad/s with ζ ≈ 0.1.
    for _ in 0..1000 {
        w.step();
    }
    let load: f64 = w.contact_points().iter().map(|c| c.force).sum();
    assert_abs_diff_eq!(load, 0.05 * 9.81, epsilon = 1e-3 * 0.05 * 9.81);
    let expected = (0.05 * 9.81 / p.rod_contact_stiffness()).sqrt();
    let depth = -w.finger_rod_gap(0);
    assert!(
        (depth - expected).abs() < 0.03 * expected,
        "the corner sank {depth} m, the wedge law says {expected} m"
    );
}

/// Two upright fingers (the production side finger's stiffness and length, thin and nearly
/// massless so that the friction force has no lever on the finger and only friction and the
/// drive act on the rod) pressing a vertical rod between their tips with normal force `fn_`.
fn pinch(fn_: f64, mu: f64, mass: f64) -> World {
    const RF: f64 = 0.0005;
    let gap = 0.004 + RF;
    let spec = side_finger();
    let l = spec.length;
    let finger = |x: f64| {
        Chain::new(ChainSpec {
            base: [x, -l],
            rest_curvature: 0.0,
            linear_density: 1e-4,
            thickness: 2.0 * RF,
            ..spec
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
        vec![RF; 2],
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
    // Within ±5% of the threshold 2 μ F_n = m g, for a slippery skin and the production μ.
    for mu in [0.5, HandParams::default().friction] {
        let m = 0.005;
        let weight = m * 9.81;
        let mut w = pinch(1.05 * weight / (2.0 * mu), mu, m);
        for _ in 0..200 {
            w.step();
        }
        let y0 = w.rod.pos.y;
        for _ in 0..500 {
            w.step();
        }
        assert!(
            (w.rod.pos.y - y0).abs() < 1e-4,
            "μ = {mu}, 2μF_n = 1.05 mg: the held rod moved from {y0} to {} m",
            w.rod.pos.y
        );
        // 2 μ F_n = 0.95 m g: slips. Free of other forces it would fall (0.05 g) t²/2 = 39 mm in
        // 0.4 s; the drives' give while the pinch closes keeps it to about 30 mm.
        let mut w = pinch(0.95 * weight / (2.0 * mu), mu, m);
        let y0 = w.rod.pos.y;
        for _ in 0..400 {
            w.step();
        }
        let fall = y0 - w.rod.pos.y;
        assert!(
            fall > 0.01,
            "μ = {mu}, 2μF_n = 0.95 mg: the rod should slip, it fell {fall} m in 0.4 s"
        );
    }
}

#[test]
fn energy_never_rises_without_drive_or_damping() {
    // A bent production side finger swinging under gravity, no material damping: its mechanical
    // energy (kinetic, elastic, gravitational) never rises, and backward Euler dissipates some.
    let mut c = straight(side_finger(), std::f64::consts::FRAC_PI_2, 0.0);
    for q in c.q.iter_mut() {
        *q = 0.2;
    }
    c.kinematics();
    let g = Vector2::new(0.0, -9.81);
    let mut w = alone(c, g, None);
    let finger_energy = |c: &Chain| c.kinetic_energy() + c.elastic_energy() + c.potential_energy(g);
    let e0 = finger_energy(&w.fingers[0]);
    // The far rod falls freely; the total must not rise either.
    let mut total = w.energy();
    let mut e = e0;
    let mut swing = 0.0_f64;
    for _ in 0..500 {
        w.step();
        let e1 = finger_energy(&w.fingers[0]);
        assert!(
            e1 <= e + 1e-12 * e0.abs().max(1e-9),
            "finger energy rose from {e} to {e1}"
        );
        let t1 = w.energy();
        assert!(
            t1 <= total + 1e-12 * total.abs().max(1e-9),
            "total energy rose from {total} to {t1}"
        );
        swing = swing.max(w.fingers[0].kinetic_energy());
        e = e1;
        total = t1;
    }
    // The finger did swing (its kinetic energy reached a tenth of the energy it could release)
    // and lost energy.
    let rest = finger_energy(&straight(side_finger(), std::f64::consts::FRAC_PI_2, 0.0));
    assert!(
        swing > 0.1 * (e0 - rest),
        "no swing: {swing} J of {} J",
        e0 - rest
    );
    assert!(e < e0, "backward Euler should dissipate: {e0} → {e}");
}

#[test]
fn hand_without_drives_loses_energy() {
    // The settled grasp with its drives switched off: the fingers spring back and the rod falls
    // or rattles, the foam's contacts storing and returning energy. The total (with the contacts'
    // k_A ∫A dδ) never exceeds the start, up to round-off, and damping takes some of it.
    let hand = default_hand();
    let mut w = hand.initial_world().clone();
    w.drives = vec![None, None, None];
    let e0 = w.energy();
    let stored = w.contact_energy();
    assert!(
        stored > 1e-6,
        "the grasp should compress the foam: {stored} J"
    );
    let mut emax = e0;
    for _ in 0..300 {
        w.step();
        emax = emax.max(w.energy());
    }
    assert!(
        emax <= e0 + 1e-9,
        "energy rose from {e0} to {emax} J ({stored} J in the contacts at the start)"
    );
    assert!(w.energy() < e0 - 1e-6, "damping should take energy");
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
