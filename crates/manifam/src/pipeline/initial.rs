//! Step 1 (§3.3): stratified sampling over Ω, then relaxed-Gaussian sampling until n_initial
//! successes.
//!
//! - Stratified rounds of `n_stratified` θ (Latin hypercube per batch, or one scrambled Sobol
//!   sequence over all rounds). More rounds run, up to `max_stratified`, while fewer than two
//!   successes are known; for the `manifam` variant a second round always runs, rounds continue
//!   until `min_stratified` θ are spent and `min_stratified_successes` successes are known, and
//!   further ones while the last round found a success that no relaxed proposal built from the
//!   earlier successes explains (Mahalanobis² above the χ²_d 0.999 quantile under every
//!   proposal Gaussian): stratified exploration continues while new regions keep appearing.
//!   None of these exploration rounds starts once `max_explore_stratified` θ are spent.
//! - `paper`: each iteration fits one Gaussian N(μ, Σ) to all successes so far and draws
//!   n_sample θ from N(μ, sΣ) (Algorithm 1).
//! - `manifam`: random-walk Metropolis chains whose target is the uniform distribution on the
//!   success set. n_sample/4 chains start from the stratified successes (in turn); each
//!   iteration moves every chain once, θ' = θ + N(0, λΣ₀), and keeps θ' iff it succeeds. Σ₀ is
//!   the diagonal of the pooled within-cell variances of the successes, cells being the Voronoi
//!   cells of clamp(n/4, 1, `relaxed_centres`) farthest-point centres (Ω-scaled coordinates); λ
//!   starts at s·2.38²/d and is adapted (×0.6 below 15 % acceptance, ×1.6 above 40 %). Every
//!   `chain_thinning`-th state a chain moves to (default: every third) joins the successes;
//!   the others are evaluated and counted but not kept, so that the chains walk farther from
//!   their starts per success kept (measured in docs/method.md: 2 500 successes of every third
//!   move cover more than 2 000 of every second or 2 500 of every move, within 150 000
//!   evaluations on the test tasks once exploration stops at 60 000 stratified θ; hit-and-run,
//!   differential-evolution and coordinate slice moves covered less per evaluation than this
//!   random walk, and keeping a chain's state every K-th iteration whether it moved or not
//!   covered less than keeping every K-th move). Because the stratified successes are close to uniform on the success set
//!   and the chains leave that distribution invariant, each region keeps about its volume share
//!   of the successes. One Gaussian refitted to all successes instead drifts onto the largest
//!   region (its successes dominate each refit; measured in docs/method.md); centres spread by
//!   farthest-point selection keep proposing in every region found, whatever its share of the
//!   successes.

use super::exec::{matrix_of, Ctx, Executor};
use super::params::{Design, Selection, Variant};
use super::{Event, Stage};
use crate::error::{Error, Result};
use crate::rng::{stream, Rng};
use crate::space::latin_hypercube;
use crate::stats::mvn::ml_covariance;
use crate::stats::{Downsampler, Gaussian};
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;
use std::time::Instant;

/// Upper χ²_d quantile at 0.999 by the Wilson–Hilferty approximation.
pub(crate) fn chi2_999(d: usize) -> f64 {
    let d = d as f64;
    let z = 3.090_232_306;
    let a = 2.0 / (9.0 * d);
    d * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Scrambled Sobol points `first..first + n` in [0, 1)ᵈ; the f32 points get a uniform jitter
/// within their 2⁻²⁴ cell so that θ are not restricted to the f32 grid.
fn sobol(first: usize, n: usize, d: usize, scramble: u32, rng: &mut Rng) -> Vec<Vec<f64>> {
    (first..first + n)
        .map(|i| {
            (0..d)
                .map(|j| {
                    let u = sobol_burley::sample(i as u32, j as u32, scramble) as f64
                        + rng.random::<f64>() * 2f64.powi(-24);
                    u.min(1.0 - f64::EPSILON)
                })
                .collect()
        })
        .collect()
}

/// The relaxed proposal of the `manifam` variant: Gaussians around spread-out centres.
struct Proposal {
    gaussians: Vec<Gaussian>,
    /// Σ₀: the pooled within-cell variances (diagonal).
    prior: DMatrix<f64>,
}

impl Proposal {
    fn build(successes: &DMatrix<f64>, ctx: &Ctx, reg: f64) -> Result<Proposal> {
        let (n, d) = successes.shape();
        let nc = (n / 4).clamp(1, ctx.params.relaxed_centres);
        let centres = Downsampler::FarthestPoint.select(successes, nc);
        let widths = ctx.space.widths();
        // Voronoi cells of the centres in Ω-scaled coordinates (ties to the first centre).
        let mut cells: Vec<Vec<usize>> = vec![Vec::new(); centres.len()];
        for i in 0..n {
            let mut best = (f64::INFINITY, 0);
            for (c, &ci) in centres.iter().enumerate() {
                let dist: f64 = (0..d)
                    .map(|j| ((successes[(i, j)] - successes[(ci, j)]) / widths[j]).powi(2))
                    .sum();
                if dist < best.0 {
                    best = (dist, c);
                }
            }
            cells[best.1].push(i);
        }
        let stats: Vec<(nalgebra::RowDVector<f64>, DMatrix<f64>)> = cells
            .iter()
            .map(|cell| {
                let pts = successes.select_rows(cell);
                (pts.row_mean(), covariance(&pts, 0.0))
            })
            .collect();
        // Pooled within-cell variances: the prior each cell's covariance shrinks toward.
        let mut prior = DMatrix::zeros(d, d);
        for (cell, (_, cov)) in cells.iter().zip(&stats) {
            for j in 0..d {
                prior[(j, j)] += cell.len() as f64 * cov[(j, j)] / n as f64;
            }
        }
        for j in 0..d {
            prior[(j, j)] += reg;
        }
        let nu = (d + 1) as f64;
        let mut gaussians = Vec::with_capacity(cells.len());
        for (cell, (mean, cov)) in cells.iter().zip(stats) {
            let nc = cell.len() as f64;
            let shrunk = (cov * nc + &prior * nu) / (nc + nu);
            gaussians.push(regularised(mean.transpose(), shrunk, reg)?);
        }
        Ok(Proposal { gaussians, prior })
    }

    /// Whether θ is explained by one of the proposal's Gaussians at scale s.
    fn explains(&self, theta: &[f64], s: f64, threshold: f64) -> bool {
        self.gaussians
            .iter()
            .any(|g| g.mahalanobis_sq(theta) / s <= threshold)
    }
}

/// ML covariance of the rows, with `reg` on the diagonal (a single row gives reg·I).
fn covariance(data: &DMatrix<f64>, reg: f64) -> DMatrix<f64> {
    let mut c = ml_covariance(data);
    for i in 0..c.nrows() {
        c[(i, i)] += reg;
    }
    c
}

/// N(mean, cov), raising the diagonal regulariser tenfold until the Cholesky factor exists.
fn regularised(mean: DVector<f64>, cov: DMatrix<f64>, reg: f64) -> Result<Gaussian> {
    let cov = (&cov + cov.transpose()) * 0.5;
    let mut extra = 0.0;
    let mut step = reg.max(1e-300);
    for _ in 0..40 {
        let mut c = cov.clone();
        for i in 0..c.nrows() {
            c[(i, i)] += extra;
        }
        if let Ok(g) = Gaussian::new(mean.clone(), c) {
            return Ok(g);
        }
        extra = step;
        step *= 10.0;
    }
    Err(Error::numerical(
        "relaxed Gaussian",
        "the successes' covariance cannot be made positive definite",
    ))
}

/// Step 1's result: Θ_initial, the successes step 1 keeps (every stratified success and, for
/// `manifam`, every `chain_thinning`-th state of each chain) in the order found (rows of d).
/// The later steps only read it.
#[derive(Debug, Clone, PartialEq)]
pub struct Initial {
    /// Θ_initial, one θ per row.
    pub successes: Vec<Vec<f64>>,
}

impl Initial {
    /// Number of successes.
    pub fn len(&self) -> usize {
        self.successes.len()
    }

    /// Whether there are none (never so after a successful [`collect`]).
    pub fn is_empty(&self) -> bool {
        self.successes.is_empty()
    }

    /// The successes the models are fitted to under the selection rule `rule`: all of them for
    /// SS, all but the [`held_out`](Self::held_out) ones for the log-likelihood.
    pub fn fit_points(&self, rule: Selection) -> Vec<Vec<f64>> {
        (0..self.len())
            .filter(|&i| !is_held_out(i, rule))
            .map(|i| self.successes[i].clone())
            .collect()
    }

    /// The successes held out of every fit that score the log-likelihood selection: every
    /// [`HOLD_OUT`]-th, in the order found (rows of d; none for the SS rule). They are close to
    /// uniform on the success set and no model sees them.
    pub fn held_out(&self, rule: Selection) -> DMatrix<f64> {
        let d = self.successes.first().map_or(0, Vec::len);
        let rows: Vec<Vec<f64>> = (0..self.len())
            .filter(|&i| is_held_out(i, rule))
            .map(|i| self.successes[i].clone())
            .collect();
        matrix_of(&rows, d)
    }
}

/// One in `HOLD_OUT` step-1 successes is held out of every fit under the log-likelihood
/// selection ([`Initial::held_out`]).
pub const HOLD_OUT: usize = 5;

fn is_held_out(i: usize, rule: Selection) -> bool {
    rule == Selection::LogLikelihood && i % HOLD_OUT == HOLD_OUT - 1
}

/// Runs `f` and adds to `stage`'s wall time what it spent outside batches (batches count their
/// own time).
fn timed<T>(ctx: &mut Ctx, stage: Stage, f: impl FnOnce(&mut Ctx) -> Result<T>) -> Result<T> {
    let start = Instant::now();
    let counted_before = ctx.stage_seconds(stage);
    let out = f(ctx)?;
    let in_batches = ctx.stage_seconds(stage) - counted_before;
    ctx.add_seconds(stage, (start.elapsed().as_secs_f64() - in_batches).max(0.0));
    Ok(out)
}

/// The diagonal regulariser of step 1's covariances: `reg_covar` times the mean squared width
/// of Ω.
fn step1_reg(ctx: &Ctx) -> f64 {
    let widths = ctx.space.widths();
    let mean_w2 = widths.iter().map(|w| w * w).sum::<f64>() / ctx.d() as f64;
    ctx.params.reg_covar * mean_w2
}

/// Step 1 (module docs): stratified rounds, then relaxed sampling until n_initial successes.
///
/// Errors: fewer than two successes in the stratified rounds ([`Error::TooFewSuccesses`]); a
/// covariance that cannot be made positive definite; a failing evaluator or hook.
pub fn collect(ctx: &mut Executor) -> Result<Initial> {
    let reg = step1_reg(ctx);
    let (mut initial, done) = timed(ctx, Stage::Stratified, |ctx| stratified(ctx, reg))?;
    if initial.len() < 2 {
        return Err(Error::TooFewSuccesses {
            found: initial.len(),
            evaluations: done,
            max_stratified: ctx.params.max_stratified,
        });
    }
    timed(ctx, Stage::Relaxed, |ctx| relaxed(ctx, &mut initial, reg))?;
    Ok(Initial { successes: initial })
}

/// The stratified rounds; their successes and the θ spent.
fn stratified(ctx: &mut Ctx, reg: f64) -> Result<(Vec<Vec<f64>>, usize)> {
    let p = ctx.params;
    let d = ctx.d();
    let scramble: u32 = stream(
        ctx.seed,
        super::exec::key(Stage::Stratified, 0, 0, 0, super::exec::FIT_STREAM),
    )
    .random();
    let mut initial: Vec<Vec<f64>> = Vec::new();
    let mut done = 0usize;
    let mut round = 0usize;
    loop {
        let n = p.n_stratified.min(p.max_stratified - done);
        let new = stratified_round(ctx, round, done, n, scramble)?;
        done += n;
        let novel = if p.variant == Variant::Manifam && initial.len() >= 2 && !new.is_empty() {
            let proposal = Proposal::build(&matrix_of(&initial, d), ctx, reg)?;
            let thr = chi2_999(d);
            new.iter()
                .filter(|t| !proposal.explains(t, p.s, thr))
                .count()
        } else {
            new.len()
        };
        initial.extend(new);
        round += 1;
        let more = if initial.len() < 2 {
            true
        } else {
            p.variant == Variant::Manifam
                && done < p.max_explore_stratified
                && (round == 1
                    || done < p.min_stratified
                    || initial.len() < p.min_stratified_successes
                    || novel > 0)
        };
        if round > 1 && novel > 0 && p.variant == Variant::Manifam {
            ctx.message(format!(
                "stratified round {round} found {novel} successes in new regions"
            ));
        }
        if !more || done >= p.max_stratified || ctx.evaluations >= p.max_initial_evaluations {
            return Ok((initial, done));
        }
    }
}

/// One stratified round of `n` θ, the design's points from `offset` on; its successes.
fn stratified_round(
    ctx: &mut Ctx,
    round: usize,
    offset: usize,
    n: usize,
    scramble: u32,
) -> Result<Vec<Vec<f64>>> {
    let d = ctx.d();
    ctx.event(Event::StageStarted {
        stage: Stage::Stratified,
        m: 0,
        k: 0,
        planned: Some(n as u64),
    });
    let space = ctx.space;
    let design = ctx.params.design;
    let mut gen = |rng: &mut Rng, first: usize, size: usize| {
        let u = match design {
            Design::Lhs => latin_hypercube(size, d, rng),
            Design::Sobol => sobol(offset + first, size, d, scramble, rng),
        };
        u.iter().map(|u| space.from_unit(u)).collect()
    };
    let (thetas, outcomes) = ctx.run(Stage::Stratified, 0, 0, round, n, &mut gen)?;
    Ok(successes_of(thetas, outcomes))
}

/// The θ that succeeded, in order.
fn successes_of(thetas: Vec<Vec<f64>>, outcomes: Vec<crate::Outcome>) -> Vec<Vec<f64>> {
    thetas
        .into_iter()
        .zip(outcomes)
        .filter(|(_, o)| o.success)
        .map(|(t, _)| t)
        .collect()
}

/// The random-walk Metropolis chains of the `manifam` variant's relaxed sampling.
struct Chains {
    /// Current states; empty until the first iteration starts them.
    states: Vec<Vec<f64>>,
    /// Moves each chain has made so far.
    moves: Vec<usize>,
    /// λ, the step scale (adapted to the acceptance rate).
    lambda: f64,
}

impl Chains {
    /// One Metropolis step of (up to `n` of) the chains, θ' = θ + N(0, λΣ₀), kept iff it
    /// succeeds; the states that every `chain_thinning`-th move of a chain reaches, in chain
    /// order.
    fn step(
        &mut self,
        ctx: &mut Ctx,
        initial: &[Vec<f64>],
        iteration: usize,
        n: usize,
        reg: f64,
    ) -> Result<Vec<Vec<f64>>> {
        let d = ctx.d();
        let proposal = Proposal::build(&matrix_of(initial, d), ctx, reg)?;
        let step = regularised(DVector::zeros(d), proposal.prior.clone() * self.lambda, reg)?;
        if self.states.is_empty() {
            let n_chains = (ctx.params.n_sample / 4).max(1);
            self.states = (0..n_chains)
                .map(|j| initial[j % initial.len()].clone())
                .collect();
            self.moves = vec![0; n_chains];
        }
        let states = self.states.clone();
        let n = n.min(states.len());
        let mut gen = |rng: &mut Rng, first: usize, size: usize| {
            (first..first + size)
                .map(|j| {
                    let dz = step.sample(1.0, rng);
                    states[j]
                        .iter()
                        .zip(dz.iter())
                        .map(|(a, b)| a + b)
                        .collect()
                })
                .collect()
        };
        let (thetas, outcomes) = ctx.run(Stage::Relaxed, 0, 0, iteration, n, &mut gen)?;
        let accepted = outcomes.iter().filter(|o| o.success).count() as f64 / n as f64;
        let thinning = ctx.params.chain_thinning;
        let mut kept = Vec::new();
        for (j, (t, o)) in thetas.into_iter().zip(&outcomes).enumerate() {
            if o.success {
                self.moves[j] += 1;
                if self.moves[j].is_multiple_of(thinning) {
                    kept.push(t.clone());
                }
                self.states[j] = t;
            }
        }
        // Keep the acceptance rate near the random-walk optimum of about 1/4.
        self.lambda *= if accepted < 0.15 {
            0.6
        } else if accepted > 0.4 {
            1.6
        } else {
            1.0
        };
        Ok(kept)
    }
}

/// Relaxed-Gaussian iterations until `initial` holds n_initial successes or step 1's budget is
/// spent.
fn relaxed(ctx: &mut Ctx, initial: &mut Vec<Vec<f64>>, reg: f64) -> Result<()> {
    let p = ctx.params;
    let d = ctx.d();
    let mut iteration = 0usize;
    let mut chains = Chains {
        states: Vec::new(),
        moves: Vec::new(),
        lambda: p.s * 2.38 * 2.38 / d as f64,
    };
    while initial.len() < p.n_initial() {
        if ctx.evaluations >= p.max_initial_evaluations {
            ctx.message(format!(
                "step 1 budget of {} evaluations spent with {} of n_initial = {} successes: continuing with those \
                 (raise pipeline.max_initial_evaluations to collect more)",
                p.max_initial_evaluations,
                initial.len(),
                p.n_initial()
            ));
            break;
        }
        let n = p
            .n_sample
            .min((p.max_initial_evaluations - ctx.evaluations) as usize);
        ctx.event(Event::StageStarted {
            stage: Stage::Relaxed,
            m: 0,
            k: 0,
            planned: Some(n as u64),
        });
        let new = match p.variant {
            Variant::Paper => {
                let data = matrix_of(initial, d);
                let g = regularised(data.row_mean().transpose(), covariance(&data, reg), reg)?;
                let s = p.s;
                let mut gen = |rng: &mut Rng, _first: usize, size: usize| {
                    super::exec::rows_of(&g.sample_n(size, s, rng))
                };
                let (thetas, outcomes) = ctx.run(Stage::Relaxed, 0, 0, iteration, n, &mut gen)?;
                successes_of(thetas, outcomes)
            }
            Variant::Manifam => chains.step(ctx, initial, iteration, n, reg)?,
        };
        initial.extend(new);
        iteration += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_seed;

    #[test]
    fn sobol_points_are_balanced() {
        let pts = sobol(0, 64, 4, 7, &mut from_seed(2));
        for j in 0..4 {
            // 64 scrambled Sobol points put 8 in each eighth of every dimension.
            let mut counts = [0usize; 8];
            for p in &pts {
                counts[(p[j] * 8.0) as usize] += 1;
            }
            assert_eq!(counts, [8; 8]);
        }
    }

    #[test]
    fn chi2_quantile_is_close() {
        // χ²₁₆ upper 0.999 quantile is 39.252.
        assert!((chi2_999(16) - 39.252).abs() < 0.3);
    }
}
