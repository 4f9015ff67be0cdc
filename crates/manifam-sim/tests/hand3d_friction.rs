//! Validation of the 3-D contact world's Coulomb friction: a cuboid on a tilted platform sticks
//! below the friction angle and slides above it at g(sin φ − μ cos φ); spinning flat, it is braked
//! by the pivot friction μ m g ⟨r⟩; two probes pinching it hold it iff 2μF_n ≥ mg.

use approx::assert_abs_diff_eq;
use manifam_sim::hand3d::finger::{Finger, FingerSpec};
use manifam_sim::hand3d::reference;
use manifam_sim::hand3d::world::{ContactParams, Cuboid, FingerUnit, World};
use nalgebra::{UnitQuaternion, Vector3};

const G: f64 = 9.81;

/// A 120 × 20 × 20 mm cuboid of 30 g (a PLA print at ≈ 20 % infill).
fn cuboid(pos: Vector3<f64>, half: Vector3<f64>) -> Cuboid {
    Cuboid {
        pos,
        rot: UnitQuaternion::identity(),
        vel: Vector3::zeros(),
        omega: Vector3::zeros(),
        mass: 0.03,
        half,
    }
}

fn contact(mu_platform: f64, mu_finger: f64) -> ContactParams {
    ContactParams {
        finger_stiffness: 2000.0,
        finger_damping: 2.0,
        finger_friction: mu_finger,
        platform_stiffness: 2.0e4,
        platform_damping: 5.0,
        platform_friction: mu_platform,
        self_friction: 1.0,
        margin: 0.001,
    }
}

/// The cuboid resting on the platform z = 0 with gravity tilted by φ about y (the platform
/// tilted by φ), so the downhill direction is +x.
fn incline(phi: f64, mu: f64) -> World {
    let half = Vector3::new(0.06, 0.01, 0.01);
    let g = G * Vector3::new(phi.sin(), 0.0, -phi.cos());
    World::new(
        vec![],
        cuboid(Vector3::new(0.0, 0.0, half.z), half),
        Some(0.0),
        g,
        contact(mu, 0.8),
        1e-3,
        20,
    )
}

#[test]
fn cuboid_sticks_below_the_friction_angle_and_slides_above() {
    let mu = 0.5;
    // At rest the platform carries the weight's normal component.
    let mut w = incline(0.0, mu);
    for _ in 0..200 {
        w.step();
    }
    println!(
        "resting: platform force {:.6} N, mg = {:.6} N",
        w.platform_force(),
        0.03 * G
    );
    assert_abs_diff_eq!(w.platform_force(), 0.03 * G, epsilon = 1e-3 * 0.03 * G);
    for phi_deg in [10.0, 20.0, 25.0] {
        let mut w = incline(f64::to_radians(phi_deg), mu);
        for _ in 0..300 {
            w.step();
        }
        let v = w.cuboid.vel.norm();
        println!(
            "φ = {phi_deg}° (tan φ = {:.3} < μ): speed {v:.2e} m/s",
            f64::to_radians(phi_deg).tan()
        );
        assert!(v < 1e-4, "φ = {phi_deg}°: should stick, moves at {v}");
    }
    for phi_deg in [30.0, 35.0, 45.0] {
        let phi = f64::to_radians(phi_deg);
        let mut w = incline(phi, mu);
        for _ in 0..100 {
            w.step();
        }
        let v0 = w.cuboid.vel.x;
        for _ in 0..100 {
            w.step();
        }
        let a = (w.cuboid.vel.x - v0) / 0.1;
        let expected = G * (phi.sin() - mu * phi.cos());
        println!("φ = {phi_deg}°: a = {a:.5} m/s², g(sin φ − μ cos φ) = {expected:.5}");
        assert_abs_diff_eq!(a, expected, epsilon = 0.01 * expected);
        // It slides without turning or leaving the platform.
        assert!(w.cuboid.omega.norm() < 1e-3);
        assert_abs_diff_eq!(w.cuboid.pos.z, 0.01, epsilon = 1e-4);
    }
}

/// Two horizontal fingers pressing their tips on the cuboid's end faces with tip force `fn_`
/// each, gravity −z, run for `settle` then `measure` steps of 1 ms. Returns (mean normal force at the end (N), the cuboid's
/// vertical velocity at the end (m/s), its vertical acceleration over the `measure` steps (m/s²)).
///
/// The fingers here are stiff probes (E = 100 MPa, a printed PLA or nylon rod) so the test sees
/// the friction law alone. Foam fingers pressing with their sides are not a clean test of it:
/// friction acts on the surface 10 mm off the axis, and its moment bends the finger into the
/// cuboid, so the normal force grows with the load (a self-tightening pinch, seen while
/// building this test: N rose from 0.20 to 0.32 N as the commanded tip force fell).
fn pinch(fn_: f64, mu: f64, settle: usize, measure: usize) -> (f64, f64, f64) {
    let half = Vector3::new(0.01, 0.03, 0.01);
    let n = manifam_sim::hand3d::PRODUCTION_SEGMENTS;
    let finger = |side: f64| {
        let base = Vector3::new(
            side * (half.x + reference::LENGTH + reference::RADIUS),
            0.0,
            0.0,
        );
        let rot =
            UnitQuaternion::from_scaled_axis(Vector3::y() * (-side * std::f64::consts::FRAC_PI_2));
        let spec = FingerSpec {
            damping_time: 0.02,
            young: 1e8,
            ..reference::finger(n, base, rot)
        };
        let mut f = Finger::new(spec);
        f.tip_force = Vector3::new(-side * fn_, 0.0, 0.0);
        FingerUnit {
            finger: f,
            tendons: vec![],
            radius: reference::RADIUS,
        }
    };
    // A hard contact (PLA on PLA, 1e8 N/m): the dead tip load is shared between the contact
    // and the probe's own axial spring (EA/L = 3.9e5 N/m); the contact takes 97 % of it
    // (measured; the test checks 3 %).
    let hard = ContactParams {
        finger_stiffness: 1e8,
        finger_damping: 1e3,
        ..contact(0.5, mu)
    };
    let mut w = World::new(
        vec![finger(-1.0), finger(1.0)],
        cuboid(Vector3::zeros(), half),
        None,
        Vector3::new(0.0, 0.0, -G),
        hard,
        1e-3,
        20,
    );
    for _ in 0..settle {
        w.step();
    }
    let v0 = w.cuboid.vel.z;
    for _ in 0..measure {
        w.step();
    }
    assert_eq!(w.finger_contacts(), 2, "only the two tips touch");
    let normal = 0.5 * (w.cuboid_force(Some(0)).x - w.cuboid_force(Some(1)).x);
    (
        normal,
        w.cuboid.vel.z,
        (w.cuboid.vel.z - v0) / (measure as f64 * w.h),
    )
}

#[test]
fn a_two_finger_pinch_holds_iff_two_mu_fn_exceeds_mg() {
    let (mu, m) = (0.8, 0.03);
    let fn_hold = m * G / (2.0 * mu);
    for ratio in [0.5, 0.9, 0.95, 1.05, 1.1, 1.5] {
        // Long enough to see a hold settle; short enough that a slipping cuboid (at least
        // 0.5 m/s²) is still between the tips.
        let (settle, measure) = if ratio > 1.0 { (300, 100) } else { (20, 20) };
        let (normal, vz, az) = pinch(ratio * fn_hold, mu, settle, measure);
        let held = vz.abs() < 1e-4;
        println!(
            "2μF_n/mg = {ratio}: N = {normal:.5} N (F_n = {:.5}), v_z = {vz:.2e} m/s, a_z = {az:.4} m/s², {}",
            ratio * fn_hold,
            if held { "held" } else { "slips" }
        );
        assert_abs_diff_eq!(normal, ratio * fn_hold, epsilon = 0.03 * ratio * fn_hold);
        assert_eq!(held, ratio > 1.0, "2μF_n/mg = {ratio}");
        if !held {
            // Falling, and faster the weaker the pinch (the kinetic law itself is measured on
            // the incline, where the normal force is constant).
            assert!(az < -0.2 * G * (1.0 - ratio), "a_z = {az}");
        }
    }
}

/// Mean distance from the centre over a 2a × 2b rectangle:
/// ∫₀ᵃ∫₀ᵇ √(x² + y²) dy dx = [2ab·d + a³ ln((b + d)/a) + b³ ln((a + d)/b)] / 6, d = √(a² + b²).
fn mean_radius(a: f64, b: f64) -> f64 {
    let d = a.hypot(b);
    (2.0 * a * b * d + a.powi(3) * ((b + d) / a).ln() + b.powi(3) * ((a + d) / b).ln())
        / (6.0 * a * b)
}

#[test]
fn a_spinning_cuboid_is_braked_by_pivot_friction() {
    // Spinning flat on the platform about the vertical (the task's rotation), every point of the
    // bottom face slides, so the friction torque is μ (mg/A) ∫|r| dA = μ m g ⟨r⟩ and the cuboid
    // decelerates at α = μ m g ⟨r⟩ / I_z, I_z = m (a² + b²)/3.
    let mu = 0.5;
    let mut w = incline(0.0, mu);
    for _ in 0..50 {
        w.step();
    }
    w.cuboid.omega = Vector3::new(0.0, 0.0, 5.0);
    for _ in 0..5 {
        w.step();
    }
    let w0 = w.cuboid.omega.z;
    for _ in 0..20 {
        w.step();
    }
    let alpha = (w0 - w.cuboid.omega.z) / 0.02;
    let (a, b) = (w.cuboid.half.x, w.cuboid.half.y);
    let expected = mu * G * mean_radius(a, b) * 3.0 / (a * a + b * b);
    println!(
        "α = {alpha:.3} rad/s², μ g ⟨r⟩ / (I_z/m) = {expected:.3} rad/s² (⟨r⟩ = {:.5} m)",
        mean_radius(a, b)
    );
    // The platform patch's torsion radius is the continuum's ⟨r⟩ (its own unit test checks it
    // against a numerical integral); what this checks is the solve: the torsion row, its
    // bound μN from the vertices' normal rows, and the group's common step size.
    assert_abs_diff_eq!(alpha, expected, epsilon = 0.01 * expected);
    assert!(w.cuboid.vel.norm() < 1e-3, "a pure spin stays a spin");
}

#[test]
fn a_cuboid_tips_over_its_edge_iff_the_incline_exceeds_its_support() {
    // The scene's 120 × 24 × 16 mm stick on a platform tilted by φ about its long axis, friction
    // high enough that it cannot slide (μ = 2 > tan φ): it stays flat while its weight's line
    // passes inside the support, tan φ < b/h = 12 mm / 8 mm, and tips over the lower long edge
    // beyond it. The support is the face's whole width only if the contact reaches its edges.
    let half = Vector3::new(0.06, 0.012, 0.008);
    let critical = half.y / half.z;
    for ratio in [0.95_f64, 1.05] {
        let phi = (ratio * critical).atan();
        let g = G * Vector3::new(0.0, phi.sin(), -phi.cos());
        let mut w = World::new(
            vec![],
            cuboid(Vector3::new(0.0, 0.0, half.z), half),
            Some(0.0),
            g,
            contact(2.0, 0.8),
            1e-3,
            20,
        );
        for _ in 0..500 {
            w.step();
        }
        // Tilt of the cuboid's z axis from the platform's normal.
        let tilt = w.cuboid.rot.transform_vector(&Vector3::z()).z.acos();
        println!(
            "tan φ = {:.3} ({ratio} × b/h): tilt after 0.5 s {tilt:.2e} rad",
            phi.tan()
        );
        if ratio < 1.0 {
            assert!(
                tilt < 1e-3,
                "tan φ = {}: should stay flat, tilt {tilt}",
                phi.tan()
            );
        } else {
            assert!(tilt > 0.1, "tan φ = {}: should tip, tilt {tilt}", phi.tan());
        }
    }
}
