//! Validation of the 3-D finger's tendons: displacement control bends the reference finger by
//! φ = Δ/(r + R²/4r) (the tension also shortens the axis), the unpulled tendons go slack, a
//! common-mode pull shortens the finger without bending it, and the length Jacobian matches
//! finite differences.

use approx::assert_abs_diff_eq;
use manifam_sim::hand3d::finger::{Finger, FingerSpec};
use manifam_sim::hand3d::reference;
use manifam_sim::hand3d::rig::Rig;
use manifam_sim::hand3d::tendon::Tendon;
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;

const N: usize = manifam_sim::hand3d::PRODUCTION_SEGMENTS;

fn rig(n: usize) -> Rig {
    let spec = FingerSpec {
        damping_time: 0.02, // statics do not depend on damping; this only relaxes faster
        ..reference::finger(
            n,
            Vector3::new(0.02, 0.0, -0.01),
            UnitQuaternion::from_scaled_axis(Vector3::new(-0.5, 0.2, 0.8)),
        )
    };
    let f = Finger::new(spec);
    let tendons = (0..3)
        .map(|k| Tendon::new(reference::tendon(0.3 + 2.0 * PI * k as f64 / 3.0), &f))
        .collect();
    Rig::new(f, tendons, Vector3::zeros(), 1e-3, 20)
}

/// Ramps the shortenings to `target` over 0.2 s, then holds until the finger is at rest.
fn actuate(r: &mut Rig, target: [f64; 3]) {
    for step in 0..8000 {
        let s = (step as f64 / 200.0).min(1.0);
        for (t, a) in r.tendons.iter_mut().zip(target) {
            t.shortening = s * a;
        }
        r.step();
        if step > 200 && r.finger.max_speed() < 1e-10 {
            return;
        }
    }
    panic!("not at rest: {}", r.finger.max_speed());
}

#[test]
fn one_tendon_shortened_bends_by_delta_over_r_plus_r2_over_4r() {
    let delta = 0.010;
    for n in [N, 2 * N] {
        // The other two motors pay out 5 mm: at φ = 0.85 the fibres at ±120° lengthen by
        // rφ/2 − φR²/4r = 1.5 mm, so lines held at their rest length would go taut and resist
        // (checked below); paid-out lines stay slack, as the closed form assumes.
        let mut r = rig(n);
        actuate(&mut r, [delta, -0.005, -0.005]);
        let f = &r.finger;
        let s = *f.spec();
        let rr = reference::TENDON_OFFSET;
        let closed = delta / (rr + s.radius * s.radius / (4.0 * rr));
        assert_abs_diff_eq!(closed, 0.8491, epsilon = 5e-5);
        // The line's own stretch T/k_t adds EI/(r L k_t) to the denominator (0.11 %).
        let kt = r.tendons[0].stiffness();
        let with_line =
            delta / (rr + s.radius * s.radius / (4.0 * rr) + s.ei() / (rr * s.length * kt));
        let b = f.base_frame();
        let tipz = f.tip_frame().column(2).into_owned();
        let phi = b.column(2).dot(&tipz).clamp(-1.0, 1.0).acos();
        let tension = r.tendons[0].tension;
        println!(
            "N = {n}: φ = {phi:.5} rad, Δ/(r + R²/4r) = {closed:.5}, with line stretch {with_line:.5}; tensions {:.4} {:.2e} {:.2e} N (EIφ/rL = {:.4})",
            tension,
            r.tendons[1].tension,
            r.tendons[2].tension,
            s.ei() * phi / (rr * s.length)
        );
        assert_abs_diff_eq!(phi, with_line, epsilon = 0.005 * with_line);
        assert_abs_diff_eq!(phi, closed, epsilon = 0.005 * closed);
        // Bent towards the pulled tendon.
        let rho = b * r.tendons[0].offset().normalize();
        assert!(tipz.dot(&rho) > 0.7);
        // The other two go slack: a tendon never pushes.
        assert_eq!(r.tendons[1].tension, 0.0);
        assert_eq!(r.tendons[2].tension, 0.0);
        assert!(r.tendons[1].length(f) < r.tendons[1].rest_length - r.tendons[1].shortening);
        // Tension holds the bend: T = EI κ / r.
        assert_abs_diff_eq!(
            tension,
            s.ei() * phi / (rr * s.length),
            epsilon = 0.005 * tension
        );

        // Lines held at their rest length are stretched by the bend and pull back.
        let mut held = rig(n);
        actuate(&mut held, [delta, 0.0, 0.0]);
        let tipz = held.finger.tip_frame().column(2).into_owned();
        let phi_held = b.column(2).dot(&tipz).clamp(-1.0, 1.0).acos();
        assert!(held.tendons[1].tension > 0.01 && held.tendons[2].tension > 0.01);
        assert!(
            phi_held < 0.95 * phi,
            "held lines should resist: {phi_held} vs {phi}"
        );
    }
}

#[test]
fn all_three_shortened_give_a_pure_axial_shortening() {
    let delta = 0.001;
    for n in [N, 2 * N] {
        let mut r = rig(n);
        let tip0 = r.finger.tip();
        actuate(&mut r, [delta; 3]);
        let f = &r.finger;
        let s = *f.spec();
        let axis = f.base_frame().column(2).into_owned();
        let d = f.tip() - tip0;
        let lateral = (d - axis * d.dot(&axis)).norm();
        // Each tendon: Δ = 3TL/EA + T/k_t; the axis shortens by 3TL/EA.
        let kt = r.tendons[0].stiffness();
        let t = delta / (3.0 * s.length / s.ea() + 1.0 / kt);
        println!(
            "N = {n}: axial {:.6e} m (closed form {:.6e}), lateral {lateral:.2e} m, tensions {:.5} {:.5} {:.5} N ({t:.5})",
            -d.dot(&axis),
            3.0 * t * s.length / s.ea(),
            r.tendons[0].tension,
            r.tendons[1].tension,
            r.tendons[2].tension
        );
        assert!(lateral < 1e-9, "lateral tip motion {lateral:e} m");
        assert_abs_diff_eq!(
            -d.dot(&axis),
            3.0 * t * s.length / s.ea(),
            epsilon = 1e-3 * delta
        );
        for td in &r.tendons {
            assert_abs_diff_eq!(td.tension, t, epsilon = 1e-3 * t);
        }
    }
}

#[test]
fn tendon_length_jacobian_matches_finite_differences() {
    let mut r = rig(N);
    actuate(&mut r, [0.006, 0.002, 0.0]);
    let mut f = r.finger.clone();
    // Add twist so every term of the fibre length is exercised.
    for q in f.rel.iter_mut() {
        *q = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.05)) * *q;
    }
    f.kinematics();
    let t = &r.tendons[1];
    let mut jac = vec![0.0; f.dof()];
    t.jacobian(&f, &mut jac);
    let l0 = t.length(&f);
    let eps = 1e-7;
    for k in 0..f.dof() {
        let mut g = f.clone();
        let j = k / 4;
        if k % 4 == 3 {
            g.slide[j] += eps;
        } else {
            let mut w = Vector3::zeros();
            w[k % 4] = eps;
            g.rel[j] = UnitQuaternion::from_scaled_axis(w) * g.rel[j];
        }
        g.kinematics();
        let fd = (t.length(&g) - l0) / eps;
        assert_abs_diff_eq!(fd, jac[k], epsilon = 1e-6);
    }
}
