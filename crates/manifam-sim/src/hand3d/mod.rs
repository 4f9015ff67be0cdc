//! The 3-D tendon-driven soft hand of Sun, King and Pollard (2021), §4.2: foam fingers as
//! discrete Kirchhoff rods with tendons along their surface.
//!
//! - [`finger`]: one finger, a chain of rigid links with ball joints and axial slides, stiffness
//!   diag(EI, EI, GJ, EA)/ℓ, Kelvin–Voigt damping, linearly implicit steps.
//! - [`tendon`]: tendons through eyelets at an offset from the axis, anchored at the tip,
//!   pull-only, displacement-controlled.
//! - [`rig`]: a finger with its tendons stepped together (soft pull-only rows, projected
//!   Gauss–Seidel).
//! - [`platform`]: the cuboid's contact with the platform as one patch (its vertices and an
//!   ellipsoidal friction limit with a torsion radius).
//! - [`world`]: fingers, a rigid cuboid and a platform with Coulomb contact, one PGS solve.
//! - [`scene`]: the paper's scene: three fingers on a roof-shaped palm, nine tendons, the cuboid
//!   on its platform, and the ramped rollout of θ.
//! - [`mod@reference`]: the reference finger of the validation tests.

pub mod finger;
pub mod linalg;
pub mod platform;
pub mod rig;
pub mod scene;
pub mod tendon;
pub mod world;

/// Joints per finger in the hand. The chain converges to the extensible elastica as 1/N²; its
/// tip deflection at α = PL²/EI = 10 is 0.0030 L short at N = 12 and 0.0017 L at N = 16, which
/// the validation's ±0.002 L admits (measured in `tests/hand3d_rod.rs`).
pub const PRODUCTION_SEGMENTS: usize = 16;

/// The reference finger of the validation tests and its tendon line, with their reasons.
pub mod reference {
    use super::finger::FingerSpec;
    use super::tendon::TendonSpec;
    use nalgebra::{UnitQuaternion, Vector3};

    /// Length L = 80 mm: a finger of a hand-sized gripper, about the length of a human index
    /// finger's two distal phalanges.
    pub const LENGTH: f64 = 0.08;
    /// Radius R = 10 mm: a 20 mm foam cylinder, slender enough (L/R = 8) for rod theory.
    pub const RADIUS: f64 = 0.010;
    /// Young's modulus E = 0.15 MPa: soft polyurethane foam lies at 0.05–0.2 MPa.
    pub const YOUNG: f64 = 0.15e6;
    /// Poisson ratio ν = 0.3, typical of open-cell polyurethane foam (0.25–0.35).
    pub const POISSON: f64 = 0.3;
    /// Density ρ = 60 kg/m³: the dense end of polyurethane foam (30–60 kg/m³).
    pub const DENSITY: f64 = 60.0;
    /// Kelvin–Voigt retardation time τ_v = 2 ms: polyurethane foam's loss factor η ≈ 0.2–0.3
    /// near the first bending mode (ω₁ ≈ 137 rad/s), τ_v = η/ω₁.
    pub const DAMPING_TIME: f64 = 2e-3;
    /// Tendon offset r = 9 mm: a line in a channel 1 mm under the surface.
    pub const TENDON_OFFSET: f64 = 0.009;
    /// Line stiffness E_t A_t = 10 kN: a 0.4 mm braided UHMWPE (Dyneema) line, E ≈ 100 GPa on
    /// ≈ 0.1 mm² of fibre; it stretches 0.1 % of the tendon's throw at the tensions used here.
    pub const LINE_EA: f64 = 1.0e4;
    /// Line damping (N·s/m): 1 ms of the line's stiffness over an 80 mm line, the retardation
    /// of polymer fibre; it only damps the stiff line mode.
    pub const LINE_DAMPING: f64 = LINE_EA / LENGTH * 1e-3;

    /// The reference finger with N joints, based at `base` with axis along `rot`'s z.
    pub fn finger(segments: usize, base: Vector3<f64>, rot: UnitQuaternion<f64>) -> FingerSpec {
        FingerSpec {
            base,
            base_rotation: rot,
            length: LENGTH,
            radius: RADIUS,
            segments,
            young: YOUNG,
            poisson: POISSON,
            density: DENSITY,
            damping_time: DAMPING_TIME,
        }
    }

    /// A tendon of the reference finger at angle β in the section.
    pub fn tendon(angle: f64) -> TendonSpec {
        TendonSpec {
            angle,
            offset: TENDON_OFFSET,
            line_ea: LINE_EA,
            line_damping: LINE_DAMPING,
        }
    }
}
