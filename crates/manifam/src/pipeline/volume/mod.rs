//! The success volume of the task, as a fraction of Ω's volume, by defensive importance sampling
//! from the final model (stage `volume`, after the run's selection).
//!
//! The quantity is V = |S| / |Ω| = ∫_Ω 1_S(θ) dθ / |Ω|, with S the θ the evaluator calls a
//! success (for a noisy evaluator, ∫ P(success | θ) dθ / |Ω|). For any density q on ℝᵈ that is
//! positive wherever 1_S is, V = E_q(w) with w(θ) = 1_S(θ) / (|Ω| q(θ)), so the mean of w over
//! draws from q estimates V without bias.
//!
//! The proposal is a *defensive mixture* (Hesterberg 1995): q = α U_Ω + Σₚ πₚ qₚ, with U_Ω the
//! uniform density on Ω and α = `uniform_share`. Since q ≥ α / |Ω| on all of Ω, every w ≤ 1/α: a
//! part of S the model misses is still sampled (at rate α per draw and unit of volume fraction)
//! and the estimate stays unbiased; what the model misses only costs variance. The draws are
//! allocated to the mixture's parts in fixed proportions (stratified: nₚ = n·πₚ) and weighted by
//! the whole mixture's density, which keeps the estimate unbiased (the deterministic mixture of
//! Owen and Zhou 2000) and lowers its variance. The other parts:
//!
//! - **the widened model** (share 1 − α − `fitted_share`): the model's strategies lifted to Ω as
//!   fitted, before the variance scale r (the family's `covariances`; for m < d the dropped
//!   directions get the smallest kept PCA variance), each widened by every factor of `scales`,
//!   the copies sharing their draws equally (robust to how much of the region the fitted model
//!   leaves out);
//! - **the fitted parts** (share `fitted_share`, split in proportion to the successes of their
//!   groups): one part per group of step 1's successes, a Gaussian or a flat-topped product of
//!   per-axis histograms, whichever would weigh held-out successes most evenly (`volume/fitted.rs`). A
//!   Gaussian fits a flat-topped region badly at its edges, where its density falls off while the
//!   region's does not; a histogram product in the right frame is flat there;
//! - **the covering** (share `covering_share`, only with `method = "covering"`): uniform on a
//!   covering B of step 1's successes, balls around every success cut to the hulls of their
//!   groups (`volume/covering.rs`). Its density 1_B / |B| needs |B ∩ Ω|, which geometric draws
//!   measure without evaluating the task (`GEOMETRIC_PER_EVALUATION` per evaluation of the
//!   budget). Inside B every weight is at most |B| / (`covering_share` · |Ω|), so the part of S
//!   inside B is estimated about as well as a binomial proportion of the draws there; outside B
//!   the other parts carry the estimate as in the `mixture` method. The measured |B| enters
//!   the weights: the change of V̂ when it moves by its standard error is added to the
//!   interval's standard error (in quadrature).
//!
//! Everything the proposal is built from (the model, step 1's successes) is fixed before the
//! stage draws, so the weights are exact and the estimate unbiased whatever was fitted.
//!
//! The 95 % interval is V̂ ± 1.96·SE with the stratified standard error
//! SE² = Σₛ (nₛ/n)² s²ₛ / nₛ (sₛ² the sample variance of w in part s), clipped at 0. With no
//! success at all, V̂ = 0 and the upper end is the rule of three over the n_U uniform draws,
//! 3 / n_U. The interval is the sampling error of what was sampled: a part of S that neither
//! the uniform draws nor the widened Gaussians reach is missing from both (docs/method.md, "The
//! success volume").
//!
//! Batch b draws from the stream (stage `volume`, m, k, 0, b), with (m, k) the candidate's of the
//! search plan; a run store records and replays it like any other batch. The covering's
//! geometric draws come from the streams (stage `volume`, m, k, 1, c) of their chunks c, so a
//! replay rebuilds the same covering, measurement and draws, on any thread count.
//!
//! The stage spends `evaluations` on top of the search, outside `max_evaluations`, also after
//! that budget cut the search short: the interval's precision is then set by its own budget
//! alone, not by what the search happened to leave (docs/method.md, "The success volume").

pub mod covering;
pub(crate) mod fitted;

use super::exec::Executor;
use super::initial::Initial;
use super::select::Selected;
use super::{Event, Stage};
use crate::error::{Error, Result};
use crate::family::Family;
use crate::rng::Rng;
use crate::space::ParamSpace;
use crate::stats::{log_sum_exp, Gaussian, ProductHistogram};
use covering::{CoveredFraction, Covering};
use nalgebra::DMatrix;
use rand::Rng as _;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

pub use super::params::{VolumeMethod, VolumeParams};

/// z of the two-sided 95 % normal interval.
const Z95: f64 = 1.959_963_984_540_054;

/// The estimate: `"volume"` in `model.json` and `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Volume {
    /// V̂, the success volume as a fraction of Ω's volume.
    pub fraction: f64,
    /// Lower end of the 95 % interval.
    pub low: f64,
    /// Upper end of the 95 % interval.
    pub high: f64,
    /// Evaluations spent.
    pub evaluations: u64,
}

impl Volume {
    /// Half the interval's width relative to the estimate (∞ when the estimate is 0).
    pub fn relative_half_width(&self) -> f64 {
        0.5 * (self.high - self.low) / self.fraction
    }
}

/// One part of the proposal mixture.
#[derive(Debug, Clone)]
pub enum Part {
    /// Uniform over Ω.
    Uniform,
    /// A Gaussian in Ω's coordinates.
    Gaussian(Gaussian),
    /// A product of per-axis histograms in Ω's coordinates.
    Histogram(ProductHistogram),
    /// Uniform on a covering B of step 1's successes, with B ∩ Ω's measured volume as a
    /// fraction of Ω's.
    Covering(Arc<Covering>, CoveredFraction),
}

impl Part {
    /// ln of the part's density at θ, the covering's measured volume multiplied by `b_scale`.
    fn log_pdf(&self, theta: &[f64], space: &ParamSpace, log_volume: f64, b_scale: f64) -> f64 {
        match self {
            Part::Uniform if space.contains(theta) => -log_volume,
            Part::Uniform => f64::NEG_INFINITY,
            Part::Gaussian(g) => g.log_pdf(theta),
            Part::Histogram(h) => h.log_pdf(theta),
            Part::Covering(c, b) if space.contains(theta) && c.contains(theta) => {
                -log_volume - (b.fraction * b_scale).ln()
            }
            Part::Covering(..) => f64::NEG_INFINITY,
        }
    }
}

/// A defensive mixture over Ω, with draws allocated to the parts in fixed counts (see the module
/// docs).
#[derive(Debug, Clone)]
pub struct Proposal {
    space: ParamSpace,
    log_volume: f64,
    parts: Vec<Part>,
    /// Draws per part, in the order of `parts`.
    counts: Vec<usize>,
    /// ln(nₚ / n) per part.
    log_shares: Vec<f64>,
}

impl Proposal {
    /// `n` draws over `parts` (in Ω's coordinates), part p receiving a share ∝ `weights[p]`
    /// (largest remainders; ties to the first). Parts that receive no draw are dropped.
    pub fn new(space: &ParamSpace, parts: Vec<Part>, weights: &[f64], n: usize) -> Proposal {
        assert_eq!(parts.len(), weights.len(), "one weight per part");
        let total: f64 = weights.iter().sum();
        assert!(total > 0.0 && n > 0, "a proposal needs draws and weight");
        let exact: Vec<f64> = weights.iter().map(|w| w / total * n as f64).collect();
        let mut counts: Vec<usize> = exact.iter().map(|e| e.floor() as usize).collect();
        let mut left = n - counts.iter().sum::<usize>();
        let mut order: Vec<usize> = (0..counts.len()).collect();
        order.sort_by(|&a, &b| {
            let fa = exact[a] - exact[a].floor();
            let fb = exact[b] - exact[b].floor();
            fb.total_cmp(&fa).then(a.cmp(&b))
        });
        for &i in &order {
            if left == 0 {
                break;
            }
            counts[i] += 1;
            left -= 1;
        }
        // Parts without draws carry no density: drop them.
        let (parts, counts): (Vec<Part>, Vec<usize>) = parts
            .into_iter()
            .zip(counts)
            .filter(|(_, c)| *c > 0)
            .unzip();
        let log_shares = counts.iter().map(|&c| (c as f64 / n as f64).ln()).collect();
        Proposal {
            space: space.clone(),
            log_volume: space.volume().ln(),
            parts,
            counts,
            log_shares,
        }
    }

    /// Total draws n.
    pub fn n(&self) -> usize {
        self.counts.iter().sum()
    }

    /// Draws per part, in the order of [`Proposal::parts`].
    pub fn counts(&self) -> &[usize] {
        &self.counts
    }

    /// The parts that receive draws.
    pub fn parts(&self) -> &[Part] {
        &self.parts
    }

    /// Draws from the uniform part.
    pub fn uniform_draws(&self) -> usize {
        self.parts
            .iter()
            .zip(&self.counts)
            .filter(|(p, _)| matches!(p, Part::Uniform))
            .map(|(_, c)| c)
            .sum()
    }

    /// The index of the part draw `j` comes from.
    pub fn part_of(&self, j: usize) -> usize {
        let mut end = 0;
        for (s, c) in self.counts.iter().enumerate() {
            end += c;
            if j < end {
                return s;
            }
        }
        panic!("draw {j} beyond the proposal's {end} draws");
    }

    /// Draw `j` (its part by [`Proposal::part_of`]), from `rng`.
    pub fn draw(&self, j: usize, rng: &mut Rng) -> Vec<f64> {
        match &self.parts[self.part_of(j)] {
            Part::Uniform => {
                let u: Vec<f64> = (0..self.space.dim()).map(|_| rng.random::<f64>()).collect();
                self.space.from_unit(&u)
            }
            Part::Gaussian(g) => g.sample(1.0, rng).iter().copied().collect(),
            Part::Histogram(h) => h.sample(rng),
            Part::Covering(c, _) => c.draw(rng),
        }
    }

    /// ln q(θ) of the whole mixture (a density on ℝᵈ).
    pub fn log_density(&self, theta: &[f64]) -> f64 {
        self.log_density_scaled(theta, 1.0)
    }

    /// ln q(θ) with the covering part's measured volume multiplied by `b_scale`.
    fn log_density_scaled(&self, theta: &[f64], b_scale: f64) -> f64 {
        let terms: Vec<f64> = self
            .parts
            .iter()
            .zip(&self.log_shares)
            .map(|(p, ls)| ls + p.log_pdf(theta, &self.space, self.log_volume, b_scale))
            .filter(|t| *t > f64::NEG_INFINITY)
            .collect();
        if terms.is_empty() {
            return f64::NEG_INFINITY;
        }
        log_sum_exp(&terms)
    }

    /// The weight w = 1_S / (|Ω| q) of a draw.
    pub fn weight(&self, theta: &[f64], success: bool) -> f64 {
        self.weight_scaled(theta, success, 1.0)
    }

    fn weight_scaled(&self, theta: &[f64], success: bool, b_scale: f64) -> f64 {
        if success {
            (-self.log_volume - self.log_density_scaled(theta, b_scale)).exp()
        } else {
            0.0
        }
    }

    /// V̂, its stratified standard error and the successes, from the n draws in order (θ of
    /// draw j at index j) and their success flags.
    pub fn estimate(&self, thetas: &[Vec<f64>], successes: &[bool]) -> (f64, f64, usize) {
        self.estimate_scaled(thetas, successes, 1.0)
    }

    /// The change of V̂ when the covering part's measured volume moves by one standard error:
    /// the measurement's contribution to the estimate's standard error (0 without a covering).
    fn covering_error(&self, thetas: &[Vec<f64>], successes: &[bool], fraction: f64) -> f64 {
        let Some(b) = self.parts.iter().find_map(|p| match p {
            Part::Covering(_, b) => Some(*b),
            _ => None,
        }) else {
            return 0.0;
        };
        let moved = self
            .estimate_scaled(thetas, successes, 1.0 + b.se / b.fraction)
            .0;
        (moved - fraction).abs()
    }

    fn estimate_scaled(
        &self,
        thetas: &[Vec<f64>],
        successes: &[bool],
        b_scale: f64,
    ) -> (f64, f64, usize) {
        assert_eq!(thetas.len(), self.n(), "one θ per draw");
        assert_eq!(successes.len(), self.n(), "one outcome per draw");
        let n = self.n() as f64;
        let (mut mean, mut var) = (0.0, 0.0);
        let mut first = 0;
        for &c in &self.counts {
            if c == 0 {
                continue;
            }
            let w: Vec<f64> = (first..first + c)
                .map(|j| self.weight_scaled(&thetas[j], successes[j], b_scale))
                .collect();
            let m = w.iter().sum::<f64>() / c as f64;
            let s2 = if c > 1 {
                w.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (c - 1) as f64
            } else {
                0.0
            };
            let share = c as f64 / n;
            mean += share * m;
            var += share * share * s2 / c as f64;
            first += c;
        }
        (mean, var.sqrt(), successes.iter().filter(|s| **s).count())
    }

    /// The interval of a round's estimate (module docs).
    pub fn volume(&self, thetas: &[Vec<f64>], successes: &[bool], evaluations: u64) -> Volume {
        let (fraction, se, hits) = self.estimate(thetas, successes);
        let se = se.hypot(self.covering_error(thetas, successes, fraction));
        if hits == 0 {
            return Volume {
                fraction: 0.0,
                low: 0.0,
                high: (3.0 / self.uniform_draws().max(1) as f64).min(1.0),
                evaluations,
            };
        }
        Volume {
            fraction,
            low: (fraction - Z95 * se).max(0.0),
            high: fraction + Z95 * se,
            evaluations,
        }
    }
}

/// The model's Gaussians in Ω as fitted (before r) and its weights: the pilot's mixture.
pub fn model_gaussians(family: &Family) -> Result<(Vec<Gaussian>, Vec<f64>)> {
    let d = family.dim();
    let c = &family.pca_components; // m × d, orthonormal rows
    let projector = c.transpose() * c;
    let floor = family
        .explained_variance
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let lost = DMatrix::<f64>::identity(d, d) - &projector;
    let mut out = Vec::with_capacity(family.k());
    for g in family.gmm.components() {
        let mean = &family.pca_mean + c.transpose() * g.mean();
        let mut cov = c.transpose() * g.cov() * c;
        if family.m() < d && floor.is_finite() && floor > 0.0 {
            cov += &lost * floor;
        }
        out.push(Gaussian::new(mean, symmetric(cov))?);
    }
    Ok((out, family.gmm.weights().iter().copied().collect()))
}

fn symmetric(a: DMatrix<f64>) -> DMatrix<f64> {
    (&a + a.transpose()) * 0.5
}

/// The step after selection: estimates the success volume around the model a run hands out (the
/// winner, or the candidate whose success rate came closest to the target, first on ties), with
/// parts fitted to step 1's successes (`initial`), and writes it into that candidate's family;
/// `None` without candidates or with `volume.evaluations = 0`.
///
/// Errors: a failing evaluator or hook.
pub fn estimate_selected(
    ctx: &mut Executor,
    initial: &Initial,
    selected: &mut Selected,
) -> Result<Option<Volume>> {
    let model = selected.best.or_else(|| {
        let mut best: Option<usize> = None;
        for (i, c) in selected.candidates.iter().enumerate() {
            if best.is_none_or(|b| c.success_rate > selected.candidates[b].success_rate) {
                best = Some(i);
            }
        }
        best
    });
    let Some(i) = model else {
        return Ok(None);
    };
    let c = &selected.candidates[i];
    let volume = estimate(ctx, &c.family, (c.m, c.k), &initial.successes)?;
    selected.candidates[i].family.volume = volume;
    Ok(volume)
}

/// Estimates the success volume around `family` with the run's `volume` parameters; `None` when
/// they set no evaluations, with parts fitted to `successes` (step 1's in a run; empty: the
/// widened model alone). `(m, k)` key the batches: the candidate's plan values (its mixture may
/// hold fewer Gaussians after pruning).
///
/// Errors: a failing evaluator or hook; a model whose Gaussians cannot be lifted to Ω.
pub fn estimate(
    ctx: &mut Executor,
    family: &Family,
    (m, k): (usize, usize),
    successes: &[Vec<f64>],
) -> Result<Option<Volume>> {
    let p = &ctx.params.volume;
    if p.evaluations == 0 {
        return Ok(None);
    }
    let n = p.evaluations;
    let proposal = match p.method {
        VolumeMethod::Mixture => None,
        VolumeMethod::Covering => covering_part(ctx, family, successes, (m, k))?,
    }
    .map_or_else(
        || proposal(ctx.space, family, successes, p),
        |part| proposal_with(ctx.space, family, successes, p, Some(part)),
    )?;
    ctx.event(Event::StageStarted {
        stage: Stage::Volume,
        m,
        k,
        planned: Some(n as u64),
    });
    let mut gen = |rng: &mut Rng, first: usize, size: usize| {
        (first..first + size)
            .map(|j| proposal.draw(j, rng))
            .collect::<Vec<_>>()
    };
    let (thetas, outcomes) = ctx.run(Stage::Volume, m, k, 0, n, &mut gen)?;
    let successes: Vec<bool> = outcomes.iter().map(|o| o.success).collect();
    let volume = proposal.volume(&thetas, &successes, n as u64);
    ctx.message(format!(
        "success volume: {:.4e} of Ω (95 % interval {:.4e} to {:.4e}, {} evaluations)",
        volume.fraction, volume.low, volume.high, volume.evaluations
    ));
    Ok(Some(volume))
}

/// Geometric draws that measure the covering's volume per evaluation of the budget, so that the
/// measurement's share of the standard error stays the same whatever the budget: 400 000 at
/// 20 000 evaluations put its relative standard error at 0.3–0.8 % on the test tasks
/// (docs/method.md, "The success volume"). They run in `GEOMETRIC_CHUNKS` chunks with their
/// own streams.
const GEOMETRIC_PER_EVALUATION: usize = 20;
const GEOMETRIC_CHUNKS: usize = 16;

/// Share of each principal range by which a group's hull is widened (`covering::Hull`).
pub const HULL_MARGIN: f64 = 0.1;

/// The covering part for `family` and step 1's `successes`, its volume measured by geometric
/// draws from the streams (stage `volume`, m, k, 1, chunk), apart from the batches' iteration
/// 0; `None` when the successes are too few for a covering (the mixture alone is used then).
fn covering_part(
    ctx: &Executor,
    family: &Family,
    successes: &[Vec<f64>],
    (m, k): (usize, usize),
) -> Result<Option<Part>> {
    let Some(covering) = covering_of(ctx.space, family, successes, Some(HULL_MARGIN))? else {
        return Ok(None);
    };
    let seed = ctx.seed();
    let chunk = (GEOMETRIC_PER_EVALUATION * ctx.params.volume.evaluations)
        .div_ceil(GEOMETRIC_CHUNKS)
        .max(1_000);
    let parts: Vec<CoveredFraction> = (0..GEOMETRIC_CHUNKS)
        .into_par_iter()
        .map(|c| {
            let key = super::exec::key(Stage::Volume, m, k, 1, c as u64);
            covering.measure(chunk, &mut crate::rng::stream(seed, key))
        })
        .collect();
    let covered = CoveredFraction::pool(&parts);
    if covered.fraction.is_nan() || covered.fraction <= 0.0 {
        return Ok(None);
    }
    Ok(Some(Part::Covering(Arc::new(covering), covered)))
}

/// The defensive mixture of the module docs for `family`, with `params.evaluations` draws and
/// parts fitted to `successes` (step 1's; without a group large enough, the widened model takes
/// their share).
pub fn proposal(
    space: &ParamSpace,
    family: &Family,
    successes: &[Vec<f64>],
    params: &VolumeParams,
) -> Result<Proposal> {
    proposal_with(space, family, successes, params, None)
}

/// [`proposal`] with `covering` (a [`Part::Covering`]) taking the share `covering_share` from
/// the widened model.
fn proposal_with(
    space: &ParamSpace,
    family: &Family,
    successes: &[Vec<f64>],
    params: &VolumeParams,
    covering: Option<Part>,
) -> Result<Proposal> {
    let (fitted, weights) = model_gaussians(family)?;
    let own = if params.fitted_share > 0.0 {
        fitted::fit_parts(&fitted, &weights, successes)
    } else {
        Vec::new()
    };
    let fitted_share = if own.is_empty() {
        0.0
    } else {
        params.fitted_share
    };
    let covering_share = if covering.is_some() {
        params.covering_share
    } else {
        0.0
    };
    let widened_share = 1.0 - params.uniform_share - fitted_share - covering_share;
    let mut parts = vec![Part::Uniform];
    let mut shares = vec![params.uniform_share];
    if let Some(part) = covering {
        parts.push(part);
        shares.push(covering_share);
    }
    let total: f64 = weights.iter().sum::<f64>() * params.scales.len() as f64;
    for &s in &params.scales {
        for (g, w) in fitted.iter().zip(&weights) {
            parts.push(Part::Gaussian(g.scaled(s)));
            shares.push(widened_share * w / total);
        }
    }
    // The fitted parts share in proportion to their groups' successes: about their parts'
    // shares of the success volume.
    let points: usize = own.iter().map(|(_, n)| n).sum();
    for (part, n) in own {
        parts.push(part);
        shares.push(fitted_share * n as f64 / points as f64);
    }
    Ok(Proposal::new(space, parts, &shares, params.evaluations))
}

/// Estimates the success volume of `evaluator` around `family` and `successes` (any points of S
/// spread over it, e.g. a run's step-1 successes; may be empty) outside a run, with the streams a
/// run of `seed` would use (no store): for measurements and tests.
pub fn estimate_volume(
    space: &ParamSpace,
    evaluator: &dyn crate::evaluator::Evaluator,
    family: &Family,
    successes: &[Vec<f64>],
    params: &VolumeParams,
    seed: u64,
) -> Result<Volume> {
    let run_params = super::PipelineParams {
        volume: params.clone(),
        ..Default::default()
    }
    .check(space.dim())?;
    let mut hooks = super::NoHooks;
    let mut ctx = Executor::new(
        space,
        evaluator,
        &run_params,
        seed,
        &family.task,
        &mut hooks,
    )?;
    estimate(&mut ctx, family, (family.m(), family.k()), successes)?.ok_or_else(|| {
        Error::invalid(
            "volume.evaluations",
            "volume.evaluations = 0: set a budget of at least 1000 evaluations",
        )
    })
}

/// The covering B of `successes` (step 1's) for `family`, each ball cut to the hull of its
/// group (the successes the model's Gaussians claim, `volume/fitted.rs`) widened by
/// `hull_margin` (`None`: whole balls); `None` with too few successes.
pub fn covering_of(
    space: &ParamSpace,
    family: &Family,
    successes: &[Vec<f64>],
    hull_margin: Option<f64>,
) -> Result<Option<covering::Covering>> {
    let (fitted, weights) = model_gaussians(family)?;
    let groups = fitted::groups(&fitted, &weights, successes);
    Ok(covering::Covering::fit(
        space,
        successes,
        &groups,
        hull_margin,
    ))
}
