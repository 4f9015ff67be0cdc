//! The pipeline of Algorithm 1 with BuildModelOnPCA (Algorithm 2), Sun, King and Pollard 2021, §3.
//!
//! 1. **Collect** ([`initial`]): stratified sampling of Ω, then relaxed-Gaussian sampling until
//!    n_initial successes (§3.3).
//!    For the `manifam` variant a segment test (stage `segment_test`) then groups the successes
//!    ([`groups`]); the directions between the groups lead every model's basis.
//! 2. **Build candidates** for each (m, k) of the search plan ([`params`], §3.5): refine
//!    GMM_{m,k} by inverse-model sampling ([`refine`], §3.4.1–3.4.2), then binary-search the
//!    variance scale r to reach c_succ_rate ± ε_succ ([`variance`], §3.4.3).
//! 3. **Select** the candidate with the smallest squared distance SS to the test set Θ_test, a
//!    downsample of every success seen ([`mod@select`], §3.5.1); the `manifam` variant instead
//!    holds every fifth step-1 success out of every fit ([`Initial::held_out`]) and selects by
//!    their mean log-density under each candidate ([`log_likelihood`]).
//! 4. **Volume** (not in the paper; `volume.evaluations` > 0): the success volume of the task
//!    as a fraction of Ω's, estimated by defensive importance sampling from the model handed out,
//!    with a 95 % interval ([`mod@volume`]).
//!
//! With the `line` plan, the best m of the first line (over m at k = `k_first`) is chosen with a
//! provisional test set (a downsample of the successes seen by then); the final choice uses the
//! test set of all successes at the end of the run, for every candidate alike.
//!
//! θ that a model proposes outside Ω's bounds are never sent to the evaluator: they count as
//! evaluations that failed, labelled `out_of_bounds` (the model is charged for proposing them).
//!
//! Each step is a public function over the run's [`Executor`] that returns an owned value:
//! [`PipelineParams::check`] → [`CheckedParams`]; [`collect`] → [`Initial`]; [`find_groups`] →
//! `Option<`[`Groups`]`>`; [`build_candidate`] (one (m, k)) or [`build_candidates`] (the plan) →
//! [`Candidate`]s; [`select()`] → [`Selected`]; [`showcase`]; [`Executor::finish`] →
//! [`RunResult`]. [`run`] is the driver over them (the crate docs drive them by hand).
//!
//! CONTRACT (shared with the command-line crate; keep these names and meanings):
//! - [`run`] executes the whole method deterministically from a seed.
//! - Every batch of evaluations is identified by a [`StreamKey`] (stage, m, k, iteration, batch);
//!   the same key always holds the same θ for the same seed and parameters. Batch sizes come
//!   from `batch_size` only; model fitting uses the stream with `batch = u64::MAX` of its stage
//!   and iteration.
//! - [`RunHooks::replay`] is asked first for every batch (a store serves outcomes it already has);
//!   otherwise the batch is evaluated and [`RunHooks::record`] is called before the outcomes are used.
//! - [`RunHooks::event`] receives progress events.
//!
//! ```
//! use manifam::pipeline::{run, NoHooks, PipelineParams};
//! use manifam::testfns::ring6;
//! use manifam::Task;
//! let task = ring6();
//! let params = PipelineParams::quick();
//! let result = run(task.space(), &task, &params, 1, task.name(), &mut NoHooks).unwrap();
//! match result.require_best(&params) {
//!     Ok(best) => assert!(best.success_rate >= params.c_succ_rate - params.eps_succ),
//!     Err(e) => println!("{e}"), // no candidate reached the target
//! }
//! ```

mod exec;
pub mod groups;
pub mod initial;
pub mod params;
mod plan;
pub mod refine;
mod round;
pub mod select;
pub mod variance;
pub mod volume;

pub use exec::Executor;
pub use groups::Groups;
pub use initial::{collect, Initial};
pub use params::{
    CheckedParams, Design, DistanceReading, PipelineParams, SearchPlan, SegmentTestParams,
    Selection, Variant,
};
pub use plan::{build_candidate, build_candidates, build_round, plan_m_values, showcase};
pub use refine::Model;
pub use select::{log_likelihood, select, squared_distance, squared_distance_terms, Selected};
pub use volume::{Volume, VolumeMethod, VolumeParams};

use crate::error::{Error, Result};
use crate::evaluator::{Evaluator, Outcome};
pub use crate::rng::StreamKey;
use crate::space::ParamSpace;

/// Stages of a run; the number is `StreamKey::stage`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Step 1a: stratified sampling of Ω.
    Stratified = 0,
    /// Step 1b: sampling from relaxed Gaussians N(μ, sΣ).
    Relaxed = 1,
    /// Step 2: refinement by the inverse model (Algorithm 2).
    Refine = 2,
    /// Step 2: the binary search over the variance scale r.
    VarianceSearch = 3,
    /// Fresh samples from each finished candidate at its r, measuring its success rate.
    Validate = 4,
    /// Fresh samples from the winning model at r = 1 (before variance reduction), for figures.
    Showcase = 5,
    /// Step 1c (`manifam` variant): points on segments between step-1 successes, which group
    /// them ([`groups`]). Iteration 0 holds the first neighbour segments, 1 the merge tests, 2
    /// the other neighbour segments.
    SegmentTest = 6,
    /// After selection: draws from the final model and uniformly over Ω that estimate the
    /// success volume ([`volume`]), all in iteration 0.
    Volume = 7,
}

impl Stage {
    /// The stage's name as stored and shown (`stratified`, `relaxed`, …).
    pub fn as_str(&self) -> &'static str {
        match self {
            Stage::Stratified => "stratified",
            Stage::Relaxed => "relaxed",
            Stage::Refine => "refine",
            Stage::VarianceSearch => "variance_search",
            Stage::Validate => "validate",
            Stage::Showcase => "showcase",
            Stage::SegmentTest => "segment_test",
            Stage::Volume => "volume",
        }
    }

    /// Every stage, in the order of their numbers.
    pub const ALL: [Stage; 8] = [
        Stage::Stratified,
        Stage::Relaxed,
        Stage::Refine,
        Stage::VarianceSearch,
        Stage::Validate,
        Stage::Showcase,
        Stage::SegmentTest,
        Stage::Volume,
    ];

    /// The stage numbered `n` (its `StreamKey::stage`).
    pub fn from_number(n: u64) -> Option<Stage> {
        Stage::ALL.get(usize::try_from(n).ok()?).copied()
    }
}

/// Observers, stores and checkpoints attach here.
pub trait RunHooks {
    /// Stored outcomes for this batch, if any; they are used instead of evaluating.
    fn replay(&mut self, key: &StreamKey, thetas: &[Vec<f64>]) -> Result<Option<Vec<Outcome>>> {
        let _ = (key, thetas);
        Ok(None)
    }
    /// Called once a batch has been evaluated, before its outcomes are used.
    fn record(&mut self, key: &StreamKey, thetas: &[Vec<f64>], outcomes: &[Outcome]) -> Result<()> {
        let _ = (key, thetas, outcomes);
        Ok(())
    }
    /// Progress.
    fn event(&mut self, event: &Event) {
        let _ = event;
    }
    /// Whether the candidates of a round may be built at the same time with these hooks
    /// (`PipelineParams::concurrent_candidates`; the hooks still see every call in plan
    /// order, one at a time). Hooks that pair a replay with the evaluation that follows it (to
    /// tell the evaluator which batch comes next) return `false`: the candidates are then built
    /// one after another, with the same results. Default `true`.
    fn concurrent(&self) -> bool {
        true
    }
}

/// Hooks that do nothing.
pub struct NoHooks;
impl RunHooks for NoHooks {}

/// A progress event. More variants may be added.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Event {
    /// A stage begins (for model stages, of candidate (m, k); 0 otherwise).
    StageStarted {
        /// The stage.
        stage: Stage,
        /// PCA dimension of the candidate, 0 outside model building.
        m: usize,
        /// Gaussians of the candidate, 0 outside model building.
        k: usize,
        /// Evaluations the stage expects to make, when known.
        planned: Option<u64>,
    },
    /// A batch has been evaluated (or replayed from a store).
    Batch {
        /// The batch's key.
        key: StreamKey,
        /// Evaluations of the whole run so far.
        evaluations: u64,
        /// Successes of the whole run so far.
        successes: u64,
        /// Size of this batch.
        batch_evaluations: usize,
        /// Successes in this batch.
        batch_successes: usize,
        /// Whether the outcomes came from [`RunHooks::replay`].
        replayed: bool,
    },
    /// A candidate model is finished (kept or discarded).
    CandidateFinished {
        /// PCA dimension.
        m: usize,
        /// Gaussians.
        k: usize,
        /// The variance scale found.
        r: f64,
        /// Success rate measured on fresh samples at r.
        success_rate: f64,
        /// Why it was discarded, if it was.
        discarded: Option<String>,
    },
    /// Something the user should read in the log.
    Message(String),
}

/// One candidate model GMM_{m,k} after refinement and variance reduction.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// PCA dimension m.
    pub m: usize,
    /// Number of Gaussians k.
    pub k: usize,
    /// Variance scale r found by the binary search.
    pub r: f64,
    /// Squared distance SS to the test set (§3.5.1) under the run's reading of Σ_lost; `None`
    /// for discarded models.
    pub squared_distance: Option<f64>,
    /// SS with Σ_lost = diag(σ̄) (standard deviations); `None` for discarded models.
    pub squared_distance_std: Option<f64>,
    /// SS with Σ_lost = diag(σ̄²) (variances); `None` for discarded models.
    pub squared_distance_variance: Option<f64>,
    /// Mean log-density under the model as sampled ([`log_likelihood`]) of the held-out step-1
    /// successes (log-likelihood selection) or of Θ_test (SS selection); `None` for
    /// discarded models, −∞ when m < d.
    pub log_likelihood: Option<f64>,
    /// Success rate of fresh samples at r (the mean over every evaluation, repeats included).
    pub success_rate: f64,
    /// The 95 % Wilson interval of `success_rate` ([`crate::stats::binomial`]); the candidate
    /// was accepted when its lower end reaches c_succ_rate − ε_succ.
    pub success_interval: crate::stats::RateInterval,
    /// Why the model was discarded, `None` if kept.
    pub discarded: Option<String>,
    /// Evaluations spent building this candidate.
    pub evaluations: u64,
    /// Refinement iterations (calls of BuildModelOnPCA).
    pub refine_iterations: usize,
    /// The model itself, as written to a family file.
    pub family: crate::family::Family,
    /// The model as fitted and scaled, in the PCA and component order the scores use.
    model: Model,
}

impl Candidate {
    /// The model as fitted and scaled (before the family file's canonical order).
    pub fn model(&self) -> &Model {
        &self.model
    }
}

/// Evaluations, successes and wall time of one stage over the whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct StageSummary {
    /// The stage.
    pub stage: Stage,
    /// Evaluations made in it.
    pub evaluations: u64,
    /// Successes among them.
    pub successes: u64,
    /// Wall time (not part of any deterministic output).
    pub seconds: f64,
}

/// What a run produces.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Every candidate in the order built.
    pub candidates: Vec<Candidate>,
    /// Index of the winner in `candidates`; `None` when no candidate reached the target.
    pub best: Option<usize>,
    /// Evaluations of the run.
    pub evaluations: u64,
    /// Successes of the run.
    pub successes: u64,
    /// Size of the test set Θ_test.
    pub test_set_size: usize,
    /// Per-stage totals.
    pub stages: Vec<StageSummary>,
    /// Successes of step 1 (Θ_initial).
    pub initial_successes: usize,
    /// The test set Θ_test (rows of d).
    pub test_set: nalgebra::DMatrix<f64>,
    /// The success volume estimated around the model handed out ([`volume`]); `None` when
    /// `volume.evaluations` is 0 or there is no model.
    pub volume: Option<Volume>,
}

impl RunResult {
    /// The winning candidate, if any.
    pub fn best_candidate(&self) -> Option<&Candidate> {
        self.best.map(|i| &self.candidates[i])
    }

    /// The model a run hands out: the winner, or, when no candidate reached the target, the
    /// candidate whose success rate came closest (first on ties); `None` without candidates.
    pub fn model_candidate(&self) -> Option<&Candidate> {
        self.best_candidate().or_else(|| {
            let mut best: Option<&Candidate> = None;
            for c in &self.candidates {
                if best.is_none_or(|b| c.success_rate > b.success_rate) {
                    best = Some(c);
                }
            }
            best
        })
    }

    /// Whether the model handed out reached the success target.
    pub fn target_met(&self) -> bool {
        self.best.is_some()
    }

    /// The highest success rate any candidate reached (0 without candidates).
    pub fn best_rate_seen(&self) -> f64 {
        self.candidates
            .iter()
            .map(|c| c.success_rate)
            .fold(0.0, f64::max)
    }

    /// The winner, or an error that says no model reached the target, the best rate seen and
    /// what to change.
    pub fn require_best(&self, params: &PipelineParams) -> Result<&Candidate> {
        self.best_candidate().ok_or_else(|| {
            if self.candidates.is_empty() {
                Error::NoCandidate
            } else {
                Error::TargetMissed {
                    target: params.c_succ_rate,
                    tolerance: params.eps_succ,
                    r_min: params.r_min,
                    best_rate: self.best_rate_seen(),
                    candidates: self.candidates.len(),
                }
            }
        })
    }
}

/// The default variant's groups of step 1 (the segment test, [`groups::find`]); `None` for the
/// `paper` variant and when the test finds fewer than two groups.
///
/// Errors: a failing evaluator or hook.
pub fn find_groups(ctx: &mut Executor, initial: &Initial) -> Result<Option<Groups>> {
    match ctx.params.variant {
        Variant::Manifam => groups::find(ctx, &initial.successes),
        Variant::Paper => Ok(None),
    }
}

/// Runs the method: step 1, every candidate of the plan, selection (see the module docs). The
/// steps are public; this is their driver.
///
/// Errors: invalid parameters; fewer than two successes in step 1 ([`Error::TooFewSuccesses`]); a failing evaluator
/// or hook. A run in which no candidate reaches the target is not an error: it returns
/// `best = None` (see [`RunResult::require_best`]).
///
/// Called from outside a rayon pool, the run moves onto a worker of the global pool first: its
/// many short parallel sections then start on a worker instead of each handing its work over from
/// this thread and sleeping until it is done, which doubled the time of small runs.
pub fn run(
    space: &ParamSpace,
    evaluator: &dyn Evaluator,
    params: &PipelineParams,
    seed: u64,
    task: &str,
    hooks: &mut (dyn RunHooks + Send),
) -> Result<RunResult> {
    if rayon::current_thread_index().is_none() {
        // On a worker the check fails, so this recurses once.
        return rayon::scope(|_| run(space, evaluator, params, seed, task, hooks));
    }
    let params = params.check(space.dim())?;
    let mut ctx = Executor::new(space, evaluator, &params, seed, task, hooks)?;
    let initial = collect(&mut ctx)?;
    let groups = find_groups(&mut ctx, &initial)?;
    let candidates = build_candidates(&mut ctx, &initial, groups.as_ref())?;
    let mut selected = select(&mut ctx, &initial, candidates);
    showcase(&mut ctx, &selected)?;
    let volume = volume::estimate_selected(&mut ctx, &initial, &mut selected)?;
    let mut result = ctx.finish(&initial, selected);
    result.volume = volume;
    Ok(result)
}
