//! A covering B of step 1's successes whose volume needs no task evaluations: the union of
//! equal balls, in Ω's unit-cube coordinates, around every success, each cut to the hull of its
//! group (docs/method.md, "The success volume", `method = "covering"`).
//!
//! The radius is chosen on held-out successes: with the successes split into even and odd
//! positions, it is the smallest radius whose balls around each half hold the share
//! [`HOLD_OUT_COVERAGE`] of the other half. The balls around all successes, twice as dense, then
//! hold more than that share of the region the successes are spread over.
//!
//! In 6–12 dimensions balls of the successes' spacing stick far out of a flat-topped region (a
//! margin of relative width ε multiplies the volume by about (1 + ε)ᵈ): each ball is therefore cut
//! to its group's [`Hull`], the box of the group's successes in their principal frame intersected
//! with the ellipsoid of their largest Mahalanobis distance, widened by a margin. Groups of fewer
//! than [`MIN_SUCCESSES`] keep whole balls.
//!
//! |B ∩ Ω| comes from geometric Monte Carlo, the Karp–Luby union estimator: draw a ball
//! uniformly and a point x uniformly in it; then |B ∩ Ω| = N·|ball|·E(1_{Ω ∩ Aᵢ}(x) / m(x)),
//! Aᵢ the drawn ball cut to its hull and m(x) the number of cut balls holding x. Accepting x with
//! probability 1_{Ω ∩ Aᵢ}(x) / m(x) gives a draw uniform on B ∩ Ω. Neither evaluates the task.

use crate::rng::Rng;
use crate::space::ParamSpace;
use crate::stats::Pca;
use nalgebra::DMatrix;
use rand::Rng as _;
use rand_distr::StandardNormal;

/// Share of each half of the successes that the balls around the other half must hold.
pub const HOLD_OUT_COVERAGE: f64 = 0.99;
/// Fewest successes for a covering (each half sets a radius).
pub const MIN_SUCCESSES: usize = 20;

/// The union of balls of one radius around centres in the unit cube of Ω.
#[derive(Debug, Clone)]
pub struct Covering {
    space: ParamSpace,
    /// Centres in unit-cube coordinates, one after another (d values each).
    centres: Vec<f64>,
    d: usize,
    radius: f64,
    /// The hull each centre's ball is cut to (an index into `hulls`), `None`: the whole ball.
    hull_of: Vec<Option<usize>>,
    hulls: Vec<Hull>,
    /// The axis the centres are sorted along, and their coordinates on it (a ball can hold u
    /// only when its centre lies within the radius of u on that axis).
    sweep_axis: usize,
    sweep: Vec<f64>,
}

/// A group's hull in unit-cube coordinates: the box of its points in their principal frame
/// intersected with the ellipsoid of their largest Mahalanobis distance, both widened by a
/// margin.
#[derive(Debug, Clone)]
pub struct Hull {
    mean: Vec<f64>,
    /// Principal directions as rows (d × d).
    axes: DMatrix<f64>,
    low: Vec<f64>,
    high: Vec<f64>,
    /// Variance along each principal direction.
    variance: Vec<f64>,
    /// Largest Mahalanobis² of the points, times (1 + margin)².
    reach: f64,
}

impl Hull {
    /// The hull of `points` (rows, unit-cube coordinates) with `margin` (a share of each
    /// range); `None` when their PCA fails or is degenerate.
    pub fn fit(points: &DMatrix<f64>, margin: f64) -> Option<Hull> {
        let pca = Pca::fit(points).ok()?;
        let d = points.ncols();
        let mean: Vec<f64> = pca.mean.iter().copied().collect();
        let variance: Vec<f64> = pca.explained_variance.iter().copied().collect();
        if variance.iter().any(|v| v.is_nan() || *v <= 0.0) {
            return None;
        }
        let (mut low, mut high) = (vec![f64::INFINITY; d], vec![f64::NEG_INFINITY; d]);
        let mut reach: f64 = 0.0;
        for i in 0..points.nrows() {
            let z = frame(&pca.components, &mean, points.row(i).iter());
            let mut m2 = 0.0;
            for j in 0..d {
                low[j] = low[j].min(z[j]);
                high[j] = high[j].max(z[j]);
                m2 += z[j] * z[j] / variance[j];
            }
            reach = reach.max(m2);
        }
        for j in 0..d {
            let w = (high[j] - low[j]) * margin;
            low[j] -= w;
            high[j] += w;
        }
        Some(Hull {
            mean,
            axes: pca.components,
            low,
            high,
            variance,
            reach: reach * (1.0 + margin).powi(2),
        })
    }

    fn contains(&self, u: &[f64]) -> bool {
        let z = frame(&self.axes, &self.mean, u.iter());
        let mut m2 = 0.0;
        for j in 0..z.len() {
            if z[j] < self.low[j] || z[j] > self.high[j] {
                return false;
            }
            m2 += z[j] * z[j] / self.variance[j];
        }
        m2 <= self.reach
    }
}

/// Coordinates of u − mean along the rows of `axes`.
fn frame<'a>(axes: &DMatrix<f64>, mean: &[f64], u: impl Iterator<Item = &'a f64>) -> Vec<f64> {
    let c: Vec<f64> = u.zip(mean).map(|(x, m)| x - m).collect();
    (0..axes.nrows())
        .map(|r| (0..c.len()).map(|k| axes[(r, k)] * c[k]).sum())
        .collect()
}

/// |B ∩ Ω| / |Ω| with its standard error, from geometric draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoveredFraction {
    /// The estimate of |B ∩ Ω| / |Ω|.
    pub fraction: f64,
    /// Its standard error.
    pub se: f64,
    /// Share of the geometric draws a uniform draw on B ∩ Ω accepts (E(1_Ω / m)).
    pub acceptance: f64,
}

impl CoveredFraction {
    /// The pooled measurement of equally many draws in each of `parts`.
    pub fn pool(parts: &[CoveredFraction]) -> CoveredFraction {
        let k = parts.len() as f64;
        CoveredFraction {
            fraction: parts.iter().map(|p| p.fraction).sum::<f64>() / k,
            se: parts.iter().map(|p| p.se * p.se).sum::<f64>().sqrt() / k,
            acceptance: parts.iter().map(|p| p.acceptance).sum::<f64>() / k,
        }
    }
}

impl Covering {
    /// The covering of `successes` (points of Ω) with the held-out radius of the module docs;
    /// `None` with fewer than [`MIN_SUCCESSES`].
    pub fn fit(
        space: &ParamSpace,
        successes: &[Vec<f64>],
        groups: &[Vec<usize>],
        margin: Option<f64>,
    ) -> Option<Covering> {
        if successes.len() < MIN_SUCCESSES {
            return None;
        }
        let units: Vec<Vec<f64>> = successes.iter().map(|t| space.to_unit(t)).collect();
        let d = space.dim();
        let half = |p: usize| -> Vec<&Vec<f64>> { units.iter().skip(p).step_by(2).collect() };
        let (even, odd) = (half(0), half(1));
        let radius = held_out_radius(&even, &odd).max(held_out_radius(&odd, &even));
        if !(radius.is_finite() && radius > 0.0) {
            return None;
        }
        let mut hull_of = vec![None; units.len()];
        let mut hulls = Vec::new();
        if let Some(margin) = margin {
            for rows in groups.iter().filter(|r| r.len() >= MIN_SUCCESSES) {
                let points = DMatrix::from_fn(rows.len(), d, |i, k| units[rows[i]][k]);
                if let Some(h) = Hull::fit(&points, margin) {
                    for &i in rows {
                        hull_of[i] = Some(hulls.len());
                    }
                    hulls.push(h);
                }
            }
        }
        Some(Covering::build(space, units, radius, hull_of, hulls))
    }

    /// Whole balls of `radius` (unit-cube coordinates) around `centres` (points of Ω), without
    /// hulls.
    pub fn balls(space: &ParamSpace, centres: &[Vec<f64>], radius: f64) -> Covering {
        let units: Vec<Vec<f64>> = centres.iter().map(|t| space.to_unit(t)).collect();
        let none = vec![None; units.len()];
        Covering::build(space, units, radius, none, Vec::new())
    }

    fn build(
        space: &ParamSpace,
        units: Vec<Vec<f64>>,
        radius: f64,
        hull_of: Vec<Option<usize>>,
        hulls: Vec<Hull>,
    ) -> Covering {
        let d = space.dim();
        // Sort along the axis of widest spread, so that a query scans a slab of centres only.
        let spread = |k: usize| {
            let (lo, hi) = units
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), u| {
                    (lo.min(u[k]), hi.max(u[k]))
                });
            hi - lo
        };
        let sweep_axis = (0..d)
            .max_by(|&a, &b| spread(a).total_cmp(&spread(b)).then(b.cmp(&a)))
            .unwrap_or(0);
        let mut order: Vec<usize> = (0..units.len()).collect();
        order.sort_by(|&a, &b| {
            units[a][sweep_axis]
                .total_cmp(&units[b][sweep_axis])
                .then(a.cmp(&b))
        });
        Covering {
            space: space.clone(),
            centres: order
                .iter()
                .flat_map(|&i| units[i].iter().copied())
                .collect(),
            d,
            radius,
            hull_of: order.iter().map(|&i| hull_of[i]).collect(),
            hulls,
            sweep_axis,
            sweep: order.iter().map(|&i| units[i][sweep_axis]).collect(),
        }
    }

    /// The balls' radius in unit-cube coordinates.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Number of balls.
    pub fn len(&self) -> usize {
        self.centres.len() / self.d
    }

    /// Whether there are no balls (never for a fitted covering).
    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }

    /// Whether θ (a point of Ω) lies in B.
    pub fn contains(&self, theta: &[f64]) -> bool {
        let u = self.space.to_unit(theta);
        let mut inside: Vec<Option<bool>> = vec![None; self.hulls.len()];
        let r2 = self.radius * self.radius;
        self.candidates(&u).any(|i| {
            within(self.centre(i), &u, r2)
                && self.hull_of[i]
                    .is_none_or(|h| *inside[h].get_or_insert_with(|| self.hulls[h].contains(&u)))
        })
    }

    /// The centres within the radius of u along the sweep axis.
    fn candidates(&self, u: &[f64]) -> std::ops::Range<usize> {
        let x = u[self.sweep_axis];
        let lo = self.sweep.partition_point(|c| *c < x - self.radius);
        let hi = self.sweep.partition_point(|c| *c <= x + self.radius);
        lo..hi
    }

    fn centre(&self, i: usize) -> &[f64] {
        &self.centres[i * self.d..(i + 1) * self.d]
    }

    /// m(u): the cut balls holding the unit-cube point u.
    fn multiplicity(&self, u: &[f64]) -> usize {
        let r2 = self.radius * self.radius;
        let mut inside: Vec<Option<bool>> = vec![None; self.hulls.len()];
        self.candidates(u)
            .filter(|&i| {
                within(self.centre(i), u, r2)
                    && self.hull_of[i]
                        .is_none_or(|h| *inside[h].get_or_insert_with(|| self.hulls[h].contains(u)))
            })
            .count()
    }

    /// Whether u lies in the cut ball of centre i.
    fn in_cut_ball(&self, i: usize, u: &[f64]) -> bool {
        self.hull_of[i].is_none_or(|h| self.hulls[h].contains(u))
    }

    /// A ball chosen uniformly and a point uniform in it (unit-cube coordinates).
    fn ball_point(&self, rng: &mut Rng) -> (usize, Vec<f64>) {
        let i = rng.random_range(0..self.len());
        let c = &self.centres[i * self.d..(i + 1) * self.d];
        let z: Vec<f64> = (0..self.d).map(|_| rng.sample(StandardNormal)).collect();
        let norm = z.iter().map(|x| x * x).sum::<f64>().sqrt();
        let r = self.radius * rng.random::<f64>().powf(1.0 / self.d as f64);
        (i, c.iter().zip(&z).map(|(c, z)| c + r * z / norm).collect())
    }

    /// A draw uniform on B ∩ Ω (a point of Ω), by acceptance with probability 1_Ω / m.
    pub fn draw(&self, rng: &mut Rng) -> Vec<f64> {
        loop {
            let (i, u) = self.ball_point(rng);
            if !in_cube(&u) || !self.in_cut_ball(i, &u) {
                continue;
            }
            let m = self.multiplicity(&u);
            if rng.random::<f64>() * m as f64 <= 1.0 {
                return self.space.from_unit(&u);
            }
        }
    }

    /// |B ∩ Ω| / |Ω| from `n` geometric draws (Karp–Luby, module docs).
    pub fn measure(&self, n: usize, rng: &mut Rng) -> CoveredFraction {
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let (i, u) = self.ball_point(rng);
            let y = if in_cube(&u) && self.in_cut_ball(i, &u) {
                1.0 / self.multiplicity(&u) as f64
            } else {
                0.0
            };
            sum += y;
            sum2 += y * y;
        }
        let mean = sum / n as f64;
        let var = (sum2 / n as f64 - mean * mean).max(0.0) * n as f64 / (n as f64 - 1.0);
        let total = self.len() as f64 * ball_volume(self.d, self.radius);
        CoveredFraction {
            fraction: total * mean,
            se: total * (var / n as f64).sqrt(),
            acceptance: mean,
        }
    }
}

fn within(c: &[f64], u: &[f64], r2: f64) -> bool {
    let mut s = 0.0;
    for (a, b) in c.iter().zip(u) {
        s += (a - b) * (a - b);
        if s > r2 {
            return false;
        }
    }
    true
}

fn in_cube(u: &[f64]) -> bool {
    u.iter().all(|x| (0.0..=1.0).contains(x))
}

/// The smallest radius whose balls around `centres` hold the share [`HOLD_OUT_COVERAGE`] of
/// `points`: that quantile of the points' nearest-centre distances.
fn held_out_radius(centres: &[&Vec<f64>], points: &[&Vec<f64>]) -> f64 {
    let mut nearest: Vec<f64> = points
        .iter()
        .map(|p| {
            centres
                .iter()
                .map(|c| {
                    c.iter()
                        .zip(p.iter())
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .collect();
    nearest.sort_by(f64::total_cmp);
    let i = ((HOLD_OUT_COVERAGE * nearest.len() as f64).ceil() as usize).clamp(1, nearest.len());
    nearest[i - 1]
}

/// Volume of the d-ball of radius r: π^(d/2) r^d / Γ(d/2 + 1).
pub fn ball_volume(d: usize, r: f64) -> f64 {
    // Γ(d/2 + 1) by its recurrence from Γ(1) = 1 or Γ(1/2) = √π.
    let mut gamma = if d.is_multiple_of(2) {
        1.0
    } else {
        std::f64::consts::PI.sqrt()
    };
    let mut x = if d.is_multiple_of(2) { 1.0 } else { 0.5 };
    while x < d as f64 / 2.0 + 1.0 - 1e-9 {
        gamma *= x;
        x += 1.0;
    }
    std::f64::consts::PI.powf(d as f64 / 2.0) * r.powi(d as i32) / gamma
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_seed;

    /// Two discs of radius 0.2 whose centres lie 0.2 apart, inside the unit square.
    fn two_discs() -> Covering {
        let space = ParamSpace::unit(2).unwrap();
        Covering::balls(&space, &[vec![0.4, 0.5], vec![0.6, 0.5]], 0.2)
    }

    /// The lens two discs of radius r at distance δ share: 2r² acos(δ/2r) − (δ/2)√(4r² − δ²).
    fn lens(r: f64, delta: f64) -> f64 {
        2.0 * r * r * (delta / (2.0 * r)).acos()
            - 0.5 * delta * (4.0 * r * r - delta * delta).sqrt()
    }

    #[test]
    fn the_union_of_overlapping_balls_is_measured_within_its_error() {
        let c = two_discs();
        let exact = 2.0 * ball_volume(2, 0.2) - lens(0.2, 0.2);
        let m = c.measure(200_000, &mut from_seed(1));
        assert!(
            (m.fraction - exact).abs() < 4.0 * m.se && m.se < 0.01 * exact,
            "{m:?}, exact {exact}"
        );
        // Summing the balls' volumes (m = 1 everywhere) would be 24 % too large.
        assert!(m.fraction < 0.9 * 2.0 * ball_volume(2, 0.2));
    }

    #[test]
    fn a_ball_cut_by_the_cube_counts_only_its_inside() {
        let space = ParamSpace::unit(3).unwrap();
        let c = Covering::balls(&space, &[vec![0.0, 0.5, 0.5]], 0.3);
        let m = c.measure(100_000, &mut from_seed(2));
        let half = 0.5 * ball_volume(3, 0.3);
        assert!(
            (m.fraction - half).abs() < 4.0 * m.se,
            "{m:?}, exact {half}"
        );
    }

    #[test]
    fn draws_are_uniform_on_the_union() {
        let c = two_discs();
        let mut rng = from_seed(3);
        let n = 40_000;
        let in_both = (0..n)
            .filter(|_| {
                let t = c.draw(&mut rng);
                let d2 = |x: f64| (t[0] - x).powi(2) + (t[1] - 0.5).powi(2);
                d2(0.4) <= 0.04 && d2(0.6) <= 0.04
            })
            .count() as f64
            / n as f64;
        // Uniform on the union: the lens holds its share of the area; drawing a disc and a
        // point in it without the acceptance would put twice that share in the lens.
        let union = 2.0 * ball_volume(2, 0.2) - lens(0.2, 0.2);
        let share = lens(0.2, 0.2) / union;
        let se = (share * (1.0 - share) / n as f64).sqrt();
        assert!(
            (in_both - share).abs() < 4.0 * se,
            "{in_both} in the lens, {share} expected"
        );
    }

    #[test]
    fn the_held_out_radius_holds_the_other_half() {
        // 400 points on a line segment, evenly 0.0025 apart: each half's nearest neighbour in
        // the other half lies 0.0025 away.
        let space = ParamSpace::unit(2).unwrap();
        let pts: Vec<Vec<f64>> = (0..400)
            .map(|i| vec![0.25 + 0.0025 * i as f64, 0.5])
            .collect();
        let c = Covering::fit(&space, &pts, &[], None).unwrap();
        assert!((c.radius() - 0.0025).abs() < 1e-9, "radius {}", c.radius());
    }

    #[test]
    fn ball_volumes_match_closed_forms() {
        let pi = std::f64::consts::PI;
        assert!((ball_volume(1, 1.0) - 2.0).abs() < 1e-12);
        assert!((ball_volume(2, 1.0) - pi).abs() < 1e-12);
        assert!((ball_volume(3, 2.0) - 4.0 / 3.0 * pi * 8.0).abs() < 1e-9);
        assert!((ball_volume(4, 1.0) - pi * pi / 2.0).abs() < 1e-12);
    }
}
