//! Validation of the 3-D finger (a discrete Kirchhoff rod in joint coordinates) against closed
//! forms: tendon bending at constant curvature, the planar elastica in an arbitrary plane,
//! torsion, the helix of equal joints, the first bending frequency and energy decay.
//!
//! The reference finger: L = 80 mm, R = 10 mm, E = 0.15 MPa, ν = 0.3, ρ = 60 kg/m³, so
//! EI = 1.178e-3 N·m², GJ = 9.06e-4 N·m², EA = 47.1 N. Each test runs at the production joint
//! count and at twice it.

use approx::assert_abs_diff_eq;
use manifam_sim::hand3d::finger::{Finger, FingerSpec};
use manifam_sim::hand3d::reference;
use manifam_sim::hand3d::tendon::Tendon;
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// Joint count of the production finger.
const N: usize = manifam_sim::hand3d::PRODUCTION_SEGMENTS;

fn spec(n: usize, rot: UnitQuaternion<f64>, damping_time: f64) -> FingerSpec {
    FingerSpec {
        damping_time,
        ..reference::finger(n, Vector3::new(0.01, -0.02, 0.03), rot)
    }
}

/// An oblique base orientation, so nothing relies on the world axes.
fn oblique() -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(0.4, -0.9, 0.3))
}

/// Steps a heavily damped finger (τ_v = 20 ms, statics do not depend on damping) to rest, with
/// `load` applied before every step.
fn relax(f: &mut Finger, mut load: impl FnMut(&mut Finger)) {
    for _ in 0..6000 {
        load(f);
        f.step_free(1e-3, Vector3::zeros());
        if f.max_speed() < 1e-9 {
            return;
        }
    }
    panic!("not at rest: {}", f.max_speed());
}

#[test]
fn tendon_tension_bends_a_constant_curvature_arc() {
    // κ = T r / EI with r = 9 mm, T = 2.570 N: tip angle π/2; the axis shortens by T/EA.
    let t = 2.570;
    for n in [N, 2 * N] {
        let mut f = Finger::new(spec(n, oblique(), 0.02));
        let tendon = Tendon::new(reference::tendon(0.7), &f);
        let mut jac = vec![0.0; f.dof()];
        relax(&mut f, |f| {
            tendon.jacobian(f, &mut jac);
            for (l, j) in f.load.iter_mut().zip(&jac) {
                *l = -t * j;
            }
        });
        let s = f.spec();
        let phi_expected = t * reference::TENDON_OFFSET * s.length / s.ei();
        assert_abs_diff_eq!(phi_expected, FRAC_PI_2, epsilon = 1e-3);
        let b = f.base_frame();
        let tipz = f.tip_frame().column(2).into_owned();
        let angle = b.column(2).dot(&tipz).clamp(-1.0, 1.0).acos();
        assert_abs_diff_eq!(angle, phi_expected, epsilon = 0.005 * phi_expected);
        // The bend is towards the tendon: the tip tangent turns towards its side, ρ̂.
        let rho = b * tendon.offset().normalize();
        assert!(tipz.dot(&rho) > 0.99, "bent away from the tendon");
        // The tip lies on the arc of radius ρ_c = L(1 − T/EA)/φ through the base, tangent to the
        // axis there, in the plane of the axis and ρ̂.
        let rc = s.length * (1.0 - t / s.ea()) / phi_expected;
        let centre = f.base() + rho * rc;
        let d = f.tip() - centre;
        // The midpoint-joint polygon with slides approximates the arc to O(1/N²).
        assert_abs_diff_eq!(d.norm(), rc, epsilon = 5e-3 * rc);
        let normal = b.column(2).cross(&rho);
        assert_abs_diff_eq!(d.dot(&normal), 0.0, epsilon = 1e-9);
        // Arc length: the finger shortened by T L/EA.
        let arc = rc
            * d.normalize()
                .dot(&b.column(2))
                .atan2(-d.normalize().dot(&rho));
        println!(
            "N = {n}: tip angle {angle:.6} rad (closed form {phi_expected:.6}), |tip − centre| = {:.6} m (arc radius {rc:.6}), arc length to tip {arc:.6} m ({:.6})",
            d.norm(), FRAC_PI_2 * rc
        );
        assert_abs_diff_eq!(arc, FRAC_PI_2 * rc, epsilon = 5e-3 * rc);
    }
}

/// The planar elastica of an extensible rod (strain ε = N/EA, no shear) under a dead tip load
/// P perpendicular to its clamped axis, solved by shooting from the tip: EI θ'' = −P(1 + ε) cos θ,
/// θ(0) = 0, θ'(L) = 0, with ε = P sin θ / EA. Returns (tip deflection / L, tip angle °).
fn extensible_elastica(alpha: f64, ei_over_ea_l2: f64) -> (f64, f64) {
    // Dimensionless: s ∈ [0, 1], θ'' = −α (1 + ε) cos θ, ε = α · (EI/EA L²) · sin θ.
    let rhs = |th: f64, dth: f64| {
        let eps = alpha * ei_over_ea_l2 * th.sin();
        (dth, -alpha * (1.0 + eps) * th.cos(), (1.0 + eps) * th.sin())
    };
    // Integrate from the tip (s = 1, θ = θ_L, θ' = 0) back to the base with RK4.
    let shoot = |th_l: f64| {
        let steps = 4000;
        let ds = -1.0 / steps as f64;
        let (mut th, mut dth, mut y) = (th_l, 0.0, 0.0);
        for _ in 0..steps {
            let k1 = rhs(th, dth);
            let k2 = rhs(th + 0.5 * ds * k1.0, dth + 0.5 * ds * k1.1);
            let k3 = rhs(th + 0.5 * ds * k2.0, dth + 0.5 * ds * k2.1);
            let k4 = rhs(th + ds * k3.0, dth + ds * k3.1);
            th += ds / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            dth += ds / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            y -= ds / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
        }
        (th, y)
    };
    let (mut lo, mut hi) = (1e-9, FRAC_PI_2 - 1e-9);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if shoot(mid).0 > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let th_l = 0.5 * (lo + hi);
    (shoot(th_l).1, th_l.to_degrees())
}

#[test]
fn the_reference_elastica_reproduces_bisshopp_drucker() {
    for (alpha, dy, deg) in ELASTICA {
        let (d, a) = extensible_elastica(alpha, 0.0);
        assert_abs_diff_eq!(d, dy, epsilon = 2e-5);
        assert_abs_diff_eq!(a, deg, epsilon = 0.01);
    }
}

/// Bisshopp & Drucker (1945): α = PL²/EI → (vertical tip deflection/L, tip angle °).
const ELASTICA: [(f64, f64, f64); 4] = [
    (1.0, 0.30172, 26.43),
    (2.0, 0.49346, 44.79),
    (5.0, 0.71379, 69.64),
    (10.0, 0.81061, 81.95),
];

#[test]
fn dead_tip_load_gives_the_planar_elastica_in_any_plane() {
    // The foam finger is short and soft in tension (EI/EA L² = R²/4L² = 1/256): at α = 10 the
    // tip load stretches it by 3.9 %, so the reference is the extensible elastica, itself
    // checked against Bisshopp & Drucker's inextensible table above.
    let mut worst = 0.0_f64;
    for n in [N, 2 * N] {
        for (alpha, _, _) in ELASTICA {
            let mut f = Finger::new(spec(n, oblique(), 0.02));
            let s = *f.spec();
            let b = f.base_frame();
            // Load direction: an arbitrary direction in the section.
            let e = (b.column(0) * 0.3f64.cos() + b.column(1) * 0.3f64.sin()).normalize();
            let p = alpha * s.ei() / (s.length * s.length);
            let (dy, deg) = extensible_elastica(alpha, s.ei() / (s.ea() * s.length * s.length));
            relax(&mut f, |f| f.tip_force = e * p);
            let rel = f.tip() - f.base();
            let defl = rel.dot(&e) / s.length;
            let out = rel.dot(&b.column(2).cross(&e));
            let tipz = f.tip_frame().column(2).into_owned();
            let angle = tipz.dot(&e).atan2(tipz.dot(&b.column(2))).to_degrees();
            println!("N = {n}, α = {alpha}: δ/L = {defl:.5} ({dy:.5}), tip angle {angle:.3}° ({deg:.3}°), out of plane {out:.2e} m");
            worst = worst
                .max((defl - dy).abs() / 0.002)
                .max((angle - deg).abs() / 0.3);
            assert_abs_diff_eq!(out, 0.0, epsilon = 1e-10);
        }
    }
    assert!(
        worst <= 1.0,
        "an error exceeds its tolerance by {worst:.2}×"
    );
}

#[test]
fn tip_torque_twists_by_ml_over_gj() {
    for n in [N, 2 * N] {
        for twist in [0.2, 1.0] {
            let mut f = Finger::new(spec(n, oblique(), 0.02));
            let s = *f.spec();
            let b = f.base_frame();
            let m = twist * s.gj() / s.length;
            relax(&mut f, |f| f.tip_moment = b.column(2) * m);
            let t = f.tip_frame();
            let got = t
                .column(0)
                .dot(&b.column(1))
                .atan2(t.column(0).dot(&b.column(0)));
            assert_abs_diff_eq!(got, twist, epsilon = 1e-6 * twist.max(1.0));
            // A twist leaves the axis straight.
            let tipz = t.column(2).into_owned();
            assert_abs_diff_eq!(tipz.dot(&b.column(2)), 1.0, epsilon = 1e-12);
        }
    }
}

#[test]
fn equal_joint_rotations_lie_on_the_exact_helix() {
    for n in [N, 2 * N] {
        let mut f = Finger::new(spec(n, oblique(), 0.02));
        let phi = Vector3::new(0.08, -0.05, 0.11);
        for r in f.rel.iter_mut() {
            *r = UnitQuaternion::from_scaled_axis(phi);
        }
        f.kinematics();
        // Consecutive link frames differ by the same screw motion: rotation exp([φ]×) in the
        // link frame and translation ℓ along the link axis. Its axis a (world, from link 0's
        // frame) and the helix: every pivot at the same distance from the screw axis, advancing
        // by the same pitch per joint.
        let ell = f.piece_length();
        let f0 = f.link_frame(0);
        let a = f0 * phi.normalize();
        let th = phi.norm();
        // Point on the screw axis: solve for the fixed point of the planar part.
        let pivots: Vec<Vector3<f64>> = (1..n).map(|i| f.joints()[i]).collect();
        let pitch = ell * (f0 * Vector3::z()).dot(&a);
        let adv: Vec<f64> = pivots.windows(2).map(|w| (w[1] - w[0]).dot(&a)).collect();
        for x in &adv {
            assert_abs_diff_eq!(*x, pitch, epsilon = 1e-12);
        }
        // Radius: projections on the plane ⊥ a lie on a circle; chord between consecutive
        // projected pivots is 2ρ sin(θ/2) for all pairs, and they are equally spaced.
        let proj = |p: Vector3<f64>| p - a * p.dot(&a);
        let chords: Vec<f64> = pivots
            .windows(2)
            .map(|w| (proj(w[1]) - proj(w[0])).norm())
            .collect();
        for c in &chords {
            assert_abs_diff_eq!(*c, chords[0], epsilon = 1e-12);
        }
        let rho = chords[0] / (2.0 * (th / 2.0).sin());
        // Centre of the circle from three projected points; all at distance ρ.
        let (p0, p1, p2) = (proj(pivots[0]), proj(pivots[1]), proj(pivots[2]));
        let (u, v) = (p1 - p0, p2 - p0);
        let w = u.cross(&v);
        let c = p0
            + (v.cross(&w) * u.norm_squared() + w.cross(&u) * v.norm_squared())
                / (2.0 * w.norm_squared());
        for p in &pivots {
            assert_abs_diff_eq!((proj(*p) - c).norm(), rho, epsilon = 1e-9);
        }
    }
}

/// Tip displacement history of a finger released from a small static tip load.
fn ring_down(n: usize, h: f64, damping_time: f64, steps: usize) -> (Vec<f64>, Vec<f64>) {
    let mut f = Finger::new(spec(n, oblique(), 0.02));
    let b = f.base_frame();
    let e = b.column(0).into_owned();
    let p = 0.01 * f.spec().ei() / (reference::LENGTH * reference::LENGTH);
    relax(&mut f, |f| f.tip_force = e * p);
    let mut s = *f.spec();
    s.damping_time = damping_time;
    let mut g = Finger::new(s);
    g.rel.copy_from_slice(&f.rel);
    g.slide.copy_from_slice(&f.slide);
    g.kinematics();
    let mut x = Vec::with_capacity(steps);
    let mut energy = Vec::with_capacity(steps);
    for _ in 0..steps {
        g.step_free(h, Vector3::zeros());
        x.push((g.tip() - g.base()).dot(&e));
        energy.push(g.kinetic_energy() + g.elastic_energy());
    }
    (x, energy)
}

#[test]
fn first_bending_frequency_matches_the_clamped_beam() {
    let s = reference::finger(N, Vector3::zeros(), UnitQuaternion::identity());
    let rho_a = s.density * s.area();
    let f1 = 1.8751f64.powi(2) / (2.0 * PI) * (s.ei() / (rho_a * s.length.powi(4))).sqrt();
    for n in [N, 2 * N] {
        // Undamped material; h = 20 µs keeps backward Euler's own damping (ζ ≈ ωh/2 = 0.14 %)
        // and frequency error ((ωh)²/3 ≈ 3e-6) negligible.
        let h = 2e-5;
        let (x, _) = ring_down(n, h, 0.0, 12_000);
        // Upward zero crossings, linearly interpolated.
        let crossings: Vec<f64> = x
            .windows(2)
            .enumerate()
            .filter(|(_, w)| w[0] < 0.0 && w[1] >= 0.0)
            .map(|(i, w)| (i as f64 + w[0] / (w[0] - w[1])) * h)
            .collect();
        assert!(crossings.len() >= 3, "too few oscillations");
        let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        let f = 1.0 / period;
        println!("N = {n}: f₁ = {f:.3} Hz, Euler–Bernoulli {f1:.3} Hz");
        assert_abs_diff_eq!(f, f1, epsilon = 0.02 * f1);
    }
}

#[test]
fn energy_never_rises() {
    for n in [N, 2 * N] {
        // The scene's step (2 ms), 1 ms and a fine one.
        for (h, tv) in [
            (2e-3, 0.0),
            (2e-3, reference::DAMPING_TIME),
            (1e-3, 0.0),
            (1e-3, reference::DAMPING_TIME),
            (2e-4, 0.0),
        ] {
            let (_, e) = ring_down(n, h, tv, 500);
            // Round-off floor: with τ_v = 2 ms at h = 2 ms the energy decays by about twenty
            // orders of magnitude in 500 steps, where its last digits are noise.
            let floor = 1e-15 * e[0];
            for w in e.windows(2) {
                assert!(
                    w[1] <= w[0] * (1.0 + 1e-12) + floor,
                    "h = {h}, τ_v = {tv}: energy rose: {} → {} (start {})",
                    w[0],
                    w[1],
                    e[0]
                );
            }
            assert!(e[e.len() - 1] < e[0]);
        }
    }
}
