//! A curved success region: a ring in (θ₀, θ₁) whose band in θ₄ bends with the angle.
//!
//! With φ the angle of (θ₀ − ½, θ₁ − ½) and ρ its radius, θ succeeds when
//! |ρ − R| ≤ w, |θ₄ − (½ + b·sin φ)| ≤ h, θ₂, θ₃ ∈ [0.1, 0.9] and θ₅ ∈ [0.3, 0.7]. For each
//! (θ₀, θ₁) the θ₄ band has the same width, so the volume is exactly
//! π((R + w)² − (R − w)²) · 2h · 0.8² · 0.4. The modes are six equal 60° sectors of the ring
//! (sector 0 starts at φ = 0), so a model that covers the whole ring gives each about 1/6.

use super::KnownAnswer;
use crate::evaluator::{Evaluator, Outcome};
use crate::space::ParamSpace;
use crate::task::Task;
use nalgebra::DMatrix;
use rand::Rng as _;
use std::f64::consts::PI;

/// The ring task; see the module documentation.
#[derive(Debug, Clone)]
pub struct Ring {
    space: ParamSpace,
    radius: f64,
    half_width: f64,
    bend: f64,
    band: f64,
    sectors: usize,
}

/// `ring6`: R = 0.3, w = 0.04, b = 0.25, h = 0.08 in d = 6, six sectors; success fraction ≈ 0.62 %.
pub fn ring6() -> Ring {
    Ring {
        space: ParamSpace::unit(6).expect("d > 0"),
        radius: 0.3,
        half_width: 0.04,
        bend: 0.25,
        band: 0.08,
        sectors: 6,
    }
}

impl Ring {
    fn angle(theta: &[f64]) -> f64 {
        (theta[1] - 0.5).atan2(theta[0] - 0.5).rem_euclid(2.0 * PI)
    }
}

impl Evaluator for Ring {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        match self.true_mode(theta) {
            Some(_) => Outcome::success(),
            None => Outcome::failure("outside"),
        }
    }
}

impl Task for Ring {
    fn name(&self) -> &str {
        "ring6"
    }
    fn description(&self) -> &str {
        "a ring in (theta0, theta1) whose theta4 band bends with the angle, d = 6"
    }
    fn space(&self) -> &ParamSpace {
        &self.space
    }
}

impl KnownAnswer for Ring {
    fn true_mode(&self, theta: &[f64]) -> Option<usize> {
        assert_eq!(theta.len(), 6, "theta has the wrong dimension");
        let rho = ((theta[0] - 0.5).powi(2) + (theta[1] - 0.5).powi(2)).sqrt();
        let phi = Ring::angle(theta);
        let ok = (rho - self.radius).abs() <= self.half_width
            && (theta[4] - (0.5 + self.bend * phi.sin())).abs() <= self.band
            && (0.1..=0.9).contains(&theta[2])
            && (0.1..=0.9).contains(&theta[3])
            && (0.3..=0.7).contains(&theta[5]);
        ok.then(|| ((phi / (2.0 * PI) * self.sectors as f64) as usize).min(self.sectors - 1))
    }
    fn n_modes(&self) -> usize {
        self.sectors
    }
    fn success_volume_fraction(&self) -> f64 {
        let (r1, r2) = (self.radius - self.half_width, self.radius + self.half_width);
        PI * (r2 * r2 - r1 * r1) * 2.0 * self.band * 0.8 * 0.8 * 0.4
    }
    fn mode_shares(&self) -> Vec<f64> {
        vec![1.0 / self.sectors as f64; self.sectors]
    }
    fn sample_region(&self, n: usize, rng: &mut crate::rng::Rng) -> DMatrix<f64> {
        let (r1, r2) = (self.radius - self.half_width, self.radius + self.half_width);
        let mut out = DMatrix::zeros(n, 6);
        for i in 0..n {
            // Uniform in the annulus: ρ² uniform on [r1², r2²].
            let rho = (r1 * r1 + rng.random::<f64>() * (r2 * r2 - r1 * r1)).sqrt();
            let phi = rng.random::<f64>() * 2.0 * PI;
            out[(i, 0)] = 0.5 + rho * phi.cos();
            out[(i, 1)] = 0.5 + rho * phi.sin();
            out[(i, 2)] = 0.1 + 0.8 * rng.random::<f64>();
            out[(i, 3)] = 0.1 + 0.8 * rng.random::<f64>();
            out[(i, 4)] =
                0.5 + self.bend * phi.sin() + self.band * (2.0 * rng.random::<f64>() - 1.0);
            out[(i, 5)] = 0.3 + 0.4 * rng.random::<f64>();
        }
        out
    }
}
