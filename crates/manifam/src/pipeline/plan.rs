//! Step 2: one candidate GMM_{m,k} ([`build_candidate`]) and the search plan over (m, k) that
//! builds them round by round ([`build_candidates`], §3.5); the winner's showcase samples
//! ([`showcase`]).
//!
//! A round is a list of (m, k) whose candidates depend only on Θ_initial, the groups and the
//! seed (every batch is keyed by its (stage, m, k, iteration, batch)), not on one another: the
//! grid plan is one round, the line plan two (the line over m at k = `k_first`, then the other
//! k at the best m, chosen with a provisional test set).

use super::exec::{matrix_of, Executor};
use super::groups::Groups;
use super::initial::Initial;
use super::params::{SearchPlan, Variant};
use super::refine::{refine, Model};
use super::select::{best_of, closest_to_target, selection_score, test_set, Selected};
use super::variance::{search, search_per_strategy, Scaled};
use super::{Candidate, Event, Stage};
use crate::error::{Error, Result};
use crate::family::{canonical_gmm, Family, StrategyTrials};
use crate::rng::Rng;

/// Builds candidate GMM_{m,k}: refinement ([`super::refine`]), then the variance search
/// ([`super::variance`]). `None` when its model cannot be fitted (too few points for k, a
/// degenerate covariance): that loses the candidate, not the run (a message and a
/// [`Event::CandidateFinished`] say why). A candidate whose success rate misses the target is
/// returned with `discarded` set.
///
/// The result depends only on `initial`, `groups`, the seed and the parameters, not on other
/// candidates; the candidate's evaluations and successes are added to the executor's counters.
///
/// Errors: a failing evaluator or hook.
pub fn build_candidate(
    ctx: &mut Executor,
    initial: &Initial,
    groups: Option<&Groups>,
    m: usize,
    k: usize,
) -> Result<Option<Candidate>> {
    let before = ctx.evaluations;
    // Under the log-likelihood selection the held-out successes stay out of every fit.
    let fit = initial.fit_points(ctx.params.selection());
    let refined = match refine(ctx, &fit, groups, m, k) {
        Ok(r) => r,
        Err(e @ (Error::Numerical { .. } | Error::Invalid { .. })) => {
            let reason = format!("model could not be fitted: {e}");
            ctx.message(format!("candidate m = {m}, k = {k} skipped: {reason}"));
            ctx.event(Event::CandidateFinished {
                m,
                k,
                r: f64::NAN,
                success_rate: 0.0,
                discarded: Some(reason),
            });
            return Ok(None);
        }
        Err(e) => return Err(e),
    };
    let (model, scaled) = scale(ctx, &fit, refined.model, m, k)?;
    let mut family = family_of(ctx, &model, m, &scaled)?;
    family.strategies = strategy_trials(&family, &scaled.validation, ctx.params.repeats);
    Ok(Some(Candidate {
        m,
        k,
        r: scaled.r,
        squared_distance: None,
        squared_distance_std: None,
        squared_distance_variance: None,
        log_likelihood: None,
        success_rate: scaled.success_rate,
        success_interval: scaled.interval,
        discarded: scaled.discarded,
        evaluations: ctx.evaluations - before,
        refine_iterations: refined.iterations,
        family,
        model,
    }))
}

/// The variance search of the variant on a fitted model; the model handed out and its scale.
/// `fit` are the step-1 successes the model was fitted to (the volume weights' data).
fn scale(
    ctx: &mut Executor,
    fit: &[Vec<f64>],
    fitted: Model,
    m: usize,
    k: usize,
) -> Result<(Model, Scaled)> {
    ctx.event(Event::StageStarted {
        stage: Stage::VarianceSearch,
        m,
        k,
        planned: Some((ctx.params.max_probes * ctx.params.n_probe) as u64),
    });
    let (model, scaled) = match ctx.params.variant {
        Variant::Paper => {
            let scaled = search(ctx, &fitted)?;
            (fitted, scaled)
        }
        Variant::Manifam => {
            let unbiased = fitted.pca.project(&matrix_of(fit, ctx.d()), m);
            search_per_strategy(ctx, &fitted, &unbiased)?
        }
    };
    ctx.event(Event::CandidateFinished {
        m,
        k,
        r: scaled.r,
        success_rate: scaled.success_rate,
        discarded: scaled.discarded.clone(),
    });
    if let Some(why) = &scaled.discarded {
        ctx.message(format!("candidate m = {m}, k = {k} discarded: {why}"));
    }
    Ok((model, scaled))
}

/// The family file of a scaled model (without its SS, known only after selection).
fn family_of(ctx: &Executor, model: &Model, m: usize, scaled: &Scaled) -> Result<Family> {
    Ok(Family {
        names: ctx.space.names().to_vec(),
        lower: ctx.space.lower().to_vec(),
        upper: ctx.space.upper().to_vec(),
        pca_mean: model.pca.mean.clone(),
        pca_components: model.pca.reduced(m),
        explained_variance: model.pca.explained_variance.rows(0, m).into_owned(),
        gmm: canonical_gmm(&model.gmm)?,
        variance_scale: scaled.r,
        success_rate: Some(scaled.success_rate),
        squared_distance: None,
        seed: ctx.seed,
        task: ctx.task.to_string(),
        strategies: Vec::new(),
        volume: None,
    })
}

/// The validation samples per strategy of `family`, by the rule planners use
/// ([`Family::strategy_of`]), each θ counted as its `repeats` evaluations so that a strategy's
/// rate is the mean over them; empty without samples.
fn strategy_trials(
    family: &Family,
    validation: &[(Vec<f64>, usize)],
    repeats: usize,
) -> Vec<StrategyTrials> {
    if validation.is_empty() {
        return Vec::new();
    }
    let mut trials = vec![
        StrategyTrials {
            samples: 0,
            successes: 0
        };
        family.k()
    ];
    for (theta, hits) in validation {
        let t = &mut trials[family.strategy_of(theta)];
        t.samples += repeats.max(1);
        t.successes += hits;
    }
    trials
}

/// Whether the evaluation budget is spent (then a message says so).
pub(crate) fn over_budget(ctx: &mut Executor) -> bool {
    let cap = ctx.params.max_evaluations;
    if cap > 0 && ctx.evaluations >= cap {
        ctx.message(format!("evaluation budget of {cap} spent: no further candidates (raise pipeline.max_evaluations)"));
        true
    } else {
        false
    }
}

/// The m of the plan: the parameters' M, raised (with groups) to the number of separating
/// directions, since a model keeps every one of them.
pub fn plan_m_values(ctx: &Executor, groups: Option<&Groups>) -> Vec<usize> {
    let d = ctx.d();
    let mut ms = ctx.params.m_values(d);
    if let Some(g) = groups {
        for m in ms.iter_mut() {
            *m = (*m).max(g.directions.nrows().min(d));
        }
        ms.dedup();
    }
    ms
}

/// Builds the candidates of one round, appending them to `built` in plan order; no candidate
/// starts once the evaluation budget `max_evaluations` is spent by step 1 and the candidates
/// before it in plan order.
///
/// Up to `concurrent_candidates` candidates are built at the same time, each on its own child
/// executor; the hooks, the counters and `built` see them in plan order, so the outcome is the
/// same for every value (see [`PipelineParams::concurrent_candidates`](super::PipelineParams)).
///
/// Errors: a failing evaluator or hook (the first in plan order).
pub fn build_round(
    ctx: &mut Executor,
    initial: &Initial,
    groups: Option<&Groups>,
    round: &[(usize, usize)],
    built: &mut Vec<Candidate>,
) -> Result<()> {
    if ctx.params.concurrent_candidates > 1 && round.len() > 1 && ctx.hooks.concurrent() {
        if over_budget(ctx) {
            return Ok(());
        }
        return super::round::build_concurrently(ctx, initial, groups, round, built);
    }
    for &(m, k) in round {
        if over_budget(ctx) {
            break;
        }
        built.extend(build_candidate(ctx, initial, groups, m, k)?);
    }
    Ok(())
}

/// Every candidate of the search plan, in the order built (module docs).
///
/// Errors: a failing evaluator or hook.
pub fn build_candidates(
    ctx: &mut Executor,
    initial: &Initial,
    groups: Option<&Groups>,
) -> Result<Vec<Candidate>> {
    let p = ctx.params;
    let ms = plan_m_values(ctx, groups);
    let ks = p.k_values();
    let mut built: Vec<Candidate> = Vec::new();
    match p.search {
        SearchPlan::Grid => {
            let round: Vec<(usize, usize)> = ms
                .iter()
                .flat_map(|&m| ks.iter().map(move |&k| (m, k)))
                .collect();
            build_round(ctx, initial, groups, &round, &mut built)?;
        }
        SearchPlan::Line => {
            let k1 = p.first_k();
            let line: Vec<(usize, usize)> = ms.iter().map(|&m| (m, k1)).collect();
            build_round(ctx, initial, groups, &line, &mut built)?;
            if let Some(m) = line_m(ctx, initial, &built, k1) {
                let rest: Vec<(usize, usize)> =
                    ks.iter().filter(|&&k| k != k1).map(|&k| (m, k)).collect();
                build_round(ctx, initial, groups, &rest, &mut built)?;
            }
        }
    }
    Ok(built)
}

/// The m of the line plan's second round: the best m of the line at k1 by the selection rule on
/// a provisional test set; when no m reached the target at k1, the m whose samples came
/// closest to it, since another k may get it there.
fn line_m(ctx: &mut Executor, initial: &Initial, built: &[Candidate], k1: usize) -> Option<usize> {
    let p = ctx.params;
    let test = test_set(ctx);
    let held_out = initial.held_out(p.selection());
    let scores: Vec<(f64, f64)> = built
        .iter()
        .map(|c| selection_score(c, &test, &held_out, p.selection(), p.distance()))
        .collect();
    match best_of(built, &scores) {
        Some(i) => {
            let m = built[i].m;
            ctx.message(format!("line search over m at k = {k1}: best m = {m}"));
            Some(m)
        }
        None => closest_to_target(built).map(|i| {
            let c = &built[i];
            ctx.message(format!(
                "line search over m at k = {k1}: no m reached the target; trying the other k at m = {}, whose success rate {:.3} came closest",
                c.m, c.success_rate
            ));
            c.m
        }),
    }
}

/// `n_showcase` fresh samples from the winner at r = 1 (before variance reduction), for
/// figures (stage `showcase`); nothing without a winner or with `n_showcase = 0`.
///
/// Errors: a failing evaluator or hook.
pub fn showcase(ctx: &mut Executor, selected: &Selected) -> Result<()> {
    let n = ctx.params.n_showcase;
    let Some(c) = selected.best_candidate().filter(|_| n > 0) else {
        return Ok(());
    };
    let (m, k) = (c.m, c.k);
    ctx.event(Event::StageStarted {
        stage: Stage::Showcase,
        m,
        k,
        planned: Some(n as u64),
    });
    let model = &c.model;
    let mut gen =
        |rng: &mut Rng, _first: usize, size: usize| model.draw(&model.gmm, size, 1.0, rng);
    ctx.run(Stage::Showcase, m, k, 0, n, &mut gen)?;
    Ok(())
}
