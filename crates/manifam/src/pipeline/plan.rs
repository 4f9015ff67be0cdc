//! The search plan over (m, k) (§3.5) and the final selection (§3.5.1).

use super::exec::{matrix_of, Ctx};
use super::groups::Groups;
use super::params::SearchPlan;
use super::params::{Selection, Variant};
use super::refine::{refine, Model};
use super::select::{log_likelihood, squared_distance};
use super::variance::{search, search_per_strategy};
use super::{Candidate, DistanceReading, Event, RunResult, Stage};
use crate::error::{Error, Result};
use crate::family::{canonical_gmm, Family, StrategyTrials};
use crate::rng::Rng;
use nalgebra::DMatrix;

struct Built {
    candidate: Candidate,
    model: Model,
}

fn build(
    ctx: &mut Ctx,
    initial: &[Vec<f64>],
    groups: Option<&Groups>,
    m: usize,
    k: usize,
) -> Result<Option<Built>> {
    let before = ctx.evaluations;
    let refined = match refine(ctx, initial, groups, m, k) {
        Ok(r) => r,
        // A fit that cannot be made (too few points for k, a degenerate covariance) loses the
        // candidate, not the run.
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
    let fitted = refined.model;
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
            let unbiased = fitted.pca.project(&matrix_of(initial, ctx.d()), m);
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
    let mut family = Family {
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
    };
    family.strategies = strategy_trials(&family, &scaled.validation);
    let candidate = Candidate {
        m,
        k,
        r: scaled.r,
        squared_distance: None,
        squared_distance_std: None,
        squared_distance_variance: None,
        log_likelihood: None,
        success_rate: scaled.success_rate,
        discarded: scaled.discarded,
        evaluations: ctx.evaluations - before,
        refine_iterations: refined.iterations,
        family,
    };
    Ok(Some(Built { candidate, model }))
}

/// The validation samples per strategy of `family`, by the rule planners use
/// ([`Family::strategy_of`]); empty without samples.
fn strategy_trials(family: &Family, validation: &[(Vec<f64>, bool)]) -> Vec<StrategyTrials> {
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
    for (theta, ok) in validation {
        let t = &mut trials[family.strategy_of(theta)];
        t.samples += 1;
        t.successes += usize::from(*ok);
    }
    trials
}

/// Θ_test: a downsample of every success seen so far.
fn test_set(ctx: &Ctx) -> DMatrix<f64> {
    let all = matrix_of(&ctx.all_successes, ctx.d());
    let idx = ctx.params.downsampler().select(&all, ctx.params.n_test);
    all.select_rows(&idx)
}

/// The selection score, smaller is better: SS, or minus the mean log-density of Θ_test (with SS
/// breaking ties between candidates without a density, m < d).
fn selection_score(
    b: &Built,
    test: &DMatrix<f64>,
    rule: Selection,
    reading: DistanceReading,
) -> (f64, f64) {
    let ss = score(b, test, reading);
    match rule {
        Selection::SquaredDistance => (ss, 0.0),
        Selection::LogLikelihood => {
            let ll = log_likelihood(&b.model.pca, b.model.m, &b.model.gmm, b.candidate.r, test);
            (-ll, ss)
        }
    }
}

fn score(b: &Built, test: &DMatrix<f64>, reading: DistanceReading) -> f64 {
    squared_distance(
        &b.model.pca,
        b.model.m,
        &b.model.gmm,
        b.candidate.r,
        test,
        reading,
    )
}

/// Index of the candidate with the highest success rate (first on ties); `None` without any.
fn closest_to_target(built: &[Built]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, b) in built.iter().enumerate() {
        if best.is_none_or(|j| b.candidate.success_rate > built[j].candidate.success_rate) {
            best = Some(i);
        }
    }
    best
}

/// Index of the kept candidate with the smallest score (first on ties).
fn best_of(built: &[Built], scores: &[(f64, f64)]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, b) in built.iter().enumerate() {
        if b.candidate.discarded.is_none() && best.is_none_or(|j| scores[i] < scores[j]) {
            best = Some(i);
        }
    }
    best
}

fn over_budget(ctx: &mut Ctx) -> bool {
    let cap = ctx.params.max_evaluations;
    if cap > 0 && ctx.evaluations >= cap {
        ctx.message(format!("evaluation budget of {cap} spent: no further candidates (raise pipeline.max_evaluations)"));
        true
    } else {
        false
    }
}

pub(crate) fn run_plan(
    mut ctx: Ctx,
    initial: Vec<Vec<f64>>,
    groups: Option<Groups>,
) -> Result<RunResult> {
    let p = ctx.params;
    let d = ctx.d();
    let mut ms = p.m_values(d);
    if let Some(g) = &groups {
        // A model keeps every separating direction: no m below their number.
        for m in ms.iter_mut() {
            *m = (*m).max(g.directions.nrows().min(d));
        }
        ms.dedup();
    }
    let ks = p.k_values();
    let reading = p.distance();
    let rule = p.selection();
    let mut built: Vec<Built> = Vec::new();
    match p.search {
        SearchPlan::Grid => {
            'grid: for &m in &ms {
                for &k in &ks {
                    if over_budget(&mut ctx) {
                        break 'grid;
                    }
                    built.extend(build(&mut ctx, &initial, groups.as_ref(), m, k)?);
                }
            }
        }
        SearchPlan::Line => {
            let k1 = p.first_k();
            for &m in &ms {
                if over_budget(&mut ctx) {
                    break;
                }
                built.extend(build(&mut ctx, &initial, groups.as_ref(), m, k1)?);
            }
            let test = test_set(&ctx);
            let scores: Vec<(f64, f64)> = built
                .iter()
                .map(|b| selection_score(b, &test, rule, reading))
                .collect();
            // The best m by SS; when no m reached the target at k1, the m whose samples came
            // closest to it, since another k may get it there.
            let line_m = match best_of(&built, &scores) {
                Some(i) => {
                    let m = built[i].candidate.m;
                    ctx.message(format!("line search over m at k = {k1}: best m = {m}"));
                    Some(m)
                }
                None => closest_to_target(&built).map(|i| {
                    let c = &built[i].candidate;
                    ctx.message(format!(
                        "line search over m at k = {k1}: no m reached the target; trying the other k at m = {}, whose success rate {:.3} came closest",
                        c.m, c.success_rate
                    ));
                    c.m
                }),
            };
            if let Some(m) = line_m {
                for &k in ks.iter().filter(|&&k| k != k1) {
                    if over_budget(&mut ctx) {
                        break;
                    }
                    built.extend(build(&mut ctx, &initial, groups.as_ref(), m, k)?);
                }
            }
        }
    }

    let test = test_set(&ctx);
    let mut scores = Vec::with_capacity(built.len());
    for b in built.iter_mut() {
        let ss_std = score(b, &test, DistanceReading::Std);
        let ss_var = score(b, &test, DistanceReading::Variance);
        let chosen = match reading {
            DistanceReading::Std => ss_std,
            DistanceReading::Variance => ss_var,
        };
        scores.push(selection_score(b, &test, rule, reading));
        if b.candidate.discarded.is_none() {
            b.candidate.log_likelihood = Some(log_likelihood(
                &b.model.pca,
                b.model.m,
                &b.model.gmm,
                b.candidate.r,
                &test,
            ));
            b.candidate.squared_distance_std = Some(ss_std);
            b.candidate.squared_distance_variance = Some(ss_var);
            b.candidate.squared_distance = Some(chosen);
            b.candidate.family.squared_distance = Some(chosen);
        }
    }
    let best = best_of(&built, &scores);
    match best {
        Some(i) => {
            let c = &built[i].candidate;
            ctx.message(format!(
                "best model: m = {}, k = {}, r = {:.4}, success rate {:.3}",
                c.m, c.k, c.r, c.success_rate
            ));
        }
        None => {
            let seen = built
                .iter()
                .map(|b| b.candidate.success_rate)
                .fold(0.0, f64::max);
            ctx.message(format!(
                "no model reached the target success rate {:.3} ± {:.3}: the best rate seen was {seen:.3}",
                p.c_succ_rate, p.eps_succ
            ));
        }
    }
    if let (Some(i), true) = (best, p.n_showcase > 0) {
        let b = &built[i];
        let (m, k) = (b.candidate.m, b.candidate.k);
        ctx.event(Event::StageStarted {
            stage: Stage::Showcase,
            m,
            k,
            planned: Some(p.n_showcase as u64),
        });
        let model = &b.model;
        let mut gen =
            |rng: &mut Rng, _first: usize, size: usize| model.draw(&model.gmm, size, 1.0, rng);
        ctx.run(Stage::Showcase, m, k, 0, p.n_showcase, &mut gen)?;
    }
    let (evaluations, successes) = (ctx.evaluations, ctx.successes);
    Ok(RunResult {
        candidates: built.into_iter().map(|b| b.candidate).collect(),
        best,
        evaluations,
        successes,
        test_set_size: test.nrows(),
        stages: ctx.into_stages(),
        initial_successes: initial.len(),
        test_set: test,
    })
}
