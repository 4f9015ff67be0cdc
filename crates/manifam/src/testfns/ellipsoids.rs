//! Unions of disjoint anisotropic ellipsoids with loose dimensions.
//!
//! Mode i succeeds where θ restricted to its constrained dimensions S lies in a rotated
//! ellipsoid, ‖diag(a)⁻¹ Rᵀ (θ_S − c)‖² ≤ 1, and every other coordinate lies in a box
//! [loⱼ, hiⱼ]. Its volume is exact, V_{|S|} · Π aᵢ · Π (hiⱼ − loⱼ), because each ellipsoid lies
//! inside the cube and the modes are disjoint (both checked on construction).

use super::{unit_ball_volume, KnownAnswer};
use crate::evaluator::{Evaluator, Outcome};
use crate::space::ParamSpace;
use crate::task::Task;
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;
use rand_distr::StandardNormal;

/// One mode: a rotated ellipsoid in the dimensions `dims` times a box in all others.
#[derive(Debug, Clone, PartialEq)]
pub struct EllipsoidMode {
    /// The constrained dimensions S.
    pub dims: Vec<usize>,
    /// Centre in S.
    pub centre: DVector<f64>,
    /// Rotation R (|S| × |S|, orthogonal): column i is the direction of semi-axis i.
    pub rotation: DMatrix<f64>,
    /// Semi-axes a.
    pub axes: DVector<f64>,
    /// Box lower bounds, all d (entries in S are ignored).
    pub lower: Vec<f64>,
    /// Box upper bounds, all d (entries in S are ignored).
    pub upper: Vec<f64>,
}

impl EllipsoidMode {
    fn contains(&self, theta: &[f64]) -> bool {
        for j in 0..theta.len() {
            if !self.dims.contains(&j) && (theta[j] < self.lower[j] || theta[j] > self.upper[j]) {
                return false;
            }
        }
        let n = self.dims.len();
        let mut q = 0.0;
        for i in 0..n {
            // yᵢ = (Rᵀ (θ_S − c))ᵢ
            let mut y = 0.0;
            for (r, &j) in self.dims.iter().enumerate() {
                y += self.rotation[(r, i)] * (theta[j] - self.centre[r]);
            }
            q += (y / self.axes[i]).powi(2);
        }
        q <= 1.0
    }

    fn volume(&self, d: usize) -> f64 {
        let boxes: f64 = (0..d)
            .filter(|j| !self.dims.contains(j))
            .map(|j| self.upper[j] - self.lower[j])
            .product();
        unit_ball_volume(self.dims.len()) * self.axes.iter().product::<f64>() * boxes
    }

    /// Axis-aligned bounding box, all d dimensions.
    fn bounding_box(&self, d: usize) -> (Vec<f64>, Vec<f64>) {
        let (mut lo, mut hi) = (self.lower.clone(), self.upper.clone());
        for (r, &j) in self.dims.iter().enumerate() {
            let half = (0..self.dims.len())
                .map(|i| (self.rotation[(r, i)] * self.axes[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            lo[j] = self.centre[r] - half;
            hi[j] = self.centre[r] + half;
        }
        lo.truncate(d);
        hi.truncate(d);
        (lo, hi)
    }

    /// Support function of the ellipsoid in S: h(u) = max over the ellipsoid of uᵀ(θ_S − c).
    fn support(&self, u: &DVector<f64>) -> f64 {
        let v = self.rotation.transpose() * u;
        v.iter()
            .zip(self.axes.iter())
            .map(|(v, a)| (v * a).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// Whether the hyperplane normal to the centre difference separates the two ellipsoids
    /// (both constrained in the same dimensions).
    fn separated_from(&self, other: &EllipsoidMode) -> bool {
        if self.dims != other.dims {
            return false;
        }
        let diff = &other.centre - &self.centre;
        let u = &diff / diff.norm();
        self.support(&u) + other.support(&(-&u)) < diff.norm()
    }

    fn sample(&self, theta: &mut [f64], rng: &mut crate::rng::Rng) {
        for j in 0..theta.len() {
            if !self.dims.contains(&j) {
                theta[j] = self.lower[j] + rng.random::<f64>() * (self.upper[j] - self.lower[j]);
            }
        }
        // Uniform in the unit ball: a normal direction, radius u^(1/n).
        let n = self.dims.len();
        let x: Vec<f64> = (0..n)
            .map(|_| rng.sample::<f64, _>(StandardNormal))
            .collect();
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let radius = rng.random::<f64>().powf(1.0 / n as f64);
        for (r, &j) in self.dims.iter().enumerate() {
            let mut v = self.centre[r];
            for i in 0..n {
                v += self.rotation[(r, i)] * self.axes[i] * x[i] / norm * radius;
            }
            theta[j] = v;
        }
    }
}

/// A union of disjoint [`EllipsoidMode`]s in the unit cube.
#[derive(Debug, Clone)]
pub struct EllipsoidUnion {
    name: String,
    description: String,
    space: ParamSpace,
    modes: Vec<EllipsoidMode>,
    volumes: Vec<f64>,
}

impl EllipsoidUnion {
    /// Checks that every ellipsoid lies inside the unit cube, every box inside [0, 1], and that
    /// the modes' bounding boxes are pairwise disjoint. Panics otherwise (a construction bug).
    pub fn new(name: &str, description: &str, d: usize, modes: Vec<EllipsoidMode>) -> Self {
        let boxes: Vec<_> = modes.iter().map(|m| m.bounding_box(d)).collect();
        for (i, (lo, hi)) in boxes.iter().enumerate() {
            assert!(
                lo.iter().all(|&v| v >= 0.0) && hi.iter().all(|&v| v <= 1.0),
                "{name}: mode {i} leaves the unit cube"
            );
            let rtr = modes[i].rotation.transpose() * &modes[i].rotation;
            assert!(
                (rtr - DMatrix::identity(modes[i].dims.len(), modes[i].dims.len())).amax() < 1e-12,
                "{name}: rotation {i}"
            );
            for (k, (lo2, hi2)) in boxes.iter().enumerate().take(i) {
                let separated = (0..d).any(|j| hi[j] < lo2[j] || hi2[j] < lo[j])
                    || modes[i].separated_from(&modes[k]);
                assert!(separated, "{name}: modes {k} and {i} may overlap");
            }
        }
        let volumes = modes.iter().map(|m| m.volume(d)).collect();
        EllipsoidUnion {
            name: name.into(),
            description: description.into(),
            space: ParamSpace::unit(d).expect("d > 0"),
            modes,
            volumes,
        }
    }

    /// The modes.
    pub fn modes(&self) -> &[EllipsoidMode] {
        &self.modes
    }
}

impl Evaluator for EllipsoidUnion {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        match self.true_mode(theta) {
            Some(_) => Outcome::success(),
            None => Outcome::failure("outside"),
        }
    }
}

impl Task for EllipsoidUnion {
    fn name(&self) -> &str {
        &self.name
    }
    fn description(&self) -> &str {
        &self.description
    }
    fn space(&self) -> &ParamSpace {
        &self.space
    }
    fn slice_dims(&self) -> (usize, usize) {
        (self.modes[0].dims[0], self.modes[0].dims[1])
    }
}

impl KnownAnswer for EllipsoidUnion {
    fn true_mode(&self, theta: &[f64]) -> Option<usize> {
        assert_eq!(
            theta.len(),
            self.space.dim(),
            "theta has the wrong dimension"
        );
        self.modes.iter().position(|m| m.contains(theta))
    }
    fn n_modes(&self) -> usize {
        self.modes.len()
    }
    fn success_volume_fraction(&self) -> f64 {
        self.volumes.iter().sum()
    }
    fn mode_shares(&self) -> Vec<f64> {
        let total: f64 = self.volumes.iter().sum();
        self.volumes.iter().map(|v| v / total).collect()
    }
    fn sample_region(&self, n: usize, rng: &mut crate::rng::Rng) -> DMatrix<f64> {
        let d = self.space.dim();
        let shares = self.mode_shares();
        let mut out = DMatrix::zeros(n, d);
        let mut theta = vec![0.0; d];
        for i in 0..n {
            let u: f64 = rng.random();
            let mut acc = 0.0;
            let mut mode = shares.len() - 1;
            for (m, s) in shares.iter().enumerate() {
                acc += s;
                if u < acc {
                    mode = m;
                    break;
                }
            }
            self.modes[mode].sample(&mut theta, rng);
            for j in 0..d {
                out[(i, j)] = theta[j];
            }
        }
        out
    }
}

/// A rotation of ℝ⁴ mixing every axis: Givens rotations in the planes (0,1), (2,3), (1,2).
fn rotation4(a: f64, b: f64, c: f64) -> DMatrix<f64> {
    let givens = |i: usize, j: usize, t: f64| {
        let mut g = DMatrix::identity(4, 4);
        g[(i, i)] = t.cos();
        g[(j, j)] = t.cos();
        g[(i, j)] = -t.sin();
        g[(j, i)] = t.sin();
        g
    };
    givens(1, 2, c) * givens(2, 3, b) * givens(0, 1, a)
}

/// Three modes with volume shares `shares`, constrained in dimensions 0–3 and boxed elsewhere.
fn three_modes(
    d: usize,
    shares: [f64; 3],
    loose: &dyn Fn(usize, usize) -> (f64, f64),
) -> Vec<EllipsoidMode> {
    let base = [0.27, 0.18, 0.14, 0.12];
    let centres = [
        [0.29, 0.30, 0.50, 0.50],
        [0.76, 0.30, 0.50, 0.48],
        [0.50, 0.80, 0.52, 0.50],
    ];
    let angles = [(0.6, -0.4, 0.35), (-0.5, 0.3, 0.6), (0.9, 0.5, -0.3)];
    (0..3)
        .map(|i| {
            let (lower, upper): (Vec<f64>, Vec<f64>) = (0..d)
                .map(|j| if j < 4 { (0.0, 1.0) } else { loose(i, j) })
                .unzip();
            // The same box volume for every mode, so axis scales set the shares exactly.
            let box0: f64 = (4..d).map(|j| loose(0, j)).map(|(l, u)| u - l).product();
            let boxi: f64 = (4..d).map(|j| upper[j] - lower[j]).product();
            let scale = (shares[i] / shares[0] * box0 / boxi).powf(0.25);
            EllipsoidMode {
                dims: vec![0, 1, 2, 3],
                centre: DVector::from_column_slice(&centres[i]),
                rotation: rotation4(angles[i].0, angles[i].1, angles[i].2),
                axes: DVector::from_iterator(4, base.iter().map(|a| a * scale)),
                lower,
                upper,
            }
        })
        .collect()
}

/// `ellipsoids16`: three rotated 4-D ellipsoids (volume shares 62 %, 30 %, 8 %) in d = 16, each
/// times a box over the 12 loose dimensions whose position and width differ by mode; success
/// fraction ≈ 0.18 %.
pub fn ellipsoids16() -> EllipsoidUnion {
    let loose = |mode: usize, j: usize| {
        // Widths 0.95 … 0.8, shifted per mode, so the loose dimensions differ in spread.
        let w = 0.95 - 0.15 * ((j - 4) as f64 / 11.0);
        let shift = 0.005 + [0.0, 1.0, 0.5][mode] * (0.99 - w);
        (shift, shift + w)
    };
    EllipsoidUnion::new(
        "ellipsoids16",
        "three disjoint rotated ellipsoids (62/30/8 % of the volume) with 12 loose dimensions, d = 16",
        16,
        three_modes(16, [0.62, 0.30, 0.08], &loose),
    )
}

/// `regions12`: three separate regions holding 78 %, 18 % and 4 % of the success volume in
/// d = 12 (rotated 4-D ellipsoids times boxes over 8 loose dimensions); success fraction ≈ 0.12 %.
pub fn regions12() -> EllipsoidUnion {
    let loose = |mode: usize, j: usize| {
        let w = 0.9 - 0.1 * ((j - 4) as f64 / 7.0);
        let lo = [0.04, 0.08, 0.02][mode];
        (lo, lo + w)
    };
    EllipsoidUnion::new(
        "regions12",
        "three separate regions holding 78/18/4 % of the success volume, d = 12",
        12,
        three_modes(12, [0.78, 0.18, 0.04], &loose),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn shares_are_as_named() {
        let e = ellipsoids16();
        let s = e.mode_shares();
        assert_relative_eq!(s[0], 0.62, epsilon = 1e-12);
        assert_relative_eq!(s[2], 0.08, epsilon = 1e-12);
        let r = regions12().mode_shares();
        assert_relative_eq!(r[1], 0.18, epsilon = 1e-12);
        assert_relative_eq!(r[2], 0.04, epsilon = 1e-12);
    }

    #[test]
    fn centres_succeed_and_corners_fail() {
        let e = ellipsoids16();
        for (i, m) in e.modes().iter().enumerate() {
            let mut theta: Vec<f64> = (0..16).map(|j| 0.5 * (m.lower[j] + m.upper[j])).collect();
            for (r, &j) in m.dims.iter().enumerate() {
                theta[j] = m.centre[r];
            }
            assert_eq!(e.true_mode(&theta), Some(i));
            assert!(e.evaluate(&theta).success);
        }
        assert_eq!(e.true_mode(&[0.0; 16]), None);
        assert_eq!(e.evaluate(&[1.0; 16]).label.as_deref(), Some("outside"));
    }
}
