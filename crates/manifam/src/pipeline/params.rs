//! Hyper-parameters of the pipeline, with the paper's names (Algorithm 1's inputs) and one place
//! that validates them ([`PipelineParams::validate`]).
//!
//! The CLI's TOML `[pipeline]` table deserialises straight into [`PipelineParams`]; every field
//! is optional there and unknown keys are rejected.
//!
//! ## The (m, k) plan when `m_set` / `k_set` are empty
//! - `manifam` (default variant): M = {d}. A model with m < d has no spread in the d − m
//!   directions it drops, so its samples fill an m-dimensional slice of a full-dimensional
//!   region (docs/method.md, "Covering the region").
//! - `paper`: M(d): for d ≥ 10, the odd values 3, 5, 7, … up to d − 3; for d < 10, every m from
//!   max(1, d − 5) to d. If that gives more than `max_m_values` values, that many are kept, evenly
//!   spaced and including both ends. For d = 16 this is {3, 5, 7, 9, 11, 13}, the paper's line.
//!   Every m satisfies 1 ≤ m ≤ d.
//! - K = {5, 7, 9, 11}; the line search over m uses `k_first` (default 7 when K holds it, else the
//!   middle of K), then searches K at the best m (§3.5). For d = 16 this is the paper's plan of
//!   Table 2, 2D simulation A: nine candidates.

use crate::error::{Error, Result};
use crate::stats::Downsampler;
use serde::{Deserialize, Serialize};

/// Which algorithm runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// manifam's default: Metropolis chains uniform on the success set instead of one relaxed
    /// Gaussian, stratified exploration that continues while new regions keep appearing,
    /// farthest-point downsampling, and a segment test that groups the step-1 successes so that
    /// every model's basis keeps the directions between the groups (`group_centres`).
    #[default]
    Manifam,
    /// Algorithms 1 and 2 as the paper writes them (one relaxed Gaussian, max-std downsampling,
    /// the literal standard-deviation reading of Σ_lost).
    Paper,
}

/// How candidates (m, k) are chosen (§3.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SearchPlan {
    /// The paper's line search: over m at k = `k_first`, then over k at the best m (when no m
    /// reaches the target, at the m whose success rate came closest).
    #[default]
    Line,
    /// Every (m, k) in M × K.
    Grid,
}

/// Stratified design of step 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Design {
    /// Latin hypercube: each batch is one Latin hypercube of its size.
    #[default]
    Lhs,
    /// Owen-scrambled Sobol points (Burley's hash-based scrambling), one sequence over the whole
    /// stratified stage; d ≤ 256.
    Sobol,
}

/// How Σ_lost of the out-of-model term of SS (§3.5.1) is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistanceReading {
    /// Σ_lost = diag(σ̄), σ̄ the standard deviations, as printed: a point's out-of-model term is
    /// Σⱼ (gⱼ − μ̄ⱼ)² / σ̄ⱼ, so losing a wide direction costs more.
    Std,
    /// Σ_lost = diag(σ̄²), a true Mahalanobis distance: the out-of-model term sums to exactly
    /// n_test·(d − m) over the test set, whatever the data.
    Variance,
}

/// How step 3 picks the winner among the candidates that reached the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// The smallest squared distance SS to Θ_test (§3.5.1), the paper's rule.
    SquaredDistance,
    /// The largest mean log-density of Θ_test under the model as sampled (a normalised
    /// d-dimensional density; candidates with m < d have none and rank last, SS orders them).
    LogLikelihood,
}

/// Hyper-parameters of [`super::run`]. Defaults are in each field's documentation; counts are
/// numbers of θ (evaluations) unless said otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineParams {
    /// `manifam` (default) or `paper`.
    pub variant: Variant,
    /// Stratified design: `lhs` (default) or `sobol`.
    pub design: Design,
    /// Stratified samples of step 1's first round. Default 10 000.
    pub n_stratified: usize,
    /// Cap on stratified samples over all rounds (more rounds run while fewer than 2 successes
    /// are known, and, for `manifam`, while a round finds a new region or fewer than
    /// `min_stratified_successes` successes are known, up to `max_explore_stratified`).
    /// Default 80 000.
    pub max_stratified: usize,
    /// `manifam` only: stratified θ always spent before exploration may stop. A mode holding
    /// 10⁻⁴ of Ω (the small ball of `balls8`) is missed by 20 000 uniform θ with probability
    /// e⁻² ≈ 0.14 and by 40 000 with e⁻⁴ ≈ 0.02. Capped by `max_explore_stratified` and
    /// `max_stratified`. Default 40 000.
    pub min_stratified: usize,
    /// `manifam` only: cap on the stratified θ that the exploration rules (a second round,
    /// `min_stratified`, `min_stratified_successes`, rounds that find a new region) may spend;
    /// past it rounds run only while fewer than 2 successes are known (up to
    /// `max_stratified`). Where under 0.2 % of Ω succeeds the success count rule would spend
    /// all of `max_stratified`; the θ past 60 000 buy the relaxed chains a third more moves
    /// per success kept (`chain_thinning` 3 instead of 2), which covers more of the region
    /// within the same budget (docs/method.md, "Covering the region"). At least
    /// `n_stratified`. Default 60 000.
    pub max_explore_stratified: usize,
    /// `manifam` only: stratified rounds continue, up to `max_stratified`, until this many
    /// stratified successes are known. The successes of uniform θ fall in each mode in
    /// proportion to its share q of the success volume, so a mode is missed with probability
    /// ≈ e^(−q·n): with 100, e⁻¹⁰ ≈ 5 · 10⁻⁵ for a 10 % mode, whatever fraction of Ω succeeds
    /// (a fixed θ count misses a 10 % mode of a region holding 0.12 % of Ω with probability
    /// e⁻⁴·⁸ at 40 000 θ). 0 turns the rule off. Default 100.
    pub min_stratified_successes: usize,
    /// n_initial: successes to collect in step 1 before building models; default by variant:
    /// 1 000 for `paper` (the paper's value), 2 500 for `manifam`, whose chains start from the
    /// few stratified successes and need the longer walk (with `chain_thinning`) to spread over
    /// the region (docs/method.md, "Covering the region"). Read it through
    /// [`PipelineParams::n_initial`].
    pub n_initial: Option<usize>,
    /// n_sample: samples per relaxed-Gaussian iteration. Default 1 000.
    pub n_sample: usize,
    /// s: covariance scale of the relaxed Gaussians N(μ, sΣ) (§3.3). Default 2.
    pub s: f64,
    /// Budget of step 1 (stratified plus relaxed evaluations). If it runs out before n_initial
    /// successes, the run goes on with what it has (and says so). Default 300 000.
    pub max_initial_evaluations: u64,
    /// `manifam` only: cap on the relaxed proposal's centres per iteration. Default 64.
    pub relaxed_centres: usize,
    /// `manifam` only: each relaxed chain keeps every `chain_thinning`-th state it moves to as a
    /// step-1 success; the states between are evaluated (and counted) but not kept, so the
    /// chains walk that many times farther per success kept and spread farther from the
    /// stratified successes they start from (docs/method.md, "Covering the region"). 1 keeps
    /// every state. Default 3.
    pub chain_thinning: usize,
    /// `manifam` only: centres of the segment test that groups the step-1 successes (each
    /// joined to its `segment_test.neighbours` nearest centres, `segment_test.segment_points`
    /// evaluations per edge); the directions separating the groups lead every model's basis.
    /// 0 turns the test off. Default 100.
    pub group_centres: usize,
    /// `manifam` only: the segment test's tuning (module `groups`).
    pub segment_test: SegmentTestParams,
    /// M: PCA dimensions to try; empty (default) adapts to d (module docs).
    pub m_set: Vec<usize>,
    /// K: numbers of Gaussians to try; empty (default) means {5, 7, 9, 11}.
    pub k_set: Vec<usize>,
    /// k of the line search over m; default 7 if K holds it, else the middle value of K.
    pub k_first: Option<usize>,
    /// How many m values the adaptive M keeps at most. Default 6.
    pub max_m_values: usize,
    /// Search plan: `line` (default, §3.5) or `grid`.
    pub search: SearchPlan,
    /// n_sub: size of each downsample in BuildModelOnPCA (Algorithm 2). Default 1 000.
    pub n_sub: usize,
    /// Cap on the points PCA and EM see; a larger Θ is downsampled to it first. Default 4 000.
    pub max_fit_points: usize,
    /// Samples drawn from each inverse model (one refinement iteration). Default 1 000.
    pub n_refine: usize,
    /// Cap on refinement iterations (calls of BuildModelOnPCA) per candidate; default by
    /// variant: 4 for `paper`, 1 for `manifam`: the model is fitted to the step-1 successes
    /// alone and no inverse-model draws are evaluated (its weights come from the success
    /// volume, not from refinement; a second fit covered no more, so the evaluations go to
    /// step 1 instead; docs/method.md, "Covering the region"). Read it through
    /// [`PipelineParams::max_refine_iterations`].
    pub max_refine_iterations: Option<usize>,
    /// ε_w_std: refinement stops when max |wᵢ − 1/k| < ε_w_std. Default 0.02.
    pub eps_w_std: f64,
    /// ε_w_diff: refinement stops when the sorted weights moved less than this in total
    /// (Σ |sort(w_old)ᵢ − sort(w_new)ᵢ|). Default 0.01.
    pub eps_w_diff: f64,
    /// c_succ_rate: target success rate of the final models. Default 0.97 (the paper's 2-D runs).
    pub c_succ_rate: f64,
    /// ε_succ: tolerance on the success rate. Default 0.02.
    pub eps_succ: f64,
    /// Smallest variance scale r tried; a model that misses the target at r_min is discarded
    /// (§3.4.3). Default 0.2.
    pub r_min: f64,
    /// Largest variance scale r (the fitted covariances). Default 1.
    pub r_max: f64,
    /// Samples per probe of the binary search over r. Default 400.
    pub n_probe: usize,
    /// Probes per binary search, counting the ones at r_max and r_min. Default 8.
    pub max_probes: usize,
    /// Fresh samples at the chosen r that measure each candidate's success rate. Default 1 000.
    pub n_validate: usize,
    /// Validation batches per candidate: a validation below c_succ_rate − ε_succ sends the
    /// search below r, at most this many times in all. Default 3.
    pub max_validations: usize,
    /// |Θ_test|: size of the downsampled test set of step 3. Default 1 000.
    pub n_test: usize,
    /// Downsampling rule; default by variant: `farthest_point` for manifam (measured, see
    /// docs/method.md), `max_std` for paper.
    pub downsampler: Option<Downsampler>,
    /// Selection rule of step 3; default by variant: `log_likelihood` for manifam,
    /// `squared_distance` for paper. SS is computed and reported either way.
    pub selection: Option<Selection>,
    /// Reading of Σ_lost in SS; default by variant (`std`, the literal formula, for both; see
    /// docs/method.md for the measurement).
    pub distance: Option<DistanceReading>,
    /// Evaluations per batch (the unit of replay and record). Default 1 000.
    pub batch_size: usize,
    /// Samples from the winner at r = 1, for figures (stage `showcase`); 0 skips. Default 1 000.
    pub n_showcase: usize,
    /// Budget on the search's evaluations; no new candidate starts once it is spent. 0
    /// (default): none. A candidate is built when the evaluations of step 1 and of the
    /// candidates before it in plan order are below the budget, whatever `concurrent_candidates`
    /// (see there). The volume estimate is not under this budget: it spends its own
    /// `volume.evaluations` after the search, also when the budget cut the search short, so a
    /// run's total is at most about `max_evaluations + volume.evaluations`.
    pub max_evaluations: u64,
    /// Candidates of one round built at the same time, each on its own thread of the pool with
    /// its own streams; ≥ 1. Default 6: the largest round of the default plans (the `paper`
    /// variant's line over at most `max_m_values` = 6 m; the `manifam` variant's second round
    /// has 3), so each default round is built at once. 1 builds them one after another. Results,
    /// counters, events and the run store's rows are the same, in the same order, for every
    /// value: a candidate's records and events reach the hooks once every candidate before it in
    /// plan order has finished. Each candidate in flight holds one batch out at a time and one
    /// pool thread while its batch is out: the batches in flight are at most
    /// min(`concurrent_candidates`, threads). With `max_evaluations`, candidates after the one
    /// that spends the budget may already have started: they stop at their next batch and what
    /// they evaluated is dropped (not counted, recorded or reported).
    /// Hooks that announce each batch's key to the evaluator build one at a time
    /// ([`super::RunHooks::concurrent`]).
    pub concurrent_candidates: usize,
    /// EM iteration cap per fit. Default 100.
    pub gmm_max_iter: usize,
    /// EM restarts per fit. Default 1.
    pub gmm_n_init: usize,
    /// Regulariser added to every EM covariance diagonal, in units of the squared mean width of
    /// Ω. Default 1e-6.
    pub reg_covar: f64,
    /// The success-volume estimate after selection (`[pipeline.volume]`, stage `volume`).
    pub volume: VolumeParams,
    /// R: evaluations of each θ, for evaluators whose outcome is random (≥ 1; default 1).
    /// Each batch hands the evaluator every θ R times in a row, each repeat with its own seed
    /// ([`crate::batch`]); the store records every evaluation. Success rates are the mean over
    /// all evaluations; a θ counts as a success (for fitting and Θ_all) when at least half its
    /// repeats succeed. Written only when it is not 1, so configs without it read as before.
    #[serde(skip_serializing_if = "is_one")]
    pub repeats: usize,
}

fn is_one(v: &usize) -> bool {
    *v == 1
}

/// Tuning of the segment test that groups step 1's successes (`manifam` variant; the steps
/// are in the module docs of `groups`). Counts are of centres, edges or segments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentTestParams {
    /// Nearest centres each centre is joined to. Default 8.
    pub neighbours: usize,
    /// Points evaluated on each segment, at t = 1/(n+1), …, n/(n+1) between its ends; a
    /// segment passes when all succeed (a gap covering a fraction f of a segment is missed with
    /// probability below 1 − n·f for f < 1/(n+1)). Default 7.
    pub segment_points: usize,
    /// Triangles of passing segments an edge must close to link its ends. Default 2.
    pub triangles: usize,
    /// Passing segments from a lone centre into one component that join it to that
    /// component. Default 2.
    pub single_links: usize,
    /// Components (largest first) compared pairwise for joining. Default 16.
    pub merge_components: usize,
    /// Segments tested between two components (their closest centres); a majority joins
    /// them. Default 6.
    pub merge_segments: usize,
    /// A separating direction is kept when its between-group scatter is at least this fraction
    /// of the largest (small fragments close to the rest add none). Default 0.05.
    pub min_scatter_ratio: f64,
    /// Every this-many-th neighbour segment is tested first; the test stops there when those
    /// show clearly fewer than half pass. Default 4.
    pub first_stride: usize,
    /// Fewest first segments on which the test may stop early. Default 64.
    pub min_first_segments: usize,
}

impl Default for SegmentTestParams {
    fn default() -> Self {
        SegmentTestParams {
            neighbours: 8,
            segment_points: 7,
            triangles: 2,
            single_links: 2,
            merge_components: 16,
            merge_segments: 6,
            min_scatter_ratio: 0.05,
            first_stride: 4,
            min_first_segments: 64,
        }
    }
}

impl SegmentTestParams {
    /// Checks every field; keys are named `pipeline.segment_test.…`.
    pub fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("neighbours", self.neighbours),
            ("segment_points", self.segment_points),
            ("triangles", self.triangles),
            ("single_links", self.single_links),
            ("merge_components", self.merge_components),
            ("merge_segments", self.merge_segments),
            ("first_stride", self.first_stride),
        ] {
            if v == 0 {
                return Err(invalid(
                    &format!("segment_test.{key}"),
                    format!("segment_test.{key} = 0: must be at least 1"),
                ));
            }
        }
        if !(self.min_scatter_ratio >= 0.0 && self.min_scatter_ratio < 1.0) {
            return Err(invalid(
                "segment_test.min_scatter_ratio",
                format!(
                    "segment_test.min_scatter_ratio = {}: must lie in [0, 1)",
                    self.min_scatter_ratio
                ),
            ));
        }
        Ok(())
    }
}

/// Parameters of the volume estimate (`[pipeline.volume]` in a run configuration; the method is
/// in the module docs of `volume`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VolumeParams {
    /// Extra evaluations spent on the estimate; 0 turns the estimate off. Default 20 000.
    pub evaluations: usize,
    /// Share α of the draws taken uniformly from Ω (the defensive part), in (0, 1).
    /// Default 0.3: every weight is at most 1/α ≈ 3.3.
    pub uniform_share: f64,
    /// Factors on the model's fitted covariances (before the variance scale r), one copy of the
    /// model's mixture per factor, sharing the non-uniform draws equally; each > 0. Defaults to
    /// 2, 4, 8 and 16 (measured in docs/method.md, "The success volume").
    pub scales: Vec<f64>,
    /// Share of the draws taken from the parts fitted to step 1's successes (a Gaussian or a
    /// product of histograms per group of successes), in [0, 1) with `uniform_share +
    /// fitted_share < 1`; the rest go to the model's Gaussians widened by `scales`. Default 0:
    /// the widened model alone. 0.4 narrows the interval on four of the five test tasks but
    /// held the truth in only 17 of 20 seeds on one (docs/method.md, "The success volume").
    pub fitted_share: f64,
    /// The estimator: `mixture` (importance sampling from the defensive mixture alone) or
    /// `covering` (the mixture with one more part, uniform on a covering of step 1's successes
    /// whose volume is measured without evaluations). The default is `mixture` (both measured
    /// in docs/method.md, "The success volume").
    pub method: VolumeMethod,
    /// With `method = "covering"`: share of the draws taken uniformly on the covering, > 0 and
    /// with `uniform_share + fitted_share + covering_share < 1` (the widened model keeps the
    /// rest). Default 0.5.
    pub covering_share: f64,
}

/// The volume estimator (`[pipeline.volume] method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VolumeMethod {
    /// Defensive importance sampling from the widened model (and fitted parts).
    #[default]
    Mixture,
    /// The mixture with a part uniform on a covering of step 1's successes.
    Covering,
}

impl Default for VolumeParams {
    fn default() -> Self {
        VolumeParams {
            evaluations: 20_000,
            uniform_share: 0.3,
            scales: vec![2.0, 4.0, 8.0, 16.0],
            fitted_share: 0.0,
            method: VolumeMethod::Mixture,
            covering_share: 0.5,
        }
    }
}

impl VolumeParams {
    /// Checks every field; keys are named `pipeline.volume.…`.
    pub fn validate(&self) -> Result<()> {
        if !(self.uniform_share > 0.0 && self.uniform_share < 1.0) {
            return Err(invalid(
                "volume.uniform_share",
                format!(
                    "volume.uniform_share = {}: must lie strictly between 0 and 1",
                    self.uniform_share
                ),
            ));
        }
        if !(self.fitted_share >= 0.0 && self.uniform_share + self.fitted_share < 1.0) {
            return Err(invalid(
                "volume.fitted_share",
                format!(
                    "volume.fitted_share = {} with uniform_share = {}: must be ≥ 0 and leave a share to the widened model (uniform_share + fitted_share < 1)",
                    self.fitted_share, self.uniform_share
                ),
            ));
        }
        let widened = 1.0 - self.uniform_share - self.fitted_share - self.covering_share;
        let covering = self.method == VolumeMethod::Covering;
        if !(self.covering_share > 0.0 && self.covering_share < 1.0 && (!covering || widened > 0.0))
        {
            return Err(invalid(
                "volume.covering_share",
                format!(
                    "volume.covering_share = {} with uniform_share = {} and fitted_share = {}: must lie in (0, 1) and, with method = \"covering\", leave a share to the widened model (the three sum to less than 1)",
                    self.covering_share, self.uniform_share, self.fitted_share
                ),
            ));
        }
        if self.scales.is_empty() {
            return Err(invalid(
                "volume.scales",
                "volume.scales is empty: give at least one factor, e.g. [2.0, 4.0, 8.0, 16.0]"
                    .into(),
            ));
        }
        if let Some(s) = self.scales.iter().find(|s| !(**s > 0.0 && s.is_finite())) {
            return Err(invalid(
                "volume.scales",
                format!("volume.scales holds {s}: every factor must be a finite number > 0"),
            ));
        }
        let uniform = (self.evaluations as f64 * self.uniform_share).round();
        if self.evaluations > 0 && (self.evaluations < 100 || uniform < 10.0) {
            return Err(invalid(
                "volume.evaluations",
                format!(
                    "volume.evaluations = {}: too few for an estimate with {uniform} uniform draws; use at least 1000, or 0 to skip the estimate",
                    self.evaluations
                ),
            ));
        }
        Ok(())
    }
}

impl Default for PipelineParams {
    fn default() -> Self {
        PipelineParams {
            variant: Variant::Manifam,
            design: Design::Lhs,
            n_stratified: 10_000,
            max_stratified: 80_000,
            min_stratified: 40_000,
            max_explore_stratified: 60_000,
            min_stratified_successes: 100,
            n_initial: None,
            n_sample: 1_000,
            s: 2.0,
            max_initial_evaluations: 300_000,
            relaxed_centres: 64,
            chain_thinning: 3,
            group_centres: 100,
            segment_test: SegmentTestParams::default(),
            m_set: Vec::new(),
            k_set: Vec::new(),
            k_first: None,
            max_m_values: 6,
            search: SearchPlan::Line,
            n_sub: 1_000,
            max_fit_points: 4_000,
            n_refine: 1_000,
            max_refine_iterations: None,
            eps_w_std: 0.02,
            eps_w_diff: 0.01,
            c_succ_rate: 0.97,
            eps_succ: 0.02,
            r_min: 0.2,
            r_max: 1.0,
            n_probe: 400,
            max_probes: 8,
            n_validate: 1_000,
            max_validations: 3,
            n_test: 1_000,
            downsampler: None,
            selection: None,
            distance: None,
            batch_size: 1_000,
            n_showcase: 1_000,
            max_evaluations: 0,
            concurrent_candidates: 6,
            gmm_max_iter: 100,
            gmm_n_init: 1,
            reg_covar: 1e-6,
            volume: VolumeParams::default(),
            repeats: 1,
        }
    }
}

/// Parameters checked for a space of one dimension ([`PipelineParams::check`]); read through
/// `Deref`. They cannot be changed: check a new [`PipelineParams`] to run with others.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedParams {
    params: PipelineParams,
    dim: usize,
}

impl CheckedParams {
    /// The dimension d of Ω they were checked for.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The parameters, unchecked again.
    pub fn into_inner(self) -> PipelineParams {
        self.params
    }
}

impl std::ops::Deref for CheckedParams {
    type Target = PipelineParams;
    fn deref(&self) -> &PipelineParams {
        &self.params
    }
}

fn invalid(key: &str, msg: String) -> Error {
    Error::invalid(format!("pipeline.{key}"), msg)
}

impl PipelineParams {
    /// The paper's algorithm with the other defaults.
    pub fn paper() -> Self {
        PipelineParams {
            variant: Variant::Paper,
            ..Default::default()
        }
    }

    /// A small, fast configuration for smoke tests: two m values, k = 5, fewer samples
    /// everywhere (about 10 000 evaluations on a 16-D task, and 2 000 for the volume).
    pub fn quick() -> Self {
        PipelineParams {
            n_stratified: 2_000,
            max_stratified: 8_000,
            min_stratified: 4_000,
            min_stratified_successes: 0,
            n_initial: Some(300),
            // The quick step 1 keeps every 2nd chain state: its 300 successes are a smoke
            // test's, not the measured default's 2 500 of every 3rd.
            chain_thinning: 2,
            n_sample: 400,
            max_initial_evaluations: 20_000,
            k_set: vec![5],
            max_m_values: 2,
            n_sub: 300,
            max_fit_points: 1_200,
            n_refine: 400,
            max_refine_iterations: Some(2),
            n_probe: 150,
            max_probes: 5,
            n_validate: 300,
            n_test: 300,
            batch_size: 500,
            n_showcase: 100,
            volume: VolumeParams {
                evaluations: 2_000,
                ..VolumeParams::default()
            },
            ..Default::default()
        }
    }

    /// n_initial in use (see the field).
    pub fn n_initial(&self) -> usize {
        self.n_initial.unwrap_or(match self.variant {
            Variant::Manifam => 2_500,
            Variant::Paper => 1_000,
        })
    }

    /// The cap on refinement iterations in use (see the field).
    pub fn max_refine_iterations(&self) -> usize {
        self.max_refine_iterations.unwrap_or(match self.variant {
            Variant::Manifam => 1,
            Variant::Paper => 4,
        })
    }

    /// The downsampler in use.
    pub fn downsampler(&self) -> Downsampler {
        self.downsampler.unwrap_or(match self.variant {
            Variant::Manifam => Downsampler::FarthestPoint,
            Variant::Paper => Downsampler::MaxStd,
        })
    }

    /// The selection rule in use.
    pub fn selection(&self) -> Selection {
        self.selection.unwrap_or(match self.variant {
            Variant::Manifam => Selection::LogLikelihood,
            Variant::Paper => Selection::SquaredDistance,
        })
    }

    /// The reading of Σ_lost in use.
    pub fn distance(&self) -> DistanceReading {
        self.distance.unwrap_or(DistanceReading::Std)
    }

    /// M for dimension d (module docs).
    pub fn m_values(&self, d: usize) -> Vec<usize> {
        if !self.m_set.is_empty() {
            return self.m_set.clone();
        }
        if self.variant == Variant::Manifam {
            return vec![d];
        }
        let all: Vec<usize> = if d >= 10 {
            (3..=d - 3).step_by(2).collect()
        } else {
            (d.saturating_sub(5).max(1)..=d).collect()
        };
        let n = self.max_m_values.max(1);
        if all.len() <= n {
            return all;
        }
        if n == 1 {
            return vec![all[all.len() / 2]];
        }
        let mut out: Vec<usize> = (0..n)
            .map(|i| all[(i * (all.len() - 1) + (n - 1) / 2) / (n - 1)])
            .collect();
        out.dedup();
        out
    }

    /// K.
    pub fn k_values(&self) -> Vec<usize> {
        if self.k_set.is_empty() {
            vec![5, 7, 9, 11]
        } else {
            self.k_set.clone()
        }
    }

    /// k of the line search over m.
    pub fn first_k(&self) -> usize {
        let ks = self.k_values();
        self.k_first.unwrap_or(if ks.contains(&7) {
            7
        } else {
            ks[(ks.len() - 1) / 2]
        })
    }

    /// Checks every field for a space of dimension `d` ([`PipelineParams::validate`]) and returns
    /// an owned checked copy: the only way into the pipeline's steps ([`super::Executor::new`]).
    pub fn check(&self, d: usize) -> Result<CheckedParams> {
        self.validate(d)?;
        Ok(CheckedParams {
            params: self.clone(),
            dim: d,
        })
    }

    /// Checks every field for a space of dimension `d`; each rejected value gives an
    /// [`Error::Invalid`] naming the key, the value and what is allowed.
    pub fn validate(&self, d: usize) -> Result<()> {
        self.validate_step1()?;
        self.segment_test.validate()?;
        self.volume.validate()?;
        self.validate_plan(d)?;
        self.validate_models()?;
        self.validate_variance_search()?;
        self.validate_fits_and_batches(d)
    }

    /// Step 1: stratified and relaxed sampling, the segment test's centres.
    fn validate_step1(&self) -> Result<()> {
        at_least("n_stratified", self.n_stratified as u64, 1)?;
        if self.max_stratified < self.n_stratified {
            return Err(invalid(
                "max_stratified",
                format!("max_stratified = {} is below n_stratified = {}: raise it to at least n_stratified", self.max_stratified, self.n_stratified),
            ));
        }
        if self.max_stratified > u32::MAX as usize {
            return Err(invalid(
                "max_stratified",
                format!(
                    "max_stratified = {}: at most {}",
                    self.max_stratified,
                    u32::MAX
                ),
            ));
        }
        if self.max_explore_stratified < self.n_stratified {
            return Err(invalid(
                "max_explore_stratified",
                format!("max_explore_stratified = {} is below n_stratified = {}: raise it to at least n_stratified (the first round always runs)", self.max_explore_stratified, self.n_stratified),
            ));
        }
        at_least("n_initial", self.n_initial() as u64, 2)?;
        at_least("n_sample", self.n_sample as u64, 1)?;
        if !(self.s.is_finite() && self.s >= 1.0) {
            return Err(invalid(
                "s",
                format!(
                    "s = {}: the relaxation must be a number ≥ 1 (the paper uses 2)",
                    self.s
                ),
            ));
        }
        if self.max_initial_evaluations < self.n_stratified as u64 {
            return Err(invalid(
                "max_initial_evaluations",
                format!(
                    "max_initial_evaluations = {} is below n_stratified = {}",
                    self.max_initial_evaluations, self.n_stratified
                ),
            ));
        }
        at_least("relaxed_centres", self.relaxed_centres as u64, 1)?;
        at_least("chain_thinning", self.chain_thinning as u64, 1)?;
        if self.group_centres == 1 {
            return Err(invalid(
                "group_centres",
                "group_centres = 1: a segment test needs at least 2 centres (0 turns it off)"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The (m, k) plan.
    fn validate_plan(&self, d: usize) -> Result<()> {
        for &m in &self.m_set {
            if m == 0 || m > d {
                return Err(invalid(
                    "m_set",
                    format!("m_set holds {m}: every m must lie in 1..={d} (the dimension of Ω)"),
                ));
            }
        }
        for &k in &self.k_set {
            if k == 0 {
                return Err(invalid(
                    "k_set",
                    "k_set holds 0: every k must be at least 1".into(),
                ));
            }
        }
        for (key, set) in [("m_set", &self.m_set), ("k_set", &self.k_set)] {
            for (i, v) in set.iter().enumerate() {
                if set[..i].contains(v) {
                    return Err(invalid(
                        key,
                        format!("{key} holds {v} twice: list each value once"),
                    ));
                }
            }
        }
        if let Some(k) = self.k_first {
            if k == 0 {
                return Err(invalid("k_first", "k_first = 0: must be at least 1".into()));
            }
        }
        at_least("max_m_values", self.max_m_values as u64, 1)?;
        Ok(())
    }

    /// Refinement (Algorithm 2).
    fn validate_models(&self) -> Result<()> {
        at_least("n_sub", self.n_sub as u64, 2)?;
        if self.max_fit_points < self.n_sub {
            return Err(invalid(
                "max_fit_points",
                format!(
                    "max_fit_points = {} is below n_sub = {}: raise it to at least n_sub",
                    self.max_fit_points, self.n_sub
                ),
            ));
        }
        at_least("n_refine", self.n_refine as u64, 1)?;
        at_least(
            "max_refine_iterations",
            self.max_refine_iterations() as u64,
            1,
        )?;
        if !(self.eps_w_std > 0.0 && self.eps_w_std < 1.0) {
            return Err(invalid(
                "eps_w_std",
                format!("eps_w_std = {}: must lie in (0, 1)", self.eps_w_std),
            ));
        }
        if !(self.eps_w_diff >= 0.0 && self.eps_w_diff < 2.0) {
            return Err(invalid(
                "eps_w_diff",
                format!("eps_w_diff = {}: must lie in [0, 2)", self.eps_w_diff),
            ));
        }
        Ok(())
    }

    /// The target rate and the search over r.
    fn validate_variance_search(&self) -> Result<()> {
        if !(self.c_succ_rate > 0.0 && self.c_succ_rate <= 1.0) {
            return Err(invalid(
                "c_succ_rate",
                format!("c_succ_rate = {}: must lie in (0, 1]", self.c_succ_rate),
            ));
        }
        if !(self.eps_succ > 0.0 && self.eps_succ < self.c_succ_rate) {
            return Err(invalid(
                "eps_succ",
                format!(
                    "eps_succ = {}: must lie in (0, c_succ_rate = {})",
                    self.eps_succ, self.c_succ_rate
                ),
            ));
        }
        if !(self.r_max.is_finite() && self.r_max > 0.0) {
            return Err(invalid(
                "r_max",
                format!("r_max = {}: must be a positive number", self.r_max),
            ));
        }
        if !(self.r_min > 0.0 && self.r_min <= self.r_max) {
            return Err(invalid(
                "r_min",
                format!(
                    "r_min = {}: must lie in (0, r_max = {}]",
                    self.r_min, self.r_max
                ),
            ));
        }
        at_least("n_probe", self.n_probe as u64, 1)?;
        at_least("max_probes", self.max_probes as u64, 2)?;
        at_least("n_validate", self.n_validate as u64, 1)?;
        at_least("max_validations", self.max_validations as u64, 1)?;
        at_least("repeats", self.repeats as u64, 1)?;
        Ok(())
    }

    /// The test set, batches, EM and the stratified design.
    fn validate_fits_and_batches(&self, d: usize) -> Result<()> {
        at_least("n_test", self.n_test as u64, 1)?;
        at_least("batch_size", self.batch_size as u64, 1)?;
        at_least(
            "concurrent_candidates",
            self.concurrent_candidates as u64,
            1,
        )?;
        at_least("gmm_max_iter", self.gmm_max_iter as u64, 1)?;
        at_least("gmm_n_init", self.gmm_n_init as u64, 1)?;
        if !(self.reg_covar >= 0.0 && self.reg_covar.is_finite()) {
            return Err(invalid(
                "reg_covar",
                format!(
                    "reg_covar = {}: must be a finite number ≥ 0",
                    self.reg_covar
                ),
            ));
        }
        if self.design == Design::Sobol && d > 256 {
            return Err(invalid(
                "design",
                format!("design = \"sobol\" supports d ≤ 256, Ω has d = {d}: use \"lhs\""),
            ));
        }
        Ok(())
    }
}

/// An error unless `v` ≥ `min`.
fn at_least(key: &str, v: u64, min: u64) -> Result<()> {
    if v < min {
        Err(invalid(key, format!("{key} = {v}: must be at least {min}")))
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The numeric default each field's documentation states (`Default 10 000.`), read from
    /// this file, equals the field in `Default`: the docs cannot drift from the code.
    #[test]
    fn documented_defaults_are_the_defaults() {
        let source = include_str!("params.rs");
        let defaults = [
            (
                "PipelineParams",
                serde_json::to_value(PipelineParams::default()).unwrap(),
            ),
            (
                "SegmentTestParams",
                serde_json::to_value(SegmentTestParams::default()).unwrap(),
            ),
            (
                "VolumeParams",
                serde_json::to_value(VolumeParams::default()).unwrap(),
            ),
        ];
        let mut checked = 0;
        for (name, values) in defaults {
            let start = source.find(&format!("pub struct {name} {{")).unwrap();
            let body = &source[start..start + source[start..].find("\n}").unwrap()];
            let mut doc = String::new();
            for line in body.lines().map(str::trim) {
                if let Some(text) = line.strip_prefix("///") {
                    doc.push_str(text);
                    doc.push(' ');
                    continue;
                }
                if let Some(field) = line.strip_prefix("pub ").and_then(|l| l.split(':').next()) {
                    if let Some(at) = doc.find("Default ") {
                        let stated: String = doc[at + 8..]
                            .chars()
                            .take_while(|c| c.is_ascii_digit() || " .e-\u{2009}".contains(*c))
                            .filter(|c| !c.is_whitespace() && *c != '\u{2009}')
                            .collect();
                        let stated: f64 =
                            stated.trim_end_matches('.').parse().unwrap_or_else(|_| {
                                panic!("{name}.{field}: cannot read the default in {doc:?}")
                            });
                        let coded = values[field].as_f64().unwrap_or_else(|| {
                            panic!(
                                "{name}.{field}: documented as {stated}, coded as {}",
                                values[field]
                            )
                        });
                        assert_eq!(
                            stated, coded,
                            "{name}.{field}: documented default {stated}, coded {coded}"
                        );
                        checked += 1;
                    }
                    doc.clear();
                }
            }
        }
        assert!(checked >= 35, "only {checked} documented defaults found");
    }

    #[test]
    fn defaults_give_the_papers_plan_for_d16() {
        assert_eq!(PipelineParams::default().m_values(16), vec![16]);
        let p = PipelineParams::paper();
        assert_eq!(p.m_values(16), vec![3, 5, 7, 9, 11, 13]);
        assert_eq!(p.first_k(), 7);
        assert_eq!(p.k_values(), vec![5, 7, 9, 11]);
        assert!(p.validate(16).is_ok());
    }

    #[test]
    fn adaptive_m_never_exceeds_d() {
        let p = PipelineParams::paper();
        for d in 1..40 {
            let ms = p.m_values(d);
            assert!(!ms.is_empty() && ms.len() <= 6, "d = {d}: {ms:?}");
            assert!(ms.iter().all(|&m| m >= 1 && m <= d), "d = {d}: {ms:?}");
            assert!(ms.windows(2).all(|w| w[0] < w[1]), "d = {d}: {ms:?}");
        }
        assert_eq!(p.m_values(6), vec![1, 2, 3, 4, 5, 6]);
        let quick_paper = PipelineParams {
            variant: Variant::Paper,
            ..PipelineParams::quick()
        };
        assert_eq!(quick_paper.m_values(16), vec![3, 13]);
        assert_eq!(PipelineParams::quick().m_values(16), vec![16]);
    }

    #[test]
    fn toml_style_tables_deserialise_and_reject_unknown_keys() {
        let p: PipelineParams = serde_json::from_str(
            r#"{"variant": "paper", "m_set": [3, 5], "downsampler": "farthest_point"}"#,
        )
        .unwrap();
        assert_eq!(p.variant, Variant::Paper);
        assert_eq!(p.downsampler(), Downsampler::FarthestPoint);
        assert_eq!(p.n_initial(), 1_000);
        assert_eq!(PipelineParams::default().n_initial(), 2_500);
        assert_eq!(p.max_refine_iterations(), 4);
        assert_eq!(PipelineParams::default().max_refine_iterations(), 1);
        assert!(serde_json::from_str::<PipelineParams>(r#"{"n_intial": 5}"#).is_err());
        let back: PipelineParams =
            serde_json::from_str(&serde_json::to_string(&PipelineParams::quick()).unwrap())
                .unwrap();
        assert_eq!(back, PipelineParams::quick());
    }

    fn rejects(key: &str, f: impl Fn(&mut PipelineParams)) {
        let mut p = PipelineParams::default();
        f(&mut p);
        let e = p.validate(16).unwrap_err();
        let text = e.to_string();
        assert!(matches!(e, Error::Invalid { .. }), "{text}");
        assert!(text.contains(&format!("pipeline.{key}")), "{key}: {text}");
    }

    #[test]
    fn rejects_max_validations() {
        rejects("max_validations", |p| p.max_validations = 0);
    }
    #[test]
    fn rejects_segment_test_counts() {
        rejects("segment_test.neighbours", |p| p.segment_test.neighbours = 0);
        rejects("segment_test.segment_points", |p| {
            p.segment_test.segment_points = 0
        });
        rejects("segment_test.triangles", |p| p.segment_test.triangles = 0);
        rejects("segment_test.single_links", |p| {
            p.segment_test.single_links = 0
        });
        rejects("segment_test.merge_components", |p| {
            p.segment_test.merge_components = 0
        });
        rejects("segment_test.merge_segments", |p| {
            p.segment_test.merge_segments = 0
        });
        rejects("segment_test.first_stride", |p| {
            p.segment_test.first_stride = 0
        });
    }
    #[test]
    fn rejects_segment_test_min_scatter_ratio() {
        rejects("segment_test.min_scatter_ratio", |p| {
            p.segment_test.min_scatter_ratio = 1.0
        });
        rejects("segment_test.min_scatter_ratio", |p| {
            p.segment_test.min_scatter_ratio = f64::NAN
        });
    }
    #[test]
    fn rejects_n_stratified() {
        rejects("n_stratified", |p| p.n_stratified = 0);
    }
    #[test]
    fn rejects_max_stratified() {
        rejects("max_stratified", |p| p.max_stratified = 10);
    }
    #[test]
    fn rejects_n_initial() {
        rejects("n_initial", |p| p.n_initial = Some(1));
    }
    #[test]
    fn rejects_n_sample() {
        rejects("n_sample", |p| p.n_sample = 0);
    }
    #[test]
    fn rejects_s() {
        rejects("s", |p| p.s = 0.5);
        rejects("s", |p| p.s = f64::NAN);
    }
    #[test]
    fn rejects_max_initial_evaluations() {
        rejects("max_initial_evaluations", |p| p.max_initial_evaluations = 5);
    }
    #[test]
    fn rejects_relaxed_centres() {
        rejects("relaxed_centres", |p| p.relaxed_centres = 0);
    }

    #[test]
    fn rejects_chain_thinning() {
        rejects("chain_thinning", |p| p.chain_thinning = 0);
    }
    #[test]
    fn rejects_max_explore_stratified_below_the_first_round() {
        rejects("max_explore_stratified", |p| {
            p.max_explore_stratified = p.n_stratified - 1
        });
        let p = PipelineParams {
            max_explore_stratified: 10_000,
            ..PipelineParams::default()
        };
        assert!(p.validate(16).is_ok(), "one round is allowed");
    }
    #[test]
    fn rejects_group_centres() {
        rejects("group_centres", |p| p.group_centres = 1);
    }
    #[test]
    fn rejects_m_set() {
        rejects("m_set", |p| p.m_set = vec![17]);
        rejects("m_set", |p| p.m_set = vec![0]);
        rejects("m_set", |p| p.m_set = vec![3, 3]);
    }
    #[test]
    fn rejects_k_set() {
        rejects("k_set", |p| p.k_set = vec![0]);
        rejects("k_set", |p| p.k_set = vec![2, 2]);
    }
    #[test]
    fn rejects_k_first() {
        rejects("k_first", |p| p.k_first = Some(0));
    }
    #[test]
    fn rejects_max_m_values() {
        rejects("max_m_values", |p| p.max_m_values = 0);
    }
    #[test]
    fn rejects_n_sub() {
        rejects("n_sub", |p| p.n_sub = 1);
    }
    #[test]
    fn rejects_max_fit_points() {
        rejects("max_fit_points", |p| p.max_fit_points = 10);
    }
    #[test]
    fn rejects_n_refine() {
        rejects("n_refine", |p| p.n_refine = 0);
    }
    #[test]
    fn rejects_max_refine_iterations() {
        rejects("max_refine_iterations", |p| {
            p.max_refine_iterations = Some(0)
        });
    }
    #[test]
    fn rejects_eps_w_std() {
        rejects("eps_w_std", |p| p.eps_w_std = 0.0);
    }
    #[test]
    fn rejects_eps_w_diff() {
        rejects("eps_w_diff", |p| p.eps_w_diff = -0.1);
    }
    #[test]
    fn rejects_c_succ_rate() {
        rejects("c_succ_rate", |p| p.c_succ_rate = 1.5);
    }
    #[test]
    fn rejects_eps_succ() {
        rejects("eps_succ", |p| p.eps_succ = 0.0);
    }
    #[test]
    fn rejects_r_max() {
        rejects("r_max", |p| p.r_max = -1.0);
    }
    #[test]
    fn rejects_r_min() {
        rejects("r_min", |p| p.r_min = 2.0);
    }
    #[test]
    fn rejects_n_probe() {
        rejects("n_probe", |p| p.n_probe = 0);
    }
    #[test]
    fn rejects_max_probes() {
        rejects("max_probes", |p| p.max_probes = 1);
    }
    #[test]
    fn rejects_n_validate() {
        rejects("n_validate", |p| p.n_validate = 0);
    }
    #[test]
    fn rejects_n_test() {
        rejects("n_test", |p| p.n_test = 0);
    }
    #[test]
    fn rejects_batch_size() {
        rejects("batch_size", |p| p.batch_size = 0);
    }
    #[test]
    fn rejects_concurrent_candidates() {
        rejects("concurrent_candidates", |p| p.concurrent_candidates = 0);
    }
    #[test]
    fn rejects_gmm_max_iter() {
        rejects("gmm_max_iter", |p| p.gmm_max_iter = 0);
    }
    #[test]
    fn rejects_gmm_n_init() {
        rejects("gmm_n_init", |p| p.gmm_n_init = 0);
    }
    #[test]
    fn rejects_reg_covar() {
        rejects("reg_covar", |p| p.reg_covar = -1.0);
    }
    #[test]
    fn rejects_design() {
        let p = PipelineParams {
            design: Design::Sobol,
            ..Default::default()
        };
        let e = p.validate(300).unwrap_err().to_string();
        assert!(e.contains("pipeline.design"), "{e}");
    }
}
