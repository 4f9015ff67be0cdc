//! Full-dimensional success regions in rotated frames: every direction of Ω has real width and
//! no axis is special.
//!
//! A region is a union of disjoint pieces. Piece i has a centre cᵢ and a rotation Rᵢ (d × d,
//! orthogonal, drawn once from a fixed seed); θ lies in it when its local coordinates
//! y = Rᵢᵀ(θ − cᵢ) lie in the piece's shape:
//!
//! - a ball of radius ρ in y₀ … y_{n−1} times a slab |yⱼ| ≤ hⱼ in the others,
//! - an ellipsoid Σⱼ (yⱼ / aⱼ)² ≤ 1 (a basin of the sublevel set minᵢ qᵢ(θ) ≤ 1 of quadratics),
//! - an annulus ρ₁ ≤ ‖(y₀, y₁)‖ ≤ ρ₂ times a slab in the others, whose modes are equal angular
//!   sectors of the annulus.
//!
//! Volumes are closed forms. Ω is the axis-aligned bounding box of the pieces widened by a fixed
//! margin on every side, so every piece lies inside Ω; disjointness is checked on construction
//! with the pieces' support functions.

use super::{unit_ball_volume, KnownAnswer};
use crate::evaluator::{Evaluator, Outcome};
use crate::rng::from_seed;
use crate::space::ParamSpace;
use crate::task::Task;
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// The local shape of one piece (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A ball of `radius` in the first `ball_dims` local coordinates times the slab
    /// |yⱼ| ≤ `half_widths[j − ball_dims]` in the others.
    BallSlab {
        /// Dimensions of the ball.
        ball_dims: usize,
        /// Its radius.
        radius: f64,
        /// Half-widths of the slab, one per remaining coordinate.
        half_widths: Vec<f64>,
    },
    /// The ellipsoid Σⱼ (yⱼ / aⱼ)² ≤ 1.
    Ellipsoid {
        /// Semi-axes a, one per coordinate.
        axes: Vec<f64>,
    },
    /// The annulus `inner` ≤ ‖(y₀, y₁)‖ ≤ `outer` times a slab in y₂ …; `sectors` equal modes.
    AnnulusSlab {
        /// Inner radius.
        inner: f64,
        /// Outer radius.
        outer: f64,
        /// Half-widths of the slab in y₂, y₃, ….
        half_widths: Vec<f64>,
        /// Number of equal angular sectors, each a mode.
        sectors: usize,
    },
}

impl Shape {
    fn modes(&self) -> usize {
        match self {
            Shape::AnnulusSlab { sectors, .. } => *sectors,
            _ => 1,
        }
    }

    fn volume(&self) -> f64 {
        match self {
            Shape::BallSlab {
                ball_dims,
                radius,
                half_widths,
            } => {
                unit_ball_volume(*ball_dims)
                    * radius.powi(*ball_dims as i32)
                    * half_widths.iter().map(|h| 2.0 * h).product::<f64>()
            }
            Shape::Ellipsoid { axes } => {
                unit_ball_volume(axes.len()) * axes.iter().product::<f64>()
            }
            Shape::AnnulusSlab {
                inner,
                outer,
                half_widths,
                ..
            } => {
                PI * (outer * outer - inner * inner)
                    * half_widths.iter().map(|h| 2.0 * h).product::<f64>()
            }
        }
    }

    /// The local mode of y (0 unless the shape has sectors), `None` outside.
    fn mode_of(&self, y: &[f64]) -> Option<usize> {
        let slab =
            |from: usize, half: &[f64]| y[from..].iter().zip(half).all(|(v, h)| v.abs() <= *h);
        match self {
            Shape::BallSlab {
                ball_dims,
                radius,
                half_widths,
            } => {
                let r2: f64 = y[..*ball_dims].iter().map(|v| v * v).sum();
                (r2 <= radius * radius && slab(*ball_dims, half_widths)).then_some(0)
            }
            Shape::Ellipsoid { axes } => {
                let q: f64 = y.iter().zip(axes).map(|(v, a)| (v / a).powi(2)).sum();
                (q <= 1.0).then_some(0)
            }
            Shape::AnnulusSlab {
                inner,
                outer,
                half_widths,
                sectors,
            } => {
                let rho = (y[0] * y[0] + y[1] * y[1]).sqrt();
                if rho < *inner || rho > *outer || !slab(2, half_widths) {
                    return None;
                }
                let phi = y[1].atan2(y[0]).rem_euclid(2.0 * PI);
                Some(((phi / (2.0 * PI) * *sectors as f64) as usize).min(sectors - 1))
            }
        }
    }

    /// Support function h(u) = max over the shape of uᵀy (the shapes are symmetric about 0).
    fn support(&self, u: &[f64]) -> f64 {
        let slab = |from: usize, half: &[f64]| -> f64 {
            u[from..].iter().zip(half).map(|(v, h)| v.abs() * h).sum()
        };
        match self {
            Shape::BallSlab {
                ball_dims,
                radius,
                half_widths,
            } => {
                radius * u[..*ball_dims].iter().map(|v| v * v).sum::<f64>().sqrt()
                    + slab(*ball_dims, half_widths)
            }
            Shape::Ellipsoid { axes } => u
                .iter()
                .zip(axes)
                .map(|(v, a)| (v * a).powi(2))
                .sum::<f64>()
                .sqrt(),
            Shape::AnnulusSlab {
                outer, half_widths, ..
            } => outer * (u[0] * u[0] + u[1] * u[1]).sqrt() + slab(2, half_widths),
        }
    }

    /// One point uniform in the shape.
    fn sample(&self, d: usize, rng: &mut crate::rng::Rng) -> Vec<f64> {
        let mut y = vec![0.0; d];
        let ball = |n: usize, rng: &mut crate::rng::Rng, out: &mut [f64]| {
            // Uniform in the unit n-ball: a uniform direction, radius U^{1/n}.
            let mut norm = 0.0;
            for v in out[..n].iter_mut() {
                *v = rng.sample::<f64, _>(StandardNormal);
                norm += *v * *v;
            }
            let radius = rng.random::<f64>().powf(1.0 / n as f64) / norm.sqrt();
            for v in out[..n].iter_mut() {
                *v *= radius;
            }
        };
        let slab = |from: usize, half: &[f64], rng: &mut crate::rng::Rng, out: &mut [f64]| {
            for (v, h) in out[from..].iter_mut().zip(half) {
                *v = h * (2.0 * rng.random::<f64>() - 1.0);
            }
        };
        match self {
            Shape::BallSlab {
                ball_dims,
                radius,
                half_widths,
            } => {
                ball(*ball_dims, rng, &mut y);
                for v in y[..*ball_dims].iter_mut() {
                    *v *= radius;
                }
                slab(*ball_dims, half_widths, rng, &mut y);
            }
            Shape::Ellipsoid { axes } => {
                ball(d, rng, &mut y);
                for (v, a) in y.iter_mut().zip(axes) {
                    *v *= a;
                }
            }
            Shape::AnnulusSlab {
                inner,
                outer,
                half_widths,
                ..
            } => {
                let rho =
                    (inner * inner + rng.random::<f64>() * (outer * outer - inner * inner)).sqrt();
                let phi = rng.random::<f64>() * 2.0 * PI;
                y[0] = rho * phi.cos();
                y[1] = rho * phi.sin();
                slab(2, half_widths, rng, &mut y);
            }
        }
        y
    }
}

/// One piece: a shape in the frame θ = centre + rotation · y.
#[derive(Debug, Clone, PartialEq)]
pub struct Piece {
    /// Centre c (length d).
    pub centre: DVector<f64>,
    /// Rotation R (d × d, orthogonal): column j is local axis j.
    pub rotation: DMatrix<f64>,
    /// The local shape.
    pub shape: Shape,
}

impl Piece {
    fn local(&self, theta: &[f64]) -> Vec<f64> {
        let d = theta.len();
        (0..d)
            .map(|j| {
                (0..d)
                    .map(|i| self.rotation[(i, j)] * (theta[i] - self.centre[i]))
                    .sum()
            })
            .collect()
    }

    /// Half-width of the piece along the unit direction v (in θ).
    fn extent(&self, v: &[f64]) -> f64 {
        let d = v.len();
        let u: Vec<f64> = (0..d)
            .map(|j| (0..d).map(|i| self.rotation[(i, j)] * v[i]).sum())
            .collect();
        self.shape.support(&u)
    }
}

/// A union of disjoint rotated pieces; see the module documentation.
#[derive(Debug, Clone)]
pub struct RotatedUnion {
    name: String,
    description: String,
    space: ParamSpace,
    pieces: Vec<Piece>,
}

/// A random d × d rotation (QR of a Gaussian matrix, signs fixed so it is unique).
pub fn random_rotation(d: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = from_seed(seed);
    let a = DMatrix::from_fn(d, d, |_, _| rng.sample::<f64, _>(StandardNormal));
    let qr = a.qr();
    let (mut q, r) = (qr.q(), qr.r());
    for j in 0..d {
        if r[(j, j)] < 0.0 {
            let mut col = q.column_mut(j);
            col *= -1.0;
        }
    }
    q
}

/// A rotation that mixes every coordinate with its neighbours: Givens rotations by angles in
/// [25°, 50°] in the planes (0, 1), (2, 3), …, then (1, 2), (3, 4), …, (d − 1, 0). Every axis
/// is tilted, yet a slab keeps a fair share of its bounding box (a fully random rotation in 8–10
/// dimensions leaves ≈ 10⁻⁵ of the box to the region, which stratified sampling cannot find).
pub fn mixing_rotation(d: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = from_seed(seed);
    let mut q = DMatrix::<f64>::identity(d, d);
    for start in [0usize, 1] {
        let mut i = start;
        while i + 1 < d + start && (start == 1 || i + 1 < d) {
            let (a, b) = (i % d, (i + 1) % d);
            let angle = (25.0 + 25.0 * rng.random::<f64>()).to_radians();
            let (c, s) = (angle.cos(), angle.sin());
            for r in 0..d {
                let (x, y) = (q[(r, a)], q[(r, b)]);
                q[(r, a)] = c * x - s * y;
                q[(r, b)] = s * x + c * y;
            }
            i += 2;
        }
    }
    q
}

impl RotatedUnion {
    /// The union of `pieces` in an Ω that is their bounding box widened by `margin` times its
    /// width on every side. Panics if two pieces may overlap (support functions along the line
    /// between their centres).
    pub fn new(name: &str, description: &str, pieces: Vec<Piece>, margin: f64) -> Self {
        let d = pieces[0].centre.len();
        for (a, pa) in pieces.iter().enumerate() {
            for pb in &pieces[a + 1..] {
                let diff = &pb.centre - &pa.centre;
                let gap = diff.norm();
                let v: Vec<f64> = (diff / gap).iter().copied().collect();
                assert!(
                    pa.extent(&v) + pb.extent(&v) < gap,
                    "{name}: pieces may overlap"
                );
            }
        }
        let (mut lower, mut upper) = (vec![f64::INFINITY; d], vec![f64::NEG_INFINITY; d]);
        for p in &pieces {
            for j in 0..d {
                let mut e = vec![0.0; d];
                e[j] = 1.0;
                let h = p.extent(&e);
                lower[j] = lower[j].min(p.centre[j] - h);
                upper[j] = upper[j].max(p.centre[j] + h);
            }
        }
        for j in 0..d {
            let w = upper[j] - lower[j];
            lower[j] -= margin * w;
            upper[j] += margin * w;
        }
        RotatedUnion {
            name: name.into(),
            description: description.into(),
            space: ParamSpace::new(lower, upper, None).expect("bounding box is valid"),
            pieces,
        }
    }

    /// The pieces.
    pub fn pieces(&self) -> &[Piece] {
        &self.pieces
    }

    fn piece_volumes(&self) -> Vec<f64> {
        self.pieces.iter().map(|p| p.shape.volume()).collect()
    }
}

impl Evaluator for RotatedUnion {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        match self.true_mode(theta) {
            Some(_) => Outcome::success(),
            None => Outcome::failure("outside"),
        }
    }
}

impl Task for RotatedUnion {
    fn name(&self) -> &str {
        &self.name
    }
    fn description(&self) -> &str {
        &self.description
    }
    fn space(&self) -> &ParamSpace {
        &self.space
    }
}

impl KnownAnswer for RotatedUnion {
    fn true_mode(&self, theta: &[f64]) -> Option<usize> {
        assert_eq!(
            theta.len(),
            self.space.dim(),
            "theta has the wrong dimension"
        );
        let mut offset = 0;
        for p in &self.pieces {
            if let Some(m) = p.shape.mode_of(&p.local(theta)) {
                return Some(offset + m);
            }
            offset += p.shape.modes();
        }
        None
    }
    fn n_modes(&self) -> usize {
        self.pieces.iter().map(|p| p.shape.modes()).sum()
    }
    fn success_volume_fraction(&self) -> f64 {
        self.piece_volumes().iter().sum::<f64>() / self.space.volume()
    }
    fn mode_shares(&self) -> Vec<f64> {
        let v = self.piece_volumes();
        let total: f64 = v.iter().sum();
        self.pieces
            .iter()
            .zip(&v)
            .flat_map(|(p, vi)| {
                let n = p.shape.modes();
                std::iter::repeat_n(vi / total / n as f64, n)
            })
            .collect()
    }
    fn sample_region(&self, n: usize, rng: &mut crate::rng::Rng) -> DMatrix<f64> {
        let d = self.space.dim();
        let v = self.piece_volumes();
        let total: f64 = v.iter().sum();
        let mut out = DMatrix::zeros(n, d);
        for i in 0..n {
            let mut u = rng.random::<f64>() * total;
            let mut pick = v.len() - 1;
            for (j, vj) in v.iter().enumerate() {
                if u < *vj {
                    pick = j;
                    break;
                }
                u -= vj;
            }
            let p = &self.pieces[pick];
            let y = p.shape.sample(d, rng);
            for r in 0..d {
                out[(i, r)] = p.centre[r] + (0..d).map(|c| p.rotation[(r, c)] * y[c]).sum::<f64>();
            }
        }
        out
    }
}

/// Places `pieces` (centres ignored): piece 0 at the origin, piece i + 1 along `dirs[i]` from
/// piece 0, 15 % beyond the distance at which the two would touch.
fn place(mut pieces: Vec<Piece>, dirs: &[Vec<f64>]) -> Vec<Piece> {
    let d = pieces[0].rotation.nrows();
    pieces[0].centre = DVector::zeros(d);
    for (i, dir) in dirs.iter().enumerate() {
        let norm = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
        let v: Vec<f64> = dir.iter().map(|x| x / norm).collect();
        let gap = 1.15 * (pieces[0].extent(&v) + pieces[i + 1].extent(&v));
        pieces[i + 1].centre = DVector::from_iterator(d, v.iter().map(|x| x * gap));
    }
    pieces
}

fn axis(d: usize, weights: &[(usize, f64)]) -> Vec<f64> {
    let mut v = vec![0.0; d];
    for &(j, w) in weights {
        v[j] = w;
    }
    v
}

/// `balls8`: three unequal 3-D balls × 5-D slabs in d = 8, each in its own tilted frame
/// (volume shares ≈ 60 / 29 / 11 %).
pub fn balls8() -> RotatedUnion {
    let d = 8;
    let piece = |scale: f64, seed: u64| Piece {
        centre: DVector::zeros(d),
        rotation: mixing_rotation(d, seed),
        shape: Shape::BallSlab {
            ball_dims: 3,
            radius: 0.3 * scale,
            half_widths: vec![
                0.24 * scale,
                0.22 * scale,
                0.2 * scale,
                0.2 * scale,
                0.18 * scale,
            ],
        },
    };
    let pieces = place(
        vec![piece(1.0, 101), piece(0.917, 102), piece(0.8, 103)],
        &[
            axis(d, &[(0, 1.0), (3, 0.3)]),
            axis(d, &[(1, 1.0), (5, -0.3)]),
        ],
    );
    RotatedUnion::new(
        "balls8",
        "three unequal 3-D balls times 5-D slabs, each in a tilted frame, d = 8",
        pieces,
        0.02,
    )
}

/// `basins8`: the sublevel set minᵢ qᵢ(θ) ≤ 1 of four tilted quadratics in d = 8, four
/// disjoint ellipsoidal basins of unequal size.
pub fn basins8() -> RotatedUnion {
    let d = 8;
    let piece = |scale: f64, seed: u64| Piece {
        centre: DVector::zeros(d),
        rotation: mixing_rotation(d, seed),
        shape: Shape::Ellipsoid {
            axes: [0.45, 0.42, 0.4, 0.38, 0.35, 0.32, 0.3, 0.28]
                .iter()
                .map(|a| a * scale)
                .collect(),
        },
    };
    let pieces = place(
        vec![
            piece(1.0, 201),
            piece(0.92, 202),
            piece(0.85, 203),
            piece(0.78, 204),
        ],
        &[
            axis(d, &[(0, 1.0)]),
            axis(d, &[(1, 1.0)]),
            axis(d, &[(0, 1.0), (1, 1.0)]),
        ],
    );
    RotatedUnion::new(
        "basins8",
        "four tilted ellipsoidal basins of a sublevel set, unequal sizes, d = 8",
        pieces,
        0.02,
    )
}

/// `annulus10`: an annulus in a tilted plane times an 8-D slab, d = 10; its four equal
/// quarter-arcs are the modes.
pub fn annulus10() -> RotatedUnion {
    let pieces = vec![Piece {
        centre: DVector::zeros(10),
        rotation: mixing_rotation(10, 301),
        shape: Shape::AnnulusSlab {
            inner: 0.6,
            outer: 1.0,
            half_widths: vec![0.5, 0.48, 0.46, 0.44, 0.42, 0.4, 0.38, 0.36],
            sectors: 4,
        },
    }];
    RotatedUnion::new(
        "annulus10",
        "an annulus in a tilted plane times an 8-D slab, d = 10, four quarter-arcs",
        pieces,
        0.02,
    )
}

/// `noisy-balls8`: [`balls8`] where 10 % of the region fails at random (a deterministic hash of
/// θ); run it with a target of 0.85.
pub fn noisy_balls8() -> super::Noisy<RotatedUnion> {
    super::Noisy::new(balls8(), 0.9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotations_are_orthogonal() {
        let q = random_rotation(7, 9);
        let e = &q.transpose() * &q - DMatrix::<f64>::identity(7, 7);
        assert!(e.abs().max() < 1e-12);
    }

    #[test]
    fn every_direction_has_width() {
        // Full-dimensional: the region samples spread in every principal direction.
        for task in [balls8(), basins8(), annulus10()] {
            let pts = task.sample_region(5_000, &mut from_seed(3));
            let mean = pts.row_mean();
            let centred = DMatrix::from_fn(pts.nrows(), pts.ncols(), |i, j| pts[(i, j)] - mean[j]);
            let cov = centred.transpose() * &centred / pts.nrows() as f64;
            let eig = cov.symmetric_eigenvalues();
            let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
            assert!(min > 1e-3, "{}: smallest variance {min}", task.name());
        }
    }
}
