//! Tendons on a 3-D finger: lines running along the finger surface through an eyelet on every
//! link, anchored at the tip, that only pull.
//!
//! # Geometry
//! A tendon sits at a fixed offset ρ = r (cos β, sin β) in the section (the base frame's x–y
//! plane, angle β from its x axis). Between consecutive eyelets it follows its channel in the
//! foam, so over piece j of the rod (constant curvature φⱼ/ℓ, stretch sⱼ) its length is the
//! Kirchhoff fibre length
//!
//! ℓ_t,j = |(ℓ + sⱼ) e_z + φⱼ × ρ|,
//!
//! the discrete form of Rucker and Webster's (2011) tendon length for a straight routing: it is
//! exactly linear in bending and stretch (a tendon at offset r on a rod bent to curvature κ
//! shortens by rκ per unit length) and becomes helical under twist. The tendon's generalised
//! force −T ∂L/∂u is the sum of the forces it exerts at every eyelet and along its channel. A
//! straight chord between eyelets at the link centres would instead pass (ℓ/2) sin(φ/2) further
//! from each joint than r, a moment-arm error of about ℓφ/(4r): by that geometry 1.4 % at N = 16
//! for the reference finger bent to π/2, converging as 1/N².
//!
//! # Actuation
//! Displacement control, as SOFA's cable actuator: the motor shortens the tendon's free length by
//! a. The line is a stiff spring of stiffness k_t = E_t A_t / L₀ that only pulls:
//! T = k_t · max(0, L(q) − (L₀ − a)). In the solver it is a soft one-sided row, implicit in the
//! step (see [`super::rig`]).

use super::finger::Finger;
use nalgebra::{Vector2, Vector3};

/// Physical description of one tendon, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TendonSpec {
    /// Angle β of the tendon in the section, from the base frame's x axis (rad).
    pub angle: f64,
    /// Distance r of the tendon from the finger axis (m).
    pub offset: f64,
    /// Axial stiffness of the line E_t·A_t (N).
    pub line_ea: f64,
    /// Damping of the line's stretch (N·s/m).
    pub line_damping: f64,
}

/// A tendon with its rest length and command.
#[derive(Debug, Clone, PartialEq)]
pub struct Tendon {
    /// The tendon's physical description.
    pub spec: TendonSpec,
    /// Length along the straight rest finger (m).
    pub rest_length: f64,
    /// Commanded shortening a of the free length (m); negative values let out line.
    pub shortening: f64,
    /// Tension of the last step (N).
    pub tension: f64,
}

impl Tendon {
    /// A tendon on `finger` (its length measured in the current shape, expected straight).
    pub fn new(spec: TendonSpec, finger: &Finger) -> Self {
        let mut t = Tendon {
            spec,
            rest_length: 0.0,
            shortening: 0.0,
            tension: 0.0,
        };
        t.rest_length = t.length(finger);
        t
    }

    /// Offset ρ in the section (m).
    pub fn offset(&self) -> Vector3<f64> {
        let (s, c) = self.spec.angle.sin_cos();
        Vector3::new(c, s, 0.0) * self.spec.offset
    }

    /// Line stiffness k_t = E_t A_t / L₀ (N/m).
    pub fn stiffness(&self) -> f64 {
        self.spec.line_ea / self.rest_length
    }

    fn piece(f: &Finger, rho: &Vector3<f64>, j: usize) -> Vector3<f64> {
        Vector3::z() * (f.piece_length() + f.slide[j]) + f.phi[j].cross(rho)
    }

    /// Length L(q) of the tendon along the finger (m), valid after [`Finger::kinematics`].
    pub fn length(&self, f: &Finger) -> f64 {
        let rho = self.offset();
        (0..f.segments())
            .map(|j| Self::piece(f, &rho, j).norm())
            .sum()
    }

    /// The length's rate row ∂L/∂u (one entry per unknown of `f`), written into `out`; valid
    /// after [`Finger::kinematics`].
    pub fn jacobian(&self, f: &Finger, out: &mut [f64]) {
        let rho = self.offset();
        for j in 0..f.segments() {
            let v = Self::piece(f, &rho, j);
            let e = v / v.norm();
            let g = f.jlt[j] * rho.cross(&e);
            out[4 * j] = g.x;
            out[4 * j + 1] = g.y;
            out[4 * j + 2] = g.z;
            out[4 * j + 3] = e.z;
        }
    }

    /// Eyelet positions for drawing: the base, the centre of every link but the last, the tip.
    pub fn eyelets<'a>(&'a self, f: &'a Finger) -> impl Iterator<Item = Vector3<f64>> + 'a {
        let rho = self.offset();
        let n = f.segments();
        std::iter::once(f.base() + f.base_frame() * rho)
            .chain((0..n - 1).map(move |i| f.com[i] + f.frame[i] * rho))
            .chain(std::iter::once(f.tip() + f.tip_frame() * rho))
    }

    /// The tendon's angle in the section as a 2-D unit vector.
    pub fn direction(&self) -> Vector2<f64> {
        let (s, c) = self.spec.angle.sin_cos();
        Vector2::new(c, s)
    }
}
